"""The confidence-aware merge: the network's dense disparity, and the classical matcher's
where it is sure and explains the images better.

Measured on the real validation scenes (``docs/accuracy.md``): a left-right checked SGBM
(:mod:`lsn.classical.sgbm`) is right on most of the pixels it keeps, often more often than
the lite network there, while the network is dense and uses the Lidar where SGBM has
nothing (occlusions, texture-less surfaces, image borders). Which of the two to trust at a
pixel is decided by the images themselves: the matching cost of each candidate, the mean
absolute difference of the left image and the right image warped by that disparity, both
made zero-mean in a ``window x window`` neighbourhood (robust to an exposure difference)
and averaged over it. So each pixel takes

1. the classical disparity where it is valid, its confidence at least ``min_confidence``
   and its matching cost no higher than the network's, or the network is unsure of itself
   (its own confidence c_net, :mod:`lsn.pipeline.confidence`, below :data:`MIN_NETWORK_CONFIDENCE`);
2. else, where the classical disparity is valid, the network's;
3. where it is not (occlusions, texture-less surfaces): the network's when it has a Lidar to
   go by and is sure of itself (c_net at least :data:`MIN_NETWORK_CONFIDENCE`), else the
   classical background fill (:func:`lsn.classical.fill.fill_holes`); without a Lidar
   (``fill_holes=True``, what :func:`lsn.fuse` does then) the fill everywhere there, which
   beat the Lidar-less network (mean bad-3 0.058 against 0.075).

The confidence gate of step 3 took the mean bad-3 from 0.0468 to 0.0412 (thresholds 0.02 to
0.3 all gave 0.0407-0.0420; 0.1 is the largest that left the six KITTI scenes no worse,
0.0479 against 0.0481: above it the fill's errors on the road and the image's left border
outweigh the network's), the same gate in step 1 from 0.0412 to 0.0408 (KITTI 0.0476). Tried
before it and left out (mean bad-3 0.047 without the gate): taking every valid SGBM pixel
(0.050), a Lidar veto (a Lidar point within 2-10 px that agrees with the network and not
with SGBM keeps the network's value: 0.048-0.050 alone, and it made the rule above worse),
and confidence thresholds 0.3 and 0.6 (0.053, 0.055).

Every array is (H, W), disparities in px of that size.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from lsn.classical import fill
from lsn.classical.base import ClassicalDisparity
from lsn.config.registries import MERGES
from lsn.config.spec import Spec, validate
from lsn.errors import InputError
from lsn.merging.base import CLASSICAL, FILL, WINDOW, Merged, grey_image, matching_cost
from lsn.merging.evidence import evidence
from lsn.merging.merge_model import shipped

MIN_CONFIDENCE = 0.0
"""Least classical confidence taken (0: every pixel the left-right check kept)."""

MIN_NETWORK_CONFIDENCE = 0.1
"""Least c_net (:mod:`lsn.pipeline.confidence`: exp(-sigma / 2), sigma the spread of the network's
distribution, px) at which the network's disparity stands in a classical hole; below it the
background fill does (a spread above ~4.6 px)."""


def _check(x: np.ndarray, name: str, shape: tuple[int, ...] | None) -> np.ndarray:
    x = np.asarray(x, dtype=np.float32)
    if x.ndim != 2 or (shape is not None and x.shape != shape):
        want = "(H, W)" if shape is None else f"{shape} (the network's)"
        raise InputError(f"{name}: expected a disparity map of shape {want}, got {x.shape}")
    if not np.isfinite(x).all() or (x < 0).any():
        raise InputError(f"{name}: expected finite disparities >= 0 px")
    return x


def confidence_merge(network: np.ndarray, classical: ClassicalDisparity | None,
                     left: np.ndarray | None = None, right: np.ndarray | None = None, *,
                     min_confidence: float = MIN_CONFIDENCE, window: int = WINDOW,
                     fill_holes: bool = False, network_confidence: np.ndarray | None = None,
                     min_network_confidence: float = MIN_NETWORK_CONFIDENCE,
                     network_cost: np.ndarray | None = None,
                     background: np.ndarray | None = None) -> Merged:
    """Merge the network's disparity with a classical one (see the module).

    Args:
        network: (H, W) dense disparity of the network, px.
        classical: the classical matcher's result at the same size, or None (then the
            network's disparity is returned).
        left, right: the pair at that size ((H, W, 3) or (H, W)), for the matching costs;
            None: every confident classical pixel is taken.
        min_confidence, window: see :data:`MIN_CONFIDENCE`, :data:`~lsn.merging.base.WINDOW`.
        fill_holes: where the classical disparity is invalid, take its background fill
            instead of the network's (see the module).
        network_confidence: (H, W) the network's own confidence c_net in [0, 1]: where it
            is below ``min_network_confidence`` the classical disparity (where valid) or its
            background fill (where not) stands in for the network; None: the network is
            trusted everywhere.
        network_cost, background: what a caller that has them already gives (the learned
            merge's evidence): the :func:`~lsn.merging.base.matching_cost` of ``network`` at
            ``window`` and the classical map's background fill
            (:func:`lsn.classical.fill.fill_holes` of its valid pixels), (H, W) each; None:
            computed here.

    Returns:
        A :class:`~lsn.merging.base.Merged` (its ``confidence`` None).

    Example:
        >>> net = np.full((2, 3), 10.0, np.float32)
        >>> sg = ClassicalDisparity(np.array([[12, 0, 0], [0, 0, 30]], np.float32),
        ...                         np.array([[1, 0, 0], [0, 0, 0.2]], np.float32),
        ...                         np.array([[1, 0, 0], [0, 0, 1]], bool))
        >>> confidence_merge(net, sg, min_confidence=0.5).disparity.tolist()
        [[12.0, 10.0, 10.0], [10.0, 10.0, 10.0]]
    """
    network = _check(network, "network", None)
    out = network.copy()
    source = np.zeros(network.shape, np.uint8)
    if classical is None:
        return Merged(out, source)
    disparity = _check(classical.disparity, "classical.disparity", network.shape)
    valid = np.asarray(classical.valid, bool)
    unsure = np.zeros(network.shape, bool)  # where the network's own confidence is too low
    if network_confidence is not None:
        c_net = np.asarray(network_confidence, np.float32)
        if c_net.shape != network.shape:
            raise InputError(f"network_confidence: expected shape {network.shape} (the "
                             f"network's), got {c_net.shape}")
        unsure = c_net < min_network_confidence
    take = valid & (classical.confidence >= min_confidence)
    if (left is None) != (right is None):
        raise InputError("left, right: expected both images or neither")
    if left is not None:
        grey = [grey_image(x, n, network.shape) for x, n in ((left, "left"), (right, "right"))]
        candidate = np.where(take, disparity, network)
        if network_cost is None:
            network_cost = matching_cost(*grey, network, window)
        better = matching_cost(*grey, candidate, window) <= network_cost
        take &= better | unsure
    out[take] = disparity[take]
    source[take] = CLASSICAL
    holes = ~valid & (unsure | fill_holes)  # without a Lidar every hole takes the fill
    if holes.any() and valid.any():  # nothing to fill from: the network
        if background is None:
            background = fill.fill_holes(np.where(valid, disparity, 0.0))
        out[holes] = background[holes]
        source[holes] = FILL
    return Merged(out, source)


class ConfidenceMergeSpec(Spec):
    """The hand-written rule of :func:`confidence_merge` (the module's docstring)."""

    type: Literal["confidence"] = "confidence"
    min_confidence: float = Field(MIN_CONFIDENCE, ge=0, le=1,
                                  description="least classical confidence taken")
    window: int = Field(WINDOW, ge=1, description="side of the matching cost's window, px")
    min_network_confidence: float = Field(
        MIN_NETWORK_CONFIDENCE, ge=0, le=1,
        description="least c_net at which the network stands in a classical hole")


@MERGES.register
class ConfidenceMerge:
    """:func:`confidence_merge` configured once, as :data:`lsn.MERGES` builds it:
    ``ConfidenceMerge(...)(network, classical, left, right, fill_holes=...,
    network_confidence=..., lidar=..., score=...)`` -> :class:`~lsn.merging.base.Merged`.
    Arguments: :class:`ConfidenceMergeSpec`'s."""

    Spec = ConfidenceMergeSpec
    takes_score = True
    """It takes ``score=`` (:data:`lsn.MERGES`): :func:`lsn.fuse` passes ``score=True`` with
    ``return_details=True``."""

    def __init__(self, min_confidence: float = MIN_CONFIDENCE, window: int = WINDOW,
                 min_network_confidence: float = MIN_NETWORK_CONFIDENCE):
        self.spec = validate(ConfidenceMergeSpec, {
            "min_confidence": min_confidence, "window": window,
            "min_network_confidence": min_network_confidence}, "confidence")
        self.min_confidence, self.window = min_confidence, window
        self.min_network_confidence = min_network_confidence

    def __repr__(self) -> str:
        return (f"ConfidenceMerge(min_confidence={self.min_confidence}, window={self.window}, "
                f"min_network_confidence={self.min_network_confidence})")

    def __call__(self, network: np.ndarray, classical: ClassicalDisparity | None,
                 left: np.ndarray | None = None, right: np.ndarray | None = None, *,
                 fill_holes: bool = False, network_confidence: np.ndarray | None = None,
                 lidar: np.ndarray | None = None, score: bool = False) -> Merged:
        """``score``: also give the merge's ``confidence``, the probability that what each
        pixel took is within 3 px, by the shipped learned merge's network through the rule's
        calibration (:func:`rule_confidence`; it reads ``lidar``, which
        the rule itself does not); None without a classical result (nothing was merged)."""
        merged = confidence_merge(network, classical, left, right,
                                  min_confidence=self.min_confidence, window=self.window,
                                  fill_holes=fill_holes, network_confidence=network_confidence,
                                  min_network_confidence=self.min_network_confidence)
        if score and classical is not None:
            if left is None or right is None or network_confidence is None:
                raise InputError("left, right, network_confidence: the rule's score needs the "
                                 "pair and the network's confidence, got None")
            merged.confidence = rule_confidence(network, classical, left, right,
                                                network_confidence, lidar, merged.source)
        return merged


def rule_confidence(network: np.ndarray, classical: ClassicalDisparity, left: np.ndarray,
                    right: np.ndarray, network_confidence: np.ndarray,
                    lidar: np.ndarray | None, source: np.ndarray) -> np.ndarray:
    """(H, W) the probability that what the rule took (``source``) is within 3 px: the
    shipped :class:`~lsn.merging.merge_model.MergeModel` through the rule's calibration
    (arguments as :func:`~lsn.merging.evidence.evidence`'s)."""
    model = shipped()
    features, _ = evidence(network, classical, left, right, network_confidence, lidar)
    return model.confidence(model.probabilities(features), source, "rule")
