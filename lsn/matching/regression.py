"""Disparity computing (Section 4.1): soft-argmin over a full-resolution cost volume.

The matching block leaves a score per disparity plane at 1/4 resolution,
``(B, 1, h, w, D/4)``. As in PSMNet and the released code, it is upsampled trilinearly
(``align_corners=True``) to ``(D, H, W)``, turned into a distribution over disparities by
a softmax, and its expectation is the disparity (Kendall et al.'s soft-argmin):

    d_hat(y, x) = sum_{k=0}^{D-1} d_k * softmax_k(upsample(s)(y, x, :))

where ``d_k`` is the disparity that full-resolution plane ``k`` holds. The ``D' = D/4`` coarse
planes hold ``0, 4, ..., 4 (D' - 1)`` px (plane ``j`` pairs features ``j`` columns apart), and
the ``align_corners=True`` upsampling reads plane ``k`` from coarse position ``k (D' - 1) /
(D - 1)``, so ``d_k = k (D - 4) / (D - 1)`` (:func:`plane_disparities`): one disparity scale
at every ``D``. (PSMNet and the released code take ``d_k = k``, which reads every disparity
``(D - 1) / (D - 4)`` too large: 3.3% at D = 96, 1.6% at 192; a network trained so
compensates at its training ``D`` only, and its disparities then change with ``D``.)

Materialised, the upsampled volume is ``D * H * W`` values (100 MB at 256x512, 370 MB at
384x1248) and autograd keeps its softmax for every output. Here the upsampling is split:
along width and disparity it runs once on the 1/4-height volume; along height, the
softmax and the expectation run one output row at a time (a row stays in the CPU's
cache; on 2 cores at 384x1248 this is 0.5x the time of bands of 17 rows gathered with
``index_select``), and the backward pass recomputes each row from the 1/4-height volume,
so no full-resolution volume is ever stored. The values are those of the materialised
computation.
"""

from __future__ import annotations

import math
import threading
from typing import Any, Callable

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lsn.checks import check_shape
from lsn.workers import single_threaded_workers

EXPORT_BAND_ELEMENTS = 1 << 22
"""Values of the full-resolution volume a traced or exported graph handles at once (16 MB in
float32)."""

Row = tuple[int, int, float]
"""One output row of the height interpolation: its two source rows and the weight of the
second, ``(i0, i1, lambda)``: ``row = lerp(z[i0], z[i1], lambda)``."""


def _rows(out_size: int, in_size: int) -> list[Row]:
    """Source rows and weights of linear interpolation with ``align_corners=True``."""
    scale = (in_size - 1) / (out_size - 1) if out_size > 1 else 0.0
    rows = []
    for r in range(out_size):
        src = r * scale  # float64, as F.interpolate computes it
        i0 = min(math.floor(src), in_size - 1)
        rows.append((i0, min(i0 + 1, in_size - 1), src - i0))
    return rows


class _RowSoftArgmin(torch.autograd.Function):
    """Height interpolation + softmax + expectation over the last axis, row by row."""

    @staticmethod
    def forward(ctx: Any, z: Tensor, rows: list[Row], values: Tensor) -> Tensor:
        ctx.save_for_backward(z, values)
        ctx.rows = rows
        return _in_rows(z, rows, values, _mean)

    @staticmethod
    def backward(ctx: Any, grad: Tensor) -> tuple[Tensor | None, None, None]:
        z, values = ctx.saved_tensors
        grad_z = torch.zeros_like(z)
        for r, (i0, i1, lam) in enumerate(ctx.rows):
            p = _rows_softmax(z, [(i0, i1, lam)])[:, 0]
            # d mean / d logit_k = p_k (k - mean)
            g = p.mul_(values - (p @ values)[..., None]).mul_(grad[:, r, :, None])
            grad_z[:, i0].add_(g, alpha=1 - lam)
            grad_z[:, i1].add_(g, alpha=lam)
        return grad_z, None, None


def _rows_softmax(z: Tensor, rows: list[Row],
                  out: tuple[Tensor, Tensor] | None = None) -> Tensor:
    """The distributions over D at these output rows, (B, len(rows), W, D): one row from
    views of its two source rows; several gathered with ``index_select``. ``out``: two
    (B, 1, W, D) buffers for one row's logits and distribution, without gradients (the
    same values; on a CPU a fresh 1 MB tensor a row costs its page faults, a third of
    the rows' time at 384 x 1248, D = 192)."""
    if len(rows) == 1:
        (i0, i1, lam), = rows
        if out is not None:
            torch.lerp(z[:, i0:i0 + 1], z[:, i1:i1 + 1], lam, out=out[0])
            return torch.softmax(out[0], dim=-1, out=out[1])
        logits = torch.lerp(z[:, i0:i0 + 1], z[:, i1:i1 + 1], lam)
    else:
        i0, i1, lam = zip(*rows)
        weight = torch.tensor(lam, dtype=torch.float64, device=z.device).to(z.dtype)
        logits = torch.lerp(*(z.index_select(1, torch.tensor(i, device=z.device))
                              for i in (i0, i1)), weight.view(1, -1, 1, 1))
    return torch.softmax(logits, dim=-1)


