"""The learned merge: per pixel, the probability that each estimate is within 3 px.

A small per-pixel network (:class:`MergeNet`: the :data:`~lsn.merging.evidence.FEATURES`,
standardised, through two hidden layers of ``hidden`` units, to three logits: "the network is
within 3 px", "the classical matcher is", "the matcher's background fill is") reads the
evidence of :func:`lsn.merging.evidence.evidence`. Each pixel takes the likeliest of the
network, the classical disparity (where it is valid) and the fill (where it is not; without a
Lidar, as the rule does, the fill in every hole). The merge's confidence is the probability of
what it took, calibrated on held-out scenes of the tune split (:mod:`lsn.merging.calibration`).
The same network, with the rule's own calibration, gives the rule's choice its probability
(:func:`rule_confidence`: what the rule, :mod:`lsn.merging.confidence_merge`, gives when asked
to score, as :func:`lsn.fuse` asks with ``return_details=True``). Trained by
:mod:`lsn.merging.fit`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from pydantic import Field
from torch import nn

from lsn.classical.base import ClassicalDisparity
from lsn.config.registries import MERGES
from lsn.config.spec import Spec, validate
from lsn.errors import InputError
from lsn.merging.base import CLASSICAL, FILL, NETWORK, Merged
from lsn.merging.calibration import Table, apply_table
from lsn.merging.evidence import FEATURES, evidence

WEIGHTS = Path(__file__).resolve().parents[1] / "weights" / "merge-learned.safetensors"
"""The shipped weights of the learned merge (their data, settings, calibration and figures in
the JSON beside them)."""

SOURCES = ("network", "classical", "fill")
"""The candidates, in the order of the logits and of :attr:`Merged.source`'s values."""
assert (NETWORK, CLASSICAL, FILL) == (0, 1, 2)


