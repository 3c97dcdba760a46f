"""Slanted plane fitting loss ``L_p`` (the paper's Eqs. 10-11), soft and hard.

Inside each SLIC superpixel the disparity is fitted, in closed form, by a plane
``d = a u + b v + c`` over the pixel coordinates ``(u, v)``:
``a* = (P^T P)^-1 P^T d`` with ``P`` the segment's ``N x 3`` homogeneous coordinates, and
``L_p = |d - P a*|``. All segments of a batch are solved at once from per-segment moments
(scatter sums, no loop over segments). With the coordinates centred on each segment's
centroid the intercept is the segment's mean, and the slopes are ``S^+ (sum u d, sum v d)``
with ``S`` the centred 2x2 second moments, inverted in their principal axes: a direction in
which a segment has no extent (one pixel, one row, one column, one diagonal: a singular
``P^T P``) gets slope 0, the minimum-norm least-squares fit (``pinv``), so values and
gradients stay finite.

The residual ``r = (I - H) d`` is linear in ``d`` with ``H`` a symmetric projection, so its
backward pass is the same operator applied to the incoming gradient: it runs as a custom
autograd function on precomputed segment geometry, in float64.

Superpixels come from ``skimage.segmentation.slic`` (:func:`lsn.data.segments.superpixels`), computed once
per frame by the data pipeline, never inside a training step.
"""

from __future__ import annotations

from typing import Literal

import torch
from pydantic import Field
from torch import Tensor

from lsn.checks import check_floating, check_same_size, check_shape, check_tensor
from lsn.errors import InputError, InputTypeError
from lsn.losses.view import View, ViewLoss
from lsn.config.registries import LOSSES
from lsn.config.spec import Spec, validate

DEGENERATE = 1e-12
"""A segment whose spread along its minor axis is below ``DEGENERATE`` times its total spread
(a single pixel, a row, a column, a diagonal line) has no slope along that axis."""


def check_segments(segments: object, name: str, like: Tensor, like_name: str) -> Tensor:
    """Superpixel labels ``(B, H, W)``, an integer tensor, with the batch and size of ``like``."""
    check_shape(check_tensor(segments, name), name, "B, H, W")
    if segments.is_floating_point() or segments.is_complex() or segments.dtype == torch.bool:
        raise InputTypeError(f"{name}: expected integer superpixel labels (int64), got {segments.dtype}")
    check_same_size([(like_name, like), (name, segments)])
    return segments


class _Segments:
    """The geometry of a batch of segmentations: what the plane fit needs besides ``d``.

    ``ids`` maps each of the ``B H W`` pixels to one of ``n`` segments (images never share
    one); ``uc, vc`` are the pixel coordinates relative to their segment's centroid and
    ``m_uu, m_uv, m_vv`` the pseudo-inverse of each segment's centred second moments. All
    float64.
    """

    def __init__(self, segments: Tensor):
        b, h, w = segments.shape
        device, dtype = segments.device, torch.float64
        flat = segments.reshape(b, -1)
        lo = flat.min()
        span = int(flat.max() - lo) + 1
        if span * b <= 4 * flat.numel():  # SLIC labels 0..K-1: index directly
            offset = torch.arange(b, device=device).view(b, 1) * span
            self.ids, self.n = ((flat - lo) + offset).reshape(-1), span * b
        else:  # sparse labels: renumber
            offset = torch.arange(b, device=device).view(b, 1) * span
            labels, ids = torch.unique((flat - lo) + offset, return_inverse=True)
            self.ids, self.n = ids.reshape(-1), labels.numel()
        v, u = torch.meshgrid(torch.arange(h, device=device, dtype=dtype),
                              torch.arange(w, device=device, dtype=dtype), indexing="ij")
        u, v = u.reshape(-1).repeat(b), v.reshape(-1).repeat(b)
        self.count = self.sum(torch.ones_like(u)).clamp_min(1)  # empty labels are never used
        self.uc = u - self.gather(self.sum(u) / self.count)
        self.vc = v - self.gather(self.sum(v) / self.count)
        suu, suv = self.sum(self.uc * self.uc), self.sum(self.uc * self.vc)
        svv = self.sum(self.vc * self.vc)
        # principal axes: S = R diag(s1, s2) R^T, R the rotation by ``angle``
        angle = 0.5 * torch.atan2(2 * suv, suu - svv)
        c, s = torch.cos(angle), torch.sin(angle)
        s1 = c * c * suu + 2 * c * s * suv + s * s * svv
        s2 = s * s * suu - 2 * c * s * suv + c * c * svv
        total = s1 + s2
        inv1 = torch.where(s1 > DEGENERATE * total, 1 / s1.clamp_min(1e-300), 0.0)
        inv2 = torch.where(s2 > DEGENERATE * total, 1 / s2.clamp_min(1e-300), 0.0)
        self.m_uu = c * c * inv1 + s * s * inv2
        self.m_uv = c * s * (inv1 - inv2)
        self.m_vv = s * s * inv1 + c * c * inv2

    def sum(self, x: Tensor) -> Tensor:
        """``(n,)`` sums of the per-pixel ``x`` over each segment."""
        return x.new_zeros(self.n).scatter_add_(0, self.ids, x)

    def gather(self, x: Tensor) -> Tensor:
        """The per-segment ``x`` ``(n,)`` at each pixel ``(B H W,)``."""
        return x.index_select(0, self.ids)

    def residual(self, d: Tensor) -> Tensor:
        """``(I - H) d`` for a flat float64 ``d`` of ``B H W`` values."""
        mean = self.sum(d) / self.count
        sud, svd = self.sum(self.uc * d), self.sum(self.vc * d)
        slope_u = self.m_uu * sud + self.m_uv * svd
        slope_v = self.m_uv * sud + self.m_vv * svd
        return (d - self.gather(mean) - self.gather(slope_u) * self.uc
                - self.gather(slope_v) * self.vc)