def _mean(p: Tensor, values: Tensor) -> Tensor:
    """The soft-argmin: E[k] of the distributions ``p`` (..., D) over ``values`` (D,)."""
    return p @ values


def _std(p: Tensor, values: Tensor) -> Tensor:
    """The spread: sqrt(E[k^2] - E[k]^2), clamped against rounding below zero."""
    return _spread_of(p @ values, p @ values.square())


def _spread_of(mean: Tensor, second_moment: Tensor) -> Tensor:
    return (second_moment - mean.square()).clamp_(min=0).sqrt_()


def _mean_and_std(p: Tensor, values: Tensor) -> Tensor:
    """:func:`_mean` and :func:`_std` of one softmax, stacked on a last axis of 2: the same
    values as each alone, for one pass over the distribution instead of two."""
    mean = p @ values
    return torch.stack([mean, _spread_of(mean, p @ values.square())], -1)


def plane_disparities(planes: int, max_disparity: int, device: torch.device | None = None,
                      dtype: torch.dtype = torch.float32) -> Tensor:
    """The disparity ``d_k`` each of the ``D = max_disparity`` upsampled planes holds, (D,) px.

    Coarse plane ``j`` of ``planes`` holds ``j * D / planes`` px; the ``align_corners=True``
    upsampling reads plane ``k`` at coarse position ``k (planes - 1) / (D - 1)``, so ``d_k = k
    (D / planes) (planes - 1) / (D - 1)``: ``k (D - 4) / (D - 1)`` for ``planes = D / 4``.

    Example:
        >>> plane_disparities(4, 16)[[0, 5, 15]]
        tensor([ 0.,  4., 12.])
    """
    step = (max_disparity / planes) * (planes - 1) / (max_disparity - 1) if max_disparity > 1 \
        else 0.0
    return torch.arange(max_disparity, device=device, dtype=torch.float64).mul_(step).to(dtype)


def _in_rows(z: Tensor, rows: list[Row], values: Tensor,
             statistic: Callable[[Tensor, Tensor], Tensor], band: int = 1) -> Tensor:
    """``statistic(p, d)`` of the distribution at every output row, (B, H, W), over the planes'
    disparities ``values`` (D,): the rows are
    interpolated from the 1/4-height volume ``z`` (B, h, W, D), softmaxed over D and
    reduced ``band`` rows at a time, joined with ``torch.cat`` (plain tensor ops, so that
    ``torch.jit.trace`` and the exporters can follow them where the autograd Function
    would trace to an unserialisable Python call). One row at a time (``W * D`` values)
    stays in the CPU's cache through the three steps; a traced graph takes bands of
    :data:`EXPORT_BAND_ELEMENTS` values, a few operations for the whole image rather than a
    few per row (the same values).

    On a CPU, and not tracing, the bands go to single-threaded workers
    (:func:`lsn.workers.single_threaded_workers`: a row's few small operations would wait for
    torch's threads at each end, on a loaded machine for a time slice each)."""
    bands = range(0, len(rows), band)
    workers = z.device.type == "cpu" and not _traced() and not torch.compiler.is_compiling()
    reuse = workers and band == 1 and not torch.is_grad_enabled()
    buffers = threading.local()  # with ``reuse``: each worker's two (B, 1, W, D) buffers

    def piece(k: int) -> Tensor:
        if reuse and not hasattr(buffers, "pair"):
            shape = (z.shape[0], 1, *z.shape[2:])
            buffers.pair = z.new_empty(shape), z.new_empty(shape)
        return statistic(_rows_softmax(z, rows[bands[k]:bands[k] + band],
                                       buffers.pair if reuse else None), values)

    if workers:
        return torch.cat(single_threaded_workers(piece, len(bands)), dim=1)
    return torch.cat([piece(k) for k in range(len(bands))], dim=1)


def _traced() -> bool:
    """Whether a tracer or an exporter follows the operations (they take bands of rows)."""
    return (torch.jit.is_tracing() or torch.onnx.is_in_onnx_export()  # is_exporting: 2.6+
            or getattr(torch.compiler, "is_exporting", lambda: False)())