class MergeNet(nn.Module):
    """(N, F) evidence -> (N, 3) logits, one per :data:`SOURCES`: "within 3 px"."""

    def __init__(self, features: int = len(FEATURES), hidden: int = 32):
        super().__init__()
        self.register_buffer("mean", torch.zeros(features))
        self.register_buffer("std", torch.ones(features))
        self.layers = nn.Sequential(nn.Linear(features, hidden), nn.ReLU(),
                                    nn.Linear(hidden, hidden), nn.ReLU(),
                                    nn.Linear(hidden, len(SOURCES)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers((x - self.mean) / self.std)


def taken(p: np.ndarray, source: np.ndarray) -> np.ndarray:
    """(H, W): each pixel's entry of ``p`` (H, W, 3) for the source it took (``source``)."""
    return np.take_along_axis(p, source[..., None].astype(np.int64), -1)[..., 0]


@dataclass
class MergeModel:
    """A :class:`MergeNet` with its calibrations: merge ("rule", "learned") -> a
    :data:`~lsn.merging.calibration.Table` of the sources it took."""

    net: MergeNet
    calibration: dict[str, Table] = field(default_factory=dict)

    def probabilities(self, features: np.ndarray) -> np.ndarray:
        """(H, W, 3) the raw probabilities of :data:`SOURCES` for (H, W, F) evidence (the
        standardisation folded into the first layer, the activations in place: one pass of
        three matrix products over the pixels)."""
        first, *rest = [m for m in self.net.layers if isinstance(m, nn.Linear)]
        with torch.no_grad():
            weight = first.weight / self.net.std
            bias = first.bias - weight @ self.net.mean
            x = torch.from_numpy(np.ascontiguousarray(features).reshape(-1, features.shape[-1]))
            x = torch.addmm(bias, x, weight.T).relu_()
            x = torch.addmm(rest[0].bias, x, rest[0].weight.T).relu_()
            x = torch.addmm(rest[1].bias, x, rest[1].weight.T).sigmoid_()
            return x.numpy().reshape(*features.shape[:-1], len(SOURCES))

    def confidence(self, p: np.ndarray, source: np.ndarray, merge: str) -> np.ndarray:
        """(H, W) the probability that the source each pixel took (``source``, (H, W)) is
        within 3 px: its raw p of ``p`` (H, W, 3) through ``merge``'s calibration."""
        return apply_table(taken(p, source), source, self.calibration.get(merge, {}), SOURCES)


def load_merge_model(path: str | Path) -> MergeModel:
    """A :class:`MergeModel` from a safetensors file (``hidden`` and the calibrations from
    the JSON beside it; none there: raw probabilities)."""
    from safetensors.torch import load_file

    path = Path(path)
    if not path.is_file():
        raise InputError(f"weights: expected a learned merge's safetensors file, got {str(path)!r}"
                         f" (not found; lsn.merging.fit trains one)")
    meta_path = path.with_suffix(".json")
    meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    net = MergeNet(hidden=meta.get("settings", {}).get("hidden", 32))
    try:
        net.load_state_dict(load_file(str(path)))
    except Exception as error:
        raise InputError(f"weights: {str(path)!r} is not a learned merge of {len(SOURCES)} "
                         f"outputs ({error})") from None
    return MergeModel(net.eval(), meta.get("calibration", {}))


@lru_cache(maxsize=1)
def shipped() -> MergeModel:
    """The shipped :class:`MergeModel` (:data:`WEIGHTS`), loaded once."""
    return load_merge_model(WEIGHTS)


def choose(network: np.ndarray, classical: ClassicalDisparity, fill: np.ndarray,
           p: np.ndarray, fill_holes: bool = False) -> Merged:
    """The merge of the three candidates by their probabilities ``p`` (H, W, 3) (module);
    its confidence is the raw p of what each pixel took."""
    valid = np.asarray(classical.valid, bool)
    if not valid.any():  # nothing to fill from: the network's or the matcher's
        p = np.stack([p[..., 0], np.zeros_like(p[..., 0]), np.zeros_like(p[..., 0])], -1)
    else:
        p = np.stack([np.where(fill_holes & ~valid, -1.0, p[..., 0]),
                      np.where(valid, p[..., 1], -1.0), np.where(valid, -1.0, p[..., 2])], -1)
    source = np.argmax(p, -1).astype(np.uint8)
    out = np.choose(source, [network, np.where(valid, classical.disparity, 0.0), fill])
    return Merged(out.astype(np.float32), source, taken(p, source).astype(np.float32))


def rule_confidence(network: np.ndarray, classical: ClassicalDisparity, left: np.ndarray,
                    right: np.ndarray, network_confidence: np.ndarray,
                    lidar: np.ndarray | None, source: np.ndarray) -> np.ndarray:
    """(H, W) the probability that what the rule took (``source``) is within 3 px: the
    shipped :class:`MergeModel` through the rule's calibration (arguments as
    :func:`~lsn.merging.evidence.evidence`'s)."""
    model = shipped()
    features, _ = evidence(network, classical, left, right, network_confidence, lidar)
    return model.confidence(model.probabilities(features), source, "rule")


class LearnedMergeSpec(Spec):
    """The learned merge (:mod:`lsn.merging.learned`)."""

    type: Literal["learned"] = "learned"
    weights: str | None = Field(None, description="a learned merge's safetensors file; None: "
                                "the shipped one")


@MERGES.register
class LearnedMerge:
    """``LearnedMerge(weights)(network, classical, left, right, fill_holes=...,
    network_confidence=..., lidar=...)`` -> :class:`Merged` with its ``confidence``."""

    Spec = LearnedMergeSpec

    def __init__(self, weights: str | None = None):
        validate(LearnedMergeSpec, {"weights": weights}, "learned")
        self.weights = weights
        self.model = shipped() if weights is None else load_merge_model(weights)

    def __repr__(self) -> str:
        return f"LearnedMerge(weights={self.weights!r})"

    def __call__(self, network: np.ndarray, classical: ClassicalDisparity | None,
                 left: np.ndarray | None = None, right: np.ndarray | None = None, *,
                 fill_holes: bool = False, network_confidence: np.ndarray | None = None,
                 lidar: np.ndarray | None = None) -> Merged:
        if classical is None:
            return Merged(network.copy(), np.zeros(network.shape, np.uint8))
        if left is None or right is None or network_confidence is None:
            raise InputError("left, right, network_confidence: the learned merge needs the pair "
                             "and the network's confidence, got None")
        features, fill = evidence(network, classical, left, right, network_confidence, lidar)
        p = self.model.probabilities(features)
        merged = choose(network, classical, fill, p, fill_holes)
        merged.confidence = self.model.confidence(p, merged.source, "learned")
        return merged