class _PlaneResidual(torch.autograd.Function):
    """``r = (I - H) d``; ``H`` is a symmetric projection, so the gradient is ``(I - H) g``."""

    @staticmethod
    def forward(ctx, d: Tensor, geometry: _Segments) -> Tensor:  # noqa: D102
        ctx.geometry = geometry
        return geometry.residual(d)

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor, None]:  # noqa: D102
        return _PlaneResidual.apply(grad, ctx.geometry), None


def plane_residual(disparity: Tensor, segments: Tensor) -> Tensor:
    """``[I - P (P^T P)^-1 P^T] d`` in every segment: disparity minus its plane fit.

    Args:
        disparity: ``(B, 1, H, W)`` disparity ``\\hat d``, pixels, float.
        segments: ``(B, H, W)`` integer labels; every distinct label of an image is one
            segment (labels need not be contiguous, and images do not share segments).

    Returns:
        ``(B, 1, H, W)`` residual, pixels, differentiable with respect to ``disparity`` (to
        any order), computed in float64 whatever the input's dtype (so that a line-shaped
        segment is told from a thin one) and returned in the input's dtype.
    """
    check_shape(check_tensor(disparity, "disparity"), "disparity", "B, C, H, W", channels=1)
    check_floating(disparity, "disparity")
    check_segments(segments, "segments", disparity, "disparity")
    d = disparity.reshape(-1).to(torch.float64)
    r = _PlaneResidual.apply(d, _Segments(segments))
    return r.view(disparity.shape).to(disparity.dtype)


def plane_fit(disparity: Tensor, segments: Tensor) -> Tensor:
    """``\\tilde d = P a*``: the disparity replaced by its plane fit in each segment.

    The hard plane constraint of the supplementary material; linear in ``disparity``, so it is
    differentiable. Shapes as in :func:`plane_residual`.
    """
    return disparity - plane_residual(disparity, segments)


def plane_loss(disparity: Tensor, segments: Tensor) -> Tensor:
    """``L_p = |\\hat d - \\tilde d|``, the plane-fit residual's absolute value, mean over pixels.

    Zero where the disparity is a plane in each segment. Shapes as in :func:`plane_residual`.

    Example:
        >>> v, u = torch.meshgrid(torch.arange(8.0), torch.arange(16.0), indexing="ij")
        >>> segments = (u // 4 + 4 * (v // 4)).long()[None]
        >>> float(plane_loss((0.3 * u - 0.2 * v + 5)[None, None], segments)) < 1e-4
        True
    """
    return plane_residual(disparity, segments).abs().mean()


class PlaneLossSpec(Spec):
    """Slanted plane fitting loss ``L_p`` (Eq. 11) on SLIC superpixels; ``hard`` for the
    supplementary ablation."""

    type: Literal["plane"] = "plane"
    hard: bool = Field(False, description="hard constraint: every other term sees the "
                       "disparity replaced by its per-segment plane fit (L_p is then 0)")


@LOSSES.register
class PlaneLoss(ViewLoss):
    """Module form of :func:`plane_loss`: ``forward(disparity, segments)``.

    Soft (the paper): ``L_p`` is one term of the total loss. Hard (supplementary material,
    "Hard versus Soft Plane Fitting"): :meth:`constrain` replaces the disparity that every
    term evaluates by :func:`plane_fit`, so the disparities obey one plane per segment
    exactly, and ``L_p`` of the fitted disparity is 0 (up to rounding).

    On a view, the superpixels are required: a view without them raises (the plane term is
    never skipped silently).
    """

    Spec = PlaneLossSpec

    def __init__(self, hard: bool = False):
        super().__init__()
        validate(PlaneLossSpec, {"hard": hard}, "plane")
        self.hard = hard

    def forward(self, disparity: Tensor, segments: Tensor) -> Tensor:
        return plane_loss(disparity, segments)

    @staticmethod
    def _segments(view: View) -> Tensor:
        if view.segments is None:
            raise InputError(
                f"segments_{view.side}: the plane loss is on but no superpixels were given; "
                "pass SLIC labels (B, H, W) (lsn.data.superpixels, cached by the data "
                "pipeline) or turn the term off (plane=None)")
        return view.segments

    def constrain(self, view: View) -> Tensor:
        return plane_fit(view.disparity, self._segments(view)) if self.hard else view.disparity

    def evaluate(self, view: View) -> tuple[Tensor, dict[str, Tensor]]:
        return self(view.disparity, self._segments(view)), {}

    def extra_repr(self) -> str:
        return f"hard={self.hard}"
