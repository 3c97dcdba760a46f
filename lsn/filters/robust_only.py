"""The ``robust_only`` filter: keep every Lidar point.

The ablation in which the robust (truncated-L2) Lidar loss alone deals with noise; also
what the feedback loop uses before the feedback filter starts.
"""

from __future__ import annotations

from typing import Literal

from torch import Tensor, nn

from lsn.filters.base import FilterOutput, apply_masks, check_lidar_pair
from lsn.config.registries import FILTERS
from lsn.config.spec import Spec


class RobustOnlySpec(Spec):
    """Keep every point; noise is left to the robust Lidar loss."""

    type: Literal["robust_only"] = "robust_only"


def robust_only_filter(
    verify_left: Tensor | None,
    lidar_left: Tensor,
    verify_right: Tensor | None = None,
    lidar_right: Tensor | None = None,
) -> FilterOutput:
    """Every valid point kept: D^sc = D^s, M = (D^s > 0). Verify maps are ignored."""
    check_lidar_pair(lidar_left, lidar_right)
    keep = {"left": lidar_left > 0, "right": None if lidar_right is None else lidar_right > 0}
    return apply_masks({"left": lidar_left, "right": lidar_right}, keep)


@FILTERS.register
class RobustOnly(nn.Module):
    """Module form of :func:`robust_only`."""

    Spec = RobustOnlySpec

    def forward(self, verify_left: Tensor | None, lidar_left: Tensor,
                verify_right: Tensor | None = None,
                lidar_right: Tensor | None = None) -> FilterOutput:
        return robust_only_filter(verify_left, lidar_left, verify_right, lidar_right)
