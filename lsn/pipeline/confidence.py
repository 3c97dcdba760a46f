"""Per-pixel confidence of a predicted disparity, in [0, 1]: how far to trust each pixel.

Two kinds of evidence, each mapped to [0, 1] and averaged per pixel:

- the network's own distribution over disparities (its soft-argmin, Section 4.1): the
  spread sigma of that distribution (:func:`lsn.matching.disparity_spread`, px) gives

      c_net = exp(-sigma / SPREAD_SCALE)

  (a peaked distribution is sure of itself; a flat or two-peaked one, in occlusions,
  texture-less or repetitive regions, is not);
- agreement with independent measurements where they exist: at a Lidar point ``l`` (the
  points the network was given, or those a Verify pass kept) and, in :func:`lsn.fuse`, at a
  pixel the left-right checked SGBM kept (``s``):

      a = exp(-|d - l| / AGREEMENT_SCALE)

  weighted by :data:`LIDAR_WEIGHT` and :data:`CLASSICAL_WEIGHT` against c_net's 1.

So ``c = (c_net + w_l a_l + w_s a_s) / (1 + w_l + w_s)``, with a weight 0 where there is no
such measurement. The scales are in px of the map the confidence is computed at.

Chosen on the real validation scenes by the area under the sparsification curve (drop the
least confident pixels first, follow bad-3; ``benchmarks/bench_confidence.py``,
``docs/results.md``).

The scores the spread is computed from are caught where the network regresses them
(:func:`capture_scores`: a forward hook on each :class:`~lsn.matching.DisparityRegression`),
so any matching head that ends in one gives a confidence, with no change to its interface.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Iterator

import numpy as np
import torch
from torch import Tensor

from lsn.errors import InputTypeError
from lsn.matching.regression import DisparityRegression, disparity_spread

SPREAD_SCALE = 2.0
"""sigma (px) at which the network's own confidence is 1/e."""

AGREEMENT_SCALE = 2.0
"""Disagreement |d - l| (px) at which a measurement's agreement is 1/e."""

LIDAR_WEIGHT = 1.0
"""Weight of the Lidar's agreement at its points, against the network's own confidence's 1."""

CLASSICAL_WEIGHT = 1.0
"""Weight of the classical matcher's agreement at its kept pixels, likewise."""

class Scores:
    """The last scores a network regressed a disparity from (see :func:`capture_scores`).

    Attributes:
        cost: (B, 1, h, w, D') the scores of the last :class:`DisparityRegression` call.
        size: its output size (H, W).
        max_disparity: its D, px.
    """

    cost: Tensor | None = None
    size: tuple[int, int] = (0, 0)
    max_disparity: int = 0
    computed: Tensor | None = None

    def spread(self) -> Tensor:
        """The spread of the last call's distribution, (B, 1, H, W) px (see
        :func:`lsn.matching.disparity_spread`): the one the call computed beside the
        disparity where it ran without gradients, else computed from the scores now."""
        if self.cost is None:
            raise InputTypeError("confidence: the network regressed no disparity while "
                                 "its scores were captured")
        if self.computed is not None:
            return self.computed
        return disparity_spread(self.cost, self.size, self.max_disparity)


@contextmanager
def capture_scores(net: torch.nn.Module) -> Iterator[Scores]:
    """Within the block, every disparity ``net`` regresses leaves its scores in the yielded
    :class:`Scores` (the last one wins: the final stage of the last forward pass).

    Raises:
        InputTypeError: ``net`` has no :class:`DisparityRegression` (a matching head that
            gives no distribution over disparities has no spread).
    """
    modules = [m for m in net.modules() if isinstance(m, DisparityRegression)]
    if not modules:
        raise InputTypeError(f"confidence: {type(net).__name__} has no DisparityRegression "
                             "(soft-argmin) module, so no distribution to derive a "
                             "confidence from")
    scores = Scores()

    def keep(module: DisparityRegression, args: tuple, output: Tensor) -> None:
        scores.cost, scores.size = args[0].detach(), tuple(args[1])
        scores.max_disparity = module.max_disparity
        scores.computed = module.spread  # one pass for both, where it ran without gradients

    handles = [m.register_forward_hook(keep) for m in modules]
    for m in modules:
        m.keep_spread = True
    try:
        yield scores
    finally:
        for m in modules:
            m.keep_spread, m.spread = False, None
        for handle in handles:
            handle.remove()


def network_confidence(scores: Scores, height: int, width: int) -> Tensor:
    """c_net (B, 1, height, width) of the last disparity in ``scores``, cropped to the
    network's output size (the model pads its input to a size multiple)."""
    return spread_confidence(scores.spread()[..., :height, :width])


def spread_confidence(spread: Tensor | np.ndarray) -> Tensor | np.ndarray:
    """c_net = exp(-sigma / :data:`SPREAD_SCALE`), of a spread in px (tensor or array)."""
    if isinstance(spread, Tensor):
        return torch.exp(-spread / SPREAD_SCALE)
    return np.exp(-np.asarray(spread, np.float32) / SPREAD_SCALE).astype(np.float32)


def blend(own: np.ndarray, disparity: np.ndarray,
          *measurements: tuple[np.ndarray | None, float]) -> np.ndarray:
    """The confidence of ``disparity`` from its own confidence and measurements (see the
    module).

    Args:
        own: (H, W) c_net in [0, 1].
        disparity: (H, W) the disparity judged, px.
        measurements: ``(values, weight)`` pairs: (H, W) measured disparities, px, 0 (or
            NaN) where there is none; ``values`` None is skipped.

    Returns:
        (H, W) float32 in [0, 1].

    Example:
        >>> own = np.full((1, 2), 0.5, np.float32)
        >>> lidar = np.array([[10.0, 0.0]], np.float32)
        >>> blend(own, np.array([[10.0, 10.0]], np.float32), (lidar, 1.0)).tolist()
        [[0.75, 0.5]]
    """
    total = np.asarray(own, np.float64).copy()
    weights = np.ones_like(total)
    for values, weight in measurements:
        if values is None or weight == 0:
            continue
        values = np.nan_to_num(np.asarray(values, np.float64))
        if values.shape != total.shape:
            raise InputTypeError(f"measurements: expected maps of shape {total.shape}, got "
                                 f"{values.shape}")
        there = values > 0
        agreement = np.exp(-np.abs(disparity - values) / AGREEMENT_SCALE)
        total += np.where(there, weight * agreement, 0.0)
        weights += np.where(there, weight, 0.0)
    return (total / weights).astype(np.float32)
