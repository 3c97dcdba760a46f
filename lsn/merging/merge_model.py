"""The learned merge's model: per pixel, the probability that each estimate is within 3 px.

A small per-pixel network (:class:`MergeNet`: the :data:`~lsn.merging.evidence.FEATURES`,
standardised, through two hidden layers of ``hidden`` units, to the logits of
:data:`OUTPUTS`: "the network is within 3 px", "the classical matcher is", "the matcher's
background fill is", and the choice itself, "the network is where the other candidate is
not") reads the evidence of :func:`lsn.merging.evidence.evidence`. :func:`choose` merges by
it; :class:`MergeModel` holds one or an ensemble of them (the shipped one three, trained from
their own seeds, their probabilities averaged) with the isotonic calibrations of what each
merge took
(:mod:`lsn.merging.calibration`), so that the same network scores the learned merge's choice
(:mod:`lsn.merging.learned`) and the rule's (:mod:`lsn.merging.confidence_merge`). Trained by
:mod:`lsn.merging.fit`; the shipped one (:data:`WEIGHTS`) with the JSON beside it saying what
it was fitted for.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from torch import nn

from lsn.classical.base import ClassicalDisparity
from lsn.errors import InputError
from lsn.merging.base import CLASSICAL, FILL, NETWORK, Merged
from lsn.merging.calibration import Table, apply_table
from lsn.merging.evidence import FEATURES
from lsn.workers import single_threaded_workers

WEIGHTS = Path(__file__).resolve().parents[1] / "weights" / "merge-learned.safetensors"
"""The shipped weights of the learned merge (their data, settings, calibration and figures in
the JSON beside them)."""

SOURCES = ("network", "classical", "fill")
"""The candidates, in the order of the logits and of :attr:`Merged.source`'s values."""
assert (NETWORK, CLASSICAL, FILL) == (0, 1, 2)

OUTPUTS = SOURCES + ("choice",)
"""The logits of a :class:`MergeNet`: "within 3 px" of each of :data:`SOURCES`, and the
choice itself: "the network is within 3 px where the other candidate (the classical disparity
where valid, its fill where not) is not", trained on the pixels where exactly one of the two
is (a merge that takes the network where it is above one half)."""


class MergeNet(nn.Module):
    """(N, F) evidence -> (N, O) logits of :data:`OUTPUTS` (O = 4; a net of 3 has the heads
    alone and chooses by them)."""

    def __init__(self, features: int = len(FEATURES), hidden: int = 32,
                 outputs: int = len(OUTPUTS)):
        super().__init__()
        if outputs not in (len(SOURCES), len(OUTPUTS)):
            raise InputError(f"outputs: expected {len(SOURCES)} or {len(OUTPUTS)}, got {outputs}")
        self.register_buffer("mean", torch.zeros(features))
        self.register_buffer("std", torch.ones(features))
        self.layers = nn.Sequential(nn.Linear(features, hidden), nn.ReLU(),
                                    nn.Linear(hidden, hidden), nn.ReLU(),
                                    nn.Linear(hidden, outputs))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers((x - self.mean) / self.std)


def taken(p: np.ndarray, source: np.ndarray) -> np.ndarray:
    """(H, W): each pixel's entry of ``p`` (H, W, 3) for the source it took (``source``)."""
    return np.take_along_axis(p, source[..., None].astype(np.int64), -1)[..., 0]


