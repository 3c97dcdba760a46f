"""``none``: no Lidar branch (pure stereo; the paper's "no fusion" and "Stereo" rows)."""

from __future__ import annotations

from typing import Literal

from torch import Tensor, nn

from lsn.config.registries import ENCODERS
from lsn.config.spec import Spec


class NoLidarSpec(Spec):
    """No Lidar features: the matching sees image features only."""

    type: Literal["none"] = "none"


@ENCODERS.register
class NoLidarEncoder(nn.Module):
    """``(disparity, mask)`` (B, 1, H, W) -> an empty (B, 0, H/4, W/4) feature map.

    Concatenating the empty map leaves the image features unchanged, so a model without a
    Lidar branch runs through the same code as one with it.

    Example:
        >>> import torch
        >>> d = torch.zeros(2, 1, 32, 64)
        >>> NoLidarEncoder()(d, d).shape
        torch.Size([2, 0, 8, 16])
    """

    Spec = NoLidarSpec
    stride = 4
    out_channels = 0

    def forward(self, disparity: Tensor, mask: Tensor) -> Tensor:
        b, _, h, w = disparity.shape
        return disparity.new_zeros(b, 0, -(-h // self.stride), -(-w // self.stride))