def _width_interpolated(cost: Tensor, size: tuple[int, int], max_disparity: int
                        ) -> tuple[Tensor, list[Row], Tensor]:
    """The scores (B, 1, h, w, D') interpolated along width and disparity, (B, h, W, D), in
    float32 (float64 kept), the rows of the height interpolation and the planes' disparities
    (:func:`plane_disparities`)."""
    check_shape(cost, "cost", "B, C, h, w, D", channels=1)
    b, _, h, w, planes = cost.shape
    height, width = size
    if cost.dtype != torch.float64:
        cost = cost.float()
    z = F.interpolate(cost.reshape(b * h, 1, w, planes), (width, max_disparity),
                      mode="bilinear", align_corners=True).view(b, h, width, max_disparity)
    return z, _rows(height, h), plane_disparities(planes, max_disparity, z.device, z.dtype)


def disparity_regression(cost: Tensor, size: tuple[int, int], max_disparity: int) -> Tensor:
    """Soft-argmin disparity from a low-resolution score volume.

    Args:
        cost: scores, (B, 1, h, w, D') with the disparity axis last (higher is likelier,
            as in PSMNet: the softmax is taken of the scores themselves).
        size: the output's (H, W).
        max_disparity: D, the number of full-resolution disparity planes (0 .. D-1 px).

    Returns:
        Disparity (B, 1, H, W) in pixels, in [0, 4 (D' - 1)]; float32 (float64 for float64
        scores), whatever the scores' dtype.

    Equals ``sum_k d_k * softmax_k(F.interpolate(cost, (D, H, W), mode="trilinear",
    align_corners=True))`` on the ``(B, 1, D', h, w)`` layout, ``d_k`` of
    :func:`plane_disparities`, without storing the interpolated volume.

    Example:
        >>> cost = torch.full((1, 1, 2, 2, 4), -30.0)
        >>> cost[..., 3] = 30.0           # all mass on the last plane: 4 x 3 px
        >>> disparity_regression(cost, (8, 8), 16)[0, 0, 0, 0]
        tensor(12.)
    """
    z, rows, values = _width_interpolated(cost, size, max_disparity)
    if _traced():
        band = max(1, EXPORT_BAND_ELEMENTS // z[:, 0].numel())
        return _in_rows(z, rows, values, _mean, band).unsqueeze(1)
    return _RowSoftArgmin.apply(z, rows, values).unsqueeze(1)


class DisparityRegression(nn.Module):
    """Module form of :func:`disparity_regression` for a fixed maximum disparity.

    With ``keep_spread`` set (:func:`lsn.pipeline.confidence.capture_scores` sets it) and no
    gradient wanted, a call also leaves the distribution's spread in ``spread``
    (:func:`disparity_and_spread`: one pass for both); else ``spread`` is None.
    """

    def __init__(self, max_disparity: int):
        super().__init__()
        self.max_disparity = max_disparity
        self.keep_spread = False
        self.spread: Tensor | None = None

    def forward(self, cost: Tensor, size: tuple[int, int]) -> Tensor:
        self.spread = None
        if self.keep_spread and not torch.is_grad_enabled() and not torch.jit.is_tracing():
            disparity, self.spread = disparity_and_spread(cost, size, self.max_disparity)
            return disparity
        return disparity_regression(cost, size, self.max_disparity)

    def extra_repr(self) -> str:
        return f"max_disparity={self.max_disparity}"


def disparity_and_spread(cost: Tensor, size: tuple[int, int], max_disparity: int
                         ) -> tuple[Tensor, Tensor]:
    """:func:`disparity_regression` and :func:`disparity_spread` of the same scores, without
    gradients, from one pass of the interpolation and the softmax (each alone makes its
    own): the same values as the two calls (outside autocast). Two (B, 1, H, W) maps, px."""
    with torch.no_grad():
        both = _in_rows(*_width_interpolated(cost, size, max_disparity), _mean_and_std)
    # under bfloat16 autocast the disparity is what the regression gives there, the spread
    # float32 as disparity_spread's
    return both[..., 0].unsqueeze(1), both[..., 1].unsqueeze(1).to(torch.promote_types(
        cost.dtype, torch.float32))


def disparity_spread(cost: Tensor, size: tuple[int, int], max_disparity: int) -> Tensor:
    """The spread of the soft-argmin's distribution: its standard deviation, px.

    ``sqrt(sum_k (d_k - d_hat)^2 * softmax_k(upsample(s)))`` over the same distribution as
    :func:`disparity_regression` (the same interpolation, row by row), with
    no gradient. A unimodal, peaked distribution gives a small spread; a flat or two-peaked
    one (occlusions, texture-less surfaces, repetitive patterns) a large one.

    Args: as :func:`disparity_regression`.

    Returns:
        (B, 1, H, W) float32 (float64 for float64 scores), px, in [0, 2 (D' - 1)].

    Example:
        >>> cost = torch.full((1, 1, 2, 2, 4), -30.0)
        >>> cost[..., 3] = 30.0           # all mass on one plane: no spread
        >>> float(disparity_spread(cost, (8, 8), 16).max()) < 1e-6
        True
    """
    with torch.no_grad():
        return _in_rows(*_width_interpolated(cost, size, max_disparity), _std).unsqueeze(1)
