"""``dense_resnet``: a plain (dense) residual CNN as the Lidar branch.

The "standard CNN" that Section 4.1 compares with the sparsity-invariant branch (Ma et al.
and Jaritz et al. feed sparse depth to ordinary convolutions): the sparse disparity map and
its validity mask enter as two dense channels, zeros included, and go through PSMNet-style
residual stages. The paper found such a network needs to be much deeper (a ResNet-38
encoder, 13675.25K parameters against 25.87K) to do as well; ``width`` and ``blocks`` set
its size. The default (about 2.1M parameters) sits between the two.

Layout: a stride-2 3x3 stem, then three residual stages of ``width``, ``2 width`` and
``4 width`` channels with strides 1, 2, 1 (so the output is at 1/4 resolution), then a 1x1
convolution to ``channels``.
"""

from __future__ import annotations

from typing import Literal

import torch
from pydantic import Field, PositiveInt
from torch import Tensor, nn

from lsn.encoders.psm import conv_bn, residual_stage
from lsn.weight_init import init_psmnet_
from lsn.config.registries import ENCODERS
from lsn.config.spec import Spec


class DenseResNetSpec(Spec):
    """Dense residual Lidar encoder (the paper's "standard CNN" comparison)."""

    type: Literal["dense_resnet"] = "dense_resnet"
    channels: int = Field(16, ge=1, description="output channels")
    width: int = Field(32, ge=1, description="channels of the first stage (then 2x, 4x)")
    blocks: tuple[PositiveInt, PositiveInt, PositiveInt] = Field(
        (3, 4, 6), description="residual blocks per stage")



@ENCODERS.register
class DenseResNetEncoder(nn.Module):
    """Dense Lidar features: ``(disparity, mask)`` (B, 1, H, W) -> (B, channels, H/4, W/4).

    Args:
        channels: output channels (16).
        width: channels of the first stage (32).
        blocks: residual blocks of the three stages (3, 4, 6).

    Example:
        >>> enc = DenseResNetEncoder(width=4, blocks=(1, 1, 1))
        >>> d = torch.zeros(1, 1, 32, 64)
        >>> enc(d, (d > 0).float()).shape
        torch.Size([1, 16, 8, 16])
    """

    Spec = DenseResNetSpec
    stride = 4

    def __init__(self, channels: int = 16, width: int = 32,
                 blocks: tuple[int, int, int] = (3, 4, 6)):
        super().__init__()
        w = width
        self.out_channels = channels
        self.stem = nn.Sequential(conv_bn(2, w, 3, 2), nn.ReLU(inplace=True))
        self.layer1 = residual_stage(w, w, blocks[0])
        self.layer2 = residual_stage(w, 2 * w, blocks[1], stride=2)
        self.layer3 = residual_stage(2 * w, 4 * w, blocks[2])
        self.head = nn.Conv2d(4 * w, channels, 1, bias=False)
        init_psmnet_(self)

    def forward(self, disparity: Tensor, mask: Tensor) -> Tensor:
        x = self.stem(torch.cat([disparity * mask, mask], dim=1))
        return self.head(self.layer3(self.layer2(self.layer1(x))))