@dataclass
class MergeModel:
    """An ensemble of :class:`MergeNet` (one or more, trained alike from other seeds; their
    probabilities averaged) with its calibrations: merge ("rule", "learned") -> a
    :data:`~lsn.merging.calibration.Table` of the sources it took."""

    nets: Sequence[MergeNet]
    calibration: dict[str, Table] = field(default_factory=dict)
    margin: Margin | None = None
    """Where given, the learned merge's choice overrules the rule only where it is that sure
    (:func:`choose`: one margin, or one towards the network and one towards the other
    candidate); None: the choice alone."""
    fitted_for: dict = field(default_factory=dict)
    """What it was fitted for (its JSON's "fitted for": the network's weights by sha256, the
    matcher, the guiding Lidar, the scale, the Lidar kinds); empty where its file says
    nothing. Where lsn.fuse's confidence holds is measured apart
    (:mod:`lsn.pipeline.confidence_domain`)."""

    def __post_init__(self) -> None:
        if not self.nets:
            raise InputError("nets: expected at least one MergeNet, got none")

    def probabilities(self, features: np.ndarray) -> np.ndarray:
        """(H, W, O) the raw probabilities of :data:`OUTPUTS` for (H, W, F) evidence, the mean
        over :attr:`nets` (each net's standardisation folded into its first layer, the
        activations in place: three matrix products over :data:`PIXEL_BLOCK` pixels at a time,
        whose hidden activations stay in the CPU's cache, the blocks on single-threaded
        workers, :func:`lsn.workers.single_threaded_workers`; the same values as over all
        pixels at once, to float32 rounding)."""
        with torch.no_grad():
            layers = []
            for net in self.nets:
                first, *rest = [m for m in net.layers if isinstance(m, nn.Linear)]
                weight = first.weight / net.std
                layers.append(((first.bias - weight @ net.mean, weight.T),
                               *((m.bias, m.weight.T) for m in rest)))
            x = torch.from_numpy(np.ascontiguousarray(features).reshape(-1, features.shape[-1]))
            out = torch.empty(x.shape[0], layers[0][-1][1].shape[1])

            def block(k: int) -> None:
                part = slice(k * PIXEL_BLOCK, (k + 1) * PIXEL_BLOCK)
                for i, (first, second, last) in enumerate(layers):
                    h = torch.addmm(first[0], x[part], first[1]).relu_()
                    h = torch.addmm(second[0], h, second[1]).relu_()
                    if i == 0:
                        torch.addmm(last[0], h, last[1], out=out[part]).sigmoid_()
                    else:
                        out[part] += torch.addmm(last[0], h, last[1]).sigmoid_()
                if len(layers) > 1:
                    out[part] /= len(layers)

            single_threaded_workers(block, -(-x.shape[0] // PIXEL_BLOCK))
            return out.numpy().reshape(*features.shape[:-1], out.shape[-1])

    def confidence(self, p: np.ndarray, source: np.ndarray, merge: str) -> np.ndarray:
        """(H, W) the probability that the source each pixel took (``source``, (H, W)) is
        within 3 px: its raw p of ``p`` (H, W, O) through ``merge``'s calibration."""
        return apply_table(taken(p[..., :len(SOURCES)], source),
                           source, self.calibration.get(merge, {}), SOURCES)


def ensemble_state(nets: Sequence[MergeNet]) -> dict[str, torch.Tensor]:
    """The tensors of a safetensors file of ``nets`` (one net: its own state's names, as
    files before ensembles had; more: each name after the net's index, ``"1.layers.0.weight"``),
    which :func:`load_merge_model` reads."""
    if len(nets) == 1:
        return {k: v.contiguous() for k, v in nets[0].state_dict().items()}
    return {f"{i}.{k}": v.contiguous() for i, net in enumerate(nets)
            for k, v in net.state_dict().items()}


PIXEL_BLOCK = 16384
"""Pixels :meth:`MergeModel.probabilities` takes at a time: 2 MB of 32 hidden activations, in
the cache (KITTI frame, 466k pixels: bench_merge.py)."""


Margin = float | tuple[float, float]
"""How far from one half the choice must be to overrule the rule (:func:`choose`): one
margin both ways, or ``(towards the network, towards the other candidate)``."""


def margins(margin: Margin) -> tuple[float, float]:
    """``(towards the network, towards the other candidate)`` of a :data:`Margin` (a JSON list
    too)."""
    if isinstance(margin, (int, float)):
        return float(margin), float(margin)
    up, down = margin
    return float(up), float(down)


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
    state = load_file(str(path))
    members: dict[str, dict[str, torch.Tensor]] = {}
    for name, value in state.items():
        index, _, rest = name.partition(".")
        if index.isdigit():
            members.setdefault(index, {})[rest] = value
        else:
            members.setdefault("", {})[name] = value
    nets = []
    try:
        if "" in members and len(members) > 1:
            raise ValueError("both one net's tensors and numbered members'")
        for key in sorted(members, key=lambda k: int(k or 0)):
            last = members[key].get("layers.4.weight")
            outputs = len(OUTPUTS) if last is None else int(last.shape[0])
            with torch.device("cpu"):  # whatever default device the caller set (meta, cuda)
                net = MergeNet(hidden=meta.get("settings", {}).get("hidden", 32),
                               outputs=outputs)
            net.load_state_dict(members[key])
            nets.append(net.eval())
    except Exception as error:
        raise InputError(f"weights: {str(path)!r} is not a learned merge of "
                         f"{len(FEATURES)} features and {len(SOURCES)} or {len(OUTPUTS)} "
                         f"outputs ({error})") from None
    margin = meta.get("settings", {}).get("margin")
    return MergeModel(nets, meta.get("calibration", {}),
                      None if margin is None else margins(margin), meta.get("fitted for", {}))


@lru_cache(maxsize=1)
def shipped() -> MergeModel:
    """The shipped :class:`MergeModel` (:data:`WEIGHTS`), loaded once."""
    return load_merge_model(WEIGHTS)


def choose(network: np.ndarray, classical: ClassicalDisparity, fill: np.ndarray,
           p: np.ndarray, fill_holes: bool = False, rule: np.ndarray | None = None,
           margin: Margin = 0.0) -> Merged:
    """The merge of the candidates by the probabilities ``p`` (H, W, O) of :data:`OUTPUTS`
    (module): the network where the choice is above one half, else the other candidate (with
    three outputs: the likeliest of the heads); with ``fill_holes`` the fill in every hole.
    Given the rule's ``source`` (``rule``, (H, W)), the choice overrules it only where it is
    sure: it takes the network where the rule did not if the choice is above 1/2 + ``up``, and
    the other candidate where the rule took the network if below 1/2 - ``down`` (``margin``:
    one value both ways, or ``(up, down)``); elsewhere the rule's choice stands. Its
    confidence is the raw p of what each pixel took."""
    valid = np.asarray(classical.valid, bool)
    heads = p[..., :len(SOURCES)]
    if not valid.any():  # nothing to fill from: the network's
        source = np.zeros(network.shape, np.uint8)
    elif p.shape[-1] == len(OUTPUTS):
        other = np.where(valid, CLASSICAL, FILL).astype(np.uint8)
        choice = p[..., 3]
        take = choice > 0.5
        if rule is not None:
            up, down = margins(margin)
            take = np.where(rule == NETWORK, ~(choice < 0.5 - down), choice > 0.5 + up)
        source = np.where(take & ~(fill_holes & ~valid), NETWORK, other)
    else:
        scored = np.stack([np.where(fill_holes & ~valid, -1.0, heads[..., 0]),
                           np.where(valid, heads[..., 1], -1.0),
                           np.where(valid, -1.0, heads[..., 2])], -1)
        source = np.argmax(scored, -1)
    source = source.astype(np.uint8)
    out = np.choose(source, [network, np.where(valid, classical.disparity, 0.0), fill])
    return Merged(out.astype(np.float32), source, taken(heads, source).astype(np.float32))
