"""The learned merge (:data:`lsn.MERGES` ``"learned"``): the candidates chosen by the learned
model of :mod:`lsn.merging.merge_model`.

Each pixel takes the network's disparity or the other candidate (the classical disparity
where the matcher's left-right check kept it, its background fill where not) by the model's
choice. It was fitted on calls with a Lidar only (``lsn/weights/merge-learned.json``, "fitted
for"): without one (``fill_holes``, lsn.fuse's stereo-only path) it answers with the rule.
With a ``margin`` (the shipped merge's, chosen leave-one-group-out on the tune split:
``docs/accuracy.md``; one towards the network and one towards the other candidate) the
choice overrules the rule
(:mod:`lsn.merging.confidence_merge`) only where it is that sure; elsewhere the rule's choice
stands. Its confidence is the calibrated probability that what it
took is within 3 px: where the model overruled the rule, through the learned choice's curves;
where the rule's choice stood, through the rule's (both fitted on held-out tune groups).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from lsn.classical.base import ClassicalDisparity
from lsn.config.registries import MERGES
from lsn.config.spec import Spec, validate
from lsn.errors import InputError
from lsn.merging.base import Merged, grey_image, matching_cost
from lsn.merging.confidence_merge import ConfidenceMerge, confidence_merge
from lsn.merging.evidence import evidence
from lsn.merging.merge_model import choose, load_merge_model, shipped


class LearnedMergeSpec(Spec):
    """The learned merge (:mod:`lsn.merging.learned`)."""

    type: Literal["learned"] = "learned"
    weights: str | None = Field(None, description="a learned merge's safetensors file; None: "
                                "the shipped one")


@MERGES.register
class LearnedMerge:
    """``LearnedMerge(weights)(network, classical, left, right, fill_holes=...,
    network_confidence=..., lidar=..., score=...)`` -> :class:`Merged` (with its
    ``confidence`` when ``score``)."""

    Spec = LearnedMergeSpec
    takes_score = True  # its confidence only when asked (score=True: lsn.fuse's details)

    def __init__(self, weights: str | None = None):
        self.spec = validate(LearnedMergeSpec, {"weights": weights}, "learned")
        self.weights = weights
        self.model = shipped() if weights is None else load_merge_model(weights)

    def __repr__(self) -> str:
        return f"LearnedMerge(weights={self.weights!r})"

    def __call__(self, network: np.ndarray, classical: ClassicalDisparity | None,
                 left: np.ndarray | None = None, right: np.ndarray | None = None, *,
                 fill_holes: bool = False, network_confidence: np.ndarray | None = None,
                 lidar: np.ndarray | None = None, score: bool = False) -> Merged:
        """``score``: also give the merge's ``confidence`` (the calibrated probability that
        what each pixel took is within 3 px); False (the default) leaves it None."""
        if classical is None:
            return Merged(network.copy(), np.zeros(network.shape, np.uint8))
        if left is None or right is None or network_confidence is None:
            raise InputError("left, right, network_confidence: the learned merge needs the pair "
                             "and the network's confidence, got None")
        if fill_holes:  # no Lidar: not what the model was fitted for (its file says so)
            return ConfidenceMerge()(network, classical, left, right, fill_holes=True,
                                     network_confidence=network_confidence, score=score)
        # the network's matching cost and the classical fill serve the evidence and the rule
        grey = [grey_image(x, n, network.shape) for x, n in ((left, "left"), (right, "right"))]
        cost = matching_cost(*grey, network)
        features, fill = evidence(network, classical, left, right, network_confidence, lidar,
                                  network_cost=cost)
        p = self.model.probabilities(features)
        rule = None
        if self.model.margin is not None:  # the rule's choice, where the model is unsure
            rule = confidence_merge(network, classical, left, right, fill_holes=fill_holes,
                                    network_confidence=network_confidence, network_cost=cost,
                                    background=fill).source
        merged = choose(network, classical, fill, p, fill_holes, rule=rule,
                        margin=self.model.margin or 0.0)
        if not score:
            return merged
        merged.confidence = self.model.confidence(p, merged.source, "learned")
        if rule is not None:  # where the rule's choice stood, the rule's calibration
            merged.confidence = np.where(merged.source == rule, self.model.confidence(
                p, merged.source, "rule"), merged.confidence)
        return merged
