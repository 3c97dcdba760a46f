"""The disparity range of one input, chosen from the data: nothing is clipped silently.

A network's matching head covers disparities ``0 .. D-1`` (the paper's ``D = 192``; the
lite preset was trained with 96). Real inputs need more or less: a KITTI frame at full
size reaches ~190 px, a Middlebury 2005 half-size scene ~115 px, the motorcycle pair 60 px.
The head's weights do not depend on ``D`` (its 3D convolutions slide along the disparity
axis), so the same weights run over the range the input needs:

- from the Lidar's own range: a robust maximum (the :data:`QUANTILE` of its disparities,
  which ignores a few outliers) times :data:`MARGIN` plus :data:`PAD` px;
- without a Lidar, from the classical matcher's range (SGBM over a wide search range,
  :func:`classical_max_disparity`);
- or the user's ``max_disparity``.

``D`` is that need rounded up to a multiple of 16, never below the network's own range
(which it was trained to use) and never above the image width. A need that ``D`` cannot
cover is warned about, naming both figures.

Example:
    >>> import numpy as np
    >>> lidar = np.zeros((40, 300), np.float32); lidar[20, ::3] = 150.0
    >>> r = choose_range(96, lidar.shape, lidar=lidar)
    >>> r.max_disparity, r.source, r.covered
    (192, 'lidar', True)
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Iterator

import numpy as np
import torch

from lsn.errors import InputError, InputWarning, warn_input

QUANTILE = 0.995
"""Robust maximum of a Lidar scan: this quantile of its disparities."""

CLASSICAL_QUANTILE = 0.99
"""Robust maximum of a classical matcher's disparities (noisier than a Lidar)."""

MARGIN = 1.15
"""The robust maximum is multiplied by this..."""

PAD = 8.0
"""... and this many px are added."""

CLASSICAL_SEARCH = 0.5
"""The classical matcher searches disparities up to this fraction of the width
(at most :data:`CLASSICAL_LIMIT` px)."""

CLASSICAL_LIMIT = 384
"""The widest classical search, px."""


class RangeWarning(InputWarning):
    """The input needs disparities beyond the range it is run with."""


@dataclass(frozen=True)
class DisparityRange:
    """The range chosen for one input.

    Attributes:
        max_disparity: D, px at the working scale: a multiple of 16.
        needed: the disparity the data needs, px at the working scale (robust maximum with
            margin); 0 when nothing was measured (``source = "model"``).
        source: where ``needed`` came from: ``"lidar"``, ``"classical"``, ``"user"`` or
            ``"model"`` (the network's own range: no Lidar and no usable image pair).
        covered: ``needed <= max_disparity``.
    """

    max_disparity: int
    needed: float
    source: str
    covered: bool


def round_up16(value: float) -> int:
    """``value`` px rounded up to a range a matching head takes: a multiple of 16, >= 16."""
    return max(16, 16 * math.ceil(value / 16.0))


def _array(x: Any) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float32)


def robust_max(disparity: Any, quantile: float = QUANTILE) -> float:
    """The ``quantile`` of the positive, finite values of a disparity map, px; 0 when it
    has none.

    Args:
        disparity: any array or tensor of disparities (px, 0 = none), e.g. (H, W).
    """
    values = _array(disparity).ravel()
    values = values[np.isfinite(values) & (values > 0)]
    return float(np.quantile(values, quantile)) if values.size else 0.0


def classical_max_disparity(left: Any, right: Any, quantile: float = CLASSICAL_QUANTILE
                            ) -> float:
    """The robust maximum disparity of a pair by SGBM (:mod:`lsn.classical.sgbm`) searching
    up to :data:`CLASSICAL_SEARCH` of the width, px; 0 when the pair is too narrow to search
    (under 32 px) or nothing matched.

    Args:
        left, right: the pair, anything :func:`lsn.classical.sgbm.sgbm` takes
            ((H, W, 3) uint8 or float in [0, 1]).
    """
    from lsn.classical.sgbm import sgbm

    width = np.asarray(left).shape[1]
    search = 16 * min(int(width * CLASSICAL_SEARCH), CLASSICAL_LIMIT) // 16
    if search < 16 or width <= search:
        return 0.0
    return robust_max(sgbm(left, right, max_disparity=search).disparity, quantile)


def choose_range(model_max_disparity: int, size: tuple[int, int], *, lidar: Any = None,
                 left: Any = None, right: Any = None, max_disparity: float | None = None
                 ) -> DisparityRange:
    """The range D for one input at the working scale.

    Args:
        model_max_disparity: the network's own D (px), the least D that is chosen
            automatically.
        size: ``(h, w)`` of the working-scale input: D stays within ``w`` (rounded up to 16).
        lidar: the working-scale Lidar disparity (h, w), px, 0 = no point; its robust
            maximum sets the need when it has points.
        left, right: the working-scale pair ((h, w, 3) uint8 or float in [0, 1]): without
            Lidar points, SGBM's range sets the need (skipped when None).
        max_disparity: the user's D, px at the working scale: used as it is (rounded up to
            a multiple of 16); a need above it is warned about.

    Returns:
        A :class:`DisparityRange`. Warns :class:`RangeWarning` when it does not cover the need.
    """
    needed, measured = 0.0, "model"
    lidar_max = 0.0 if lidar is None else robust_max(lidar)
    if lidar_max > 0:
        needed, measured = lidar_max * MARGIN + PAD, "lidar"
    elif left is not None and right is not None:
        found = classical_max_disparity(left, right)
        if found > 0:
            needed, measured = found * MARGIN + PAD, "classical"
    if max_disparity is not None:
        if isinstance(max_disparity, bool) or not max_disparity > 0:
            raise InputError(f"max_disparity: expected a positive number of px, got "
                             f"{max_disparity!r}")
        chosen, source = round_up16(float(max_disparity)), "user"
    else:
        chosen = min(max(int(model_max_disparity), round_up16(needed)), round_up16(int(size[1])))
        source = measured
    covered = needed <= chosen
    if not covered:
        warn_input(f"max_disparity: the input needs disparities up to {needed:.0f} px (its "
                   f"{measured} range), but runs with {chosen} px: larger disparities come out "
                   "too small", RangeWarning)
    return DisparityRange(max_disparity=int(chosen), needed=float(needed), source=source,
                          covered=covered)


@contextmanager
def using_range(net: torch.nn.Module, max_disparity: int) -> Iterator[torch.nn.Module]:
    """``net`` with its matching head run over ``max_disparity`` inside the block, its own
    range restored after (the weights are shared: nothing is copied)."""
    original = net.max_disparity
    if max_disparity == original:
        yield net
        return
    net.max_disparity = max_disparity
    try:
        yield net
    finally:
        net.max_disparity = original
