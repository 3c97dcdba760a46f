"""The feedback filter: keep the Lidar points that agree with the Verify phase.

Section 3.2 of the paper: "We then compare (D_l^v, D_r^v) and (D_l^s, D_r^s) and retain
the sparse Lidar points (D_l^sc, D_r^sc) that are consistent in both stereo matching
and Lidar measurements." A point is kept where

    |D^v - D^s| <= max(threshold_px, threshold_rel * D^s)

that is, it is removed only when its disagreement exceeds both the absolute and the
relative threshold (the same two-part rule as KITTI's bad pixel).
"""

from __future__ import annotations

from typing import Literal

import torch
from pydantic import Field
from torch import Tensor, nn

from lsn.checks import check_disparity_layout, check_same_size
from lsn.errors import InputError
from lsn.filters.base import FilterOutput, apply_masks, check_lidar_pair
from lsn.config.registries import FILTERS
from lsn.config.spec import Spec


class FeedbackFilterSpec(Spec):
    """Keep Lidar points within a pixel or relative distance of the Verify disparity."""

    type: Literal["feedback"] = "feedback"
    threshold_px: float = Field(3.0, gt=0, description="absolute agreement threshold, px")
    threshold_rel: float = Field(
        0.05, ge=0, description="relative agreement threshold, fraction of the Lidar disparity")


def feedback_filter(
    verify_left: Tensor,
    lidar_left: Tensor,
    verify_right: Tensor | None = None,
    lidar_right: Tensor | None = None,
    *,
    threshold_px: float = 3.0,
    threshold_rel: float = 0.05,
) -> FilterOutput:
    """Clean Lidar disparities against the Verify-phase disparities.

    Args:
        verify_left: D_l^v, (B, 1, H, W) px, the network's output without gradients.
        lidar_left: D_l^s, (B, 1, H, W) px, 0 where there is no point.
        verify_right, lidar_right: the same for the right view, or None.
        threshold_px, threshold_rel: see the module docstring.

    Returns:
        :class:`FilterOutput` with D^sc, the masks M and the kept/removed counts.
    """
    check_lidar_pair(lidar_left, lidar_right)
    check_disparity_layout(verify_left, "verify_left")
    check_same_size([("lidar_left", lidar_left), ("verify_left", verify_left)])
    if (verify_right is None) != (lidar_right is None):
        raise InputError("verify_right: expected a right Verify disparity exactly when "
                         f"lidar_right is given, got verify_right={_given(verify_right)}, "
                         f"lidar_right={_given(lidar_right)}")
    keep = {"left": agrees(verify_left, lidar_left, threshold_px, threshold_rel), "right": None}
    if lidar_right is not None:
        check_disparity_layout(verify_right, "verify_right")
        check_same_size([("lidar_right", lidar_right), ("verify_right", verify_right)])
        keep["right"] = agrees(verify_right, lidar_right, threshold_px, threshold_rel)
    return apply_masks({"left": lidar_left, "right": lidar_right}, keep)


def agrees(verify: Tensor, lidar: Tensor, px: float, rel: float) -> Tensor:
    """Where the Verify disparity ``verify`` agrees with the Lidar ``lidar`` (both px, the
    same shape): ``|D^v - D^s| <= max(px, rel * D^s)``, bool (no check of which pixels hold
    a point)."""
    error = (verify.detach() - lidar).abs()
    return error <= torch.clamp(rel * lidar, min=px)


def _given(x: Tensor | None) -> str:
    return "None" if x is None else "a tensor"


@FILTERS.register
class FeedbackFilter(nn.Module):
    """Module form of :func:`feedback_filter`."""

    Spec = FeedbackFilterSpec

    def __init__(self, threshold_px: float = 3.0, threshold_rel: float = 0.05):
        super().__init__()
        self.threshold_px = threshold_px
        self.threshold_rel = threshold_rel

    def forward(self, verify_left: Tensor, lidar_left: Tensor, verify_right: Tensor | None = None,
                lidar_right: Tensor | None = None) -> FilterOutput:
        return feedback_filter(verify_left, lidar_left, verify_right, lidar_right,
                               threshold_px=self.threshold_px, threshold_rel=self.threshold_rel)
