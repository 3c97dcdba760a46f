"""Lidar loss ``L_l = ||M (\\hat D - D^{sc})||_tau``, a truncated L2 (the paper's Eqs. 7-8)."""

from __future__ import annotations

from typing import Literal

import torch
from pydantic import Field
from torch import Tensor

from lsn.checks import check_disparity_layout, check_floating, check_same_size, check_shape
from lsn.errors import InputError
from lsn.losses.common import check_mask, masked_mean
from lsn.losses.view import View, ViewLoss
from lsn.config.registries import LOSSES
from lsn.config.spec import Spec, validate

EPSILON = 3.0
"""Default truncation ``epsilon``, pixels. The paper does not state its value; 3 px is the
KITTI bad-pixel threshold, beyond which a Lidar point is treated as an outlier."""


def truncated_l2(x: Tensor, epsilon: float = EPSILON) -> Tensor:
    """Elementwise ``||x||_tau``: ``0.5 x^2`` where ``|x| < epsilon``, ``0.5 epsilon^2`` elsewhere.

    The truncated part is constant, so a point farther than ``epsilon`` has no gradient.
    """
    return torch.where(x.abs() < epsilon, 0.5 * x * x, torch.full_like(x, 0.5 * epsilon ** 2))


def lidar_loss(disparity: Tensor, lidar: Tensor, mask: Tensor | None = None,
               epsilon: float = EPSILON, l1: bool = False) -> Tensor:
    """``L_l``: the truncated L2 of ``\\hat D - D^{sc}`` averaged over the Lidar points used.

    A point is used where ``lidar > 0`` and ``mask`` (the Verify phase's ``M``) holds. With
    ``l1=True`` the plain ``|x|`` replaces the truncated L2 (the warm-up of
    :class:`LidarLoss`). No point at all gives 0, with a finite gradient.

    Args:
        disparity: ``(B, 1, H, W)`` predicted disparity ``\\hat D``, pixels.
        lidar: ``(B, 1, H, W)`` cleaned Lidar disparities ``D^{sc}``, pixels, 0 = no point
            (shapes and dtypes are checked, values are not: see :mod:`lsn.checks`).
        mask: ``(B, 1, H, W)`` bool ``M``; None = every Lidar point.
        epsilon: truncation, pixels (> 0).
        l1: use ``|x|`` instead of the truncated L2.

    Returns:
        A scalar tensor, pixels^2 (pixels with ``l1``).

    Example:
        >>> lidar = torch.zeros(1, 1, 4, 4); lidar[0, 0, 1, 1] = 10.0; lidar[0, 0, 2, 2] = 20.0
        >>> float(lidar_loss(torch.full((1, 1, 4, 4), 11.0), lidar))  # (0.5 * 1 + 0.5 * 9) / 2
        2.5
    """
    check_shape(disparity, "disparity", "B, C, H, W", channels=1)
    check_floating(disparity, "disparity")
    check_disparity_layout(lidar, "lidar")
    check_same_size([("disparity", disparity), ("lidar", lidar)])
    if not epsilon > 0:
        raise InputError(f"epsilon: expected a positive number of pixels, got {epsilon}")
    points = lidar > 0
    if mask is not None:
        check_mask(mask, "mask", disparity, "disparity", boolean=True)
        points = points & mask
    x = disparity - lidar.to(disparity.dtype)
    return masked_mean(x.abs() if l1 else truncated_l2(x, epsilon), points)


class LidarLossSpec(Spec):
    """Lidar loss ``L_l`` (Eqs. 7-8): truncated L2 on the cleaned Lidar points under M."""

    type: Literal["lidar"] = "lidar"
    epsilon: float = Field(EPSILON, gt=0, description="truncation of the truncated L2, pixels "
                           "(not given in the paper)")
    warmup_steps: int = Field(0, ge=0, description="training steps, from step 0, that use a "
                              "plain L1 instead of the truncated L2 (0 = the paper: none)")


@LOSSES.register
class LidarLoss(ViewLoss):
    """Module form of :func:`lidar_loss`, with an optional L1 warm-up.

    The truncated L2 ignores every point farther than ``epsilon`` from the prediction, which
    early in training is most of them; ``warmup_steps > 0`` uses a plain L1 for the steps
    ``0 .. warmup_steps - 1`` (about 200 helped in a CPU experiment, docs/weights.md). The
    trainer passes the step as ``forward(..., step=...)``; ``step=None`` (evaluation) means
    after the warm-up: the truncated L2.
    """

    Spec = LidarLossSpec

    def __init__(self, epsilon: float = EPSILON, warmup_steps: int = 0):
        super().__init__()
        validate(LidarLossSpec, {"epsilon": epsilon, "warmup_steps": warmup_steps}, "lidar")
        self.epsilon, self.warmup_steps = epsilon, warmup_steps

    def warming_up(self, step: int | None) -> bool:
        """Whether ``step`` is in the L1 warm-up."""
        return step is not None and step < self.warmup_steps

    def forward(self, disparity: Tensor, lidar: Tensor, mask: Tensor | None = None, *,
                step: int | None = None) -> Tensor:
        return lidar_loss(disparity, lidar, mask, self.epsilon, l1=self.warming_up(step))

    def evaluate(self, view: View) -> tuple[Tensor, dict[str, Tensor]]:
        """On a view without Lidar (``lidar=None``) the value is 0: no point."""
        return self(view.disparity, view.lidar_or_zeros(), view.lidar_mask, step=view.step), {}

    def extra_repr(self) -> str:
        return f"epsilon={self.epsilon}, warmup_steps={self.warmup_steps}"
