"""``psm``: PSMNet's feature extractor (supplementary Table 1, "Stereo feature extraction").

The image branch of LidarStereoNet is PSMNet's (Chang & Chen, CVPR 2018) unchanged:

==========  =========================================  ==============  ===========
layer       kernel, stride                             channels        here
==========  =========================================  ==============  ===========
conv0_1..3  3x3, 2 then 3x3, 1 twice                   3/32, 32/32     ``firstconv``
conv1_n     [3x3, 1; 3x3, 1] x 3                       32/32           ``layer1``
conv2_n     [3x3, 2; 3x3, 1], then x 15                32/64, 64/64    ``layer2``
conv3_n     [3x3, 1; 3x3, 1] x 3                       64/128          ``layer3``
conv4_n     [3x3, 1; 3x3, 1] x 3, dilation 2           128/128         ``layer4``
branch1..4  average pooling 64, 32, 16, 8; 1x1 conv    128/32          ``branch1..4``
lastconv    3x3 then 1x1 on conv2_16 + conv4_3 +       320/128/32      ``lastconv``
            branch4..1
==========  =========================================  ==============  ===========

Output: 32 channels at 1/4 resolution. The table prints branch3's pooling as 64x16; the
released code (and PSMNet) pools 16x16, as here. conv4 is dilated by 2 in PSMNet and the
released code, although the table does not say so. Module and parameter names follow
PSMNet's, so PSMNet-family checkpoints load (see :mod:`lsn.pretrained`).

``width`` scales every layer (PSMNet: 32) and ``blocks`` sets the residual blocks per stage
(PSMNet: 3, 16, 3, 3) for small CPU variants. A pooling window larger than the feature map
(tiny images) is clamped to the map, so any size of at least 4x4 pixels works; at the sizes
the paper uses (feature maps of 64 or more) the branches are exactly PSMNet's.

This file also holds the PSMNet building blocks the other components share: :func:`conv_bn`,
:class:`BasicBlock` (the initialisation is :func:`lsn.weight_init.init_psmnet_`).
"""

from __future__ import annotations

from typing import Literal

import torch
import torch.nn.functional as F
from pydantic import Field, PositiveInt, field_validator
from torch import Tensor, nn

from lsn.errors import InputError, size_text
from lsn.weight_init import init_psmnet_
from lsn.config.registries import ENCODERS
from lsn.config.spec import Spec


def conv_bn(in_channels: int, out_channels: int, kernel_size: int, stride: int = 1,
            dilation: int = 1) -> nn.Sequential:
    """PSMNet's ``convbn``: a bias-free 2D convolution ("same" padding) and batch norm."""
    padding = dilation * (kernel_size - 1) // 2
    return nn.Sequential(
        nn.Conv2d(in_channels, out_channels, kernel_size, stride, padding, dilation, bias=False),
        nn.BatchNorm2d(out_channels),
    )


class BasicBlock(nn.Module):
    """PSMNet's residual block: conv-bn-relu, conv-bn, plus the (projected) input.

    As in PSMNet there is no ReLU after the sum. ``(B, C_in, H, W) -> (B, C, H/s, W/s)``.
    """

    def __init__(self, in_channels: int, channels: int, stride: int = 1, dilation: int = 1):
        super().__init__()
        self.conv1 = nn.Sequential(conv_bn(in_channels, channels, 3, stride, dilation),
                                   nn.ReLU(inplace=True))
        self.conv2 = conv_bn(channels, channels, 3, 1, dilation)
        self.downsample = None
        if stride != 1 or in_channels != channels:
            self.downsample = nn.Sequential(
                nn.Conv2d(in_channels, channels, 1, stride, bias=False), nn.BatchNorm2d(channels))

    def forward(self, x: Tensor) -> Tensor:
        out = self.conv2(self.conv1(x))
        return out + (x if self.downsample is None else self.downsample(x))


def residual_stage(in_channels: int, channels: int, blocks: int, stride: int = 1,
                   dilation: int = 1) -> nn.Sequential:
    """``blocks`` :class:`BasicBlock` s, the first with ``stride`` (PSMNet's ``_make_layer``)."""
    layers = [BasicBlock(in_channels, channels, stride, dilation)]
    layers += [BasicBlock(channels, channels, 1, dilation) for _ in range(blocks - 1)]
    return nn.Sequential(*layers)


class ClampedAvgPool2d(nn.Module):
    """Average pooling with window and stride ``size``, clamped to the input's extent.

    ``(B, C, H, W) -> (B, C, H // k_h, W // k_w)`` with ``k = min(size, extent)``: PSMNet's
    pyramid pooling, defined also on maps smaller than the window.
    """

    def __init__(self, size: int):
        super().__init__()
        self.size = size

    def forward(self, x: Tensor) -> Tensor:
        k = (min(self.size, x.shape[-2]), min(self.size, x.shape[-1]))
        return F.avg_pool2d(x, k, k)


class PoolBranch(nn.Sequential):
    """One pyramid pooling branch: clamped average pooling, 1x1 conv-bn, ReLU.

    ``(B, C_in, h, w) -> (B, C, h // k, w // k)``; names as in PSMNet (``0``, ``1``, ``2``).
    """

    def __init__(self, size: int, in_channels: int, channels: int):
        super().__init__(ClampedAvgPool2d(size), conv_bn(in_channels, channels, 1),
                         nn.ReLU(inplace=True))

    def forward(self, x: Tensor) -> Tensor:
        pooled = self[0](x)
        if self.training and pooled.shape[0] * pooled.shape[-2] * pooled.shape[-1] == 1:
            raise InputError(
                f"psm: a pooling window of {self[0].size} on a {size_text(*x.shape[-2:])} "
                "feature map leaves one value per channel, which batch norm cannot "
                "normalise in training; use a batch of 2 or more, larger images or smaller "
                "pool_sizes")
        return self[2](self[1](pooled))

    def extra_repr(self) -> str:
        return f"size={self[0].size}"


class PSMEncoderSpec(Spec):
    """PSMNet feature extractor (supplementary Table 1): 32 channels at 1/4 resolution."""

    type: Literal["psm"] = "psm"
    channels: int = Field(32, ge=1, description="output channels (lastconv)")
    width: int = Field(32, ge=1, description="base width: conv0/conv1 and each branch; "
                       "conv2 has 2x, conv3/conv4 4x")
    blocks: tuple[PositiveInt, PositiveInt, PositiveInt, PositiveInt] = Field(
        (3, 16, 3, 3), description="residual blocks in conv1, conv2, conv3, conv4")
    pool_sizes: tuple[int, ...] = Field(
        (64, 32, 16, 8), description="pooling windows of branch1, branch2, ... (feature px)")
    dilation: int = Field(2, ge=1, description="dilation of conv4")


    @field_validator("pool_sizes")
    @classmethod
    def _positive_pools(cls, sizes: tuple[int, ...]) -> tuple[int, ...]:
        if any(s < 1 for s in sizes):
            raise InputError(f"pooling windows must be >= 1, got {sizes}")
        return sizes


@ENCODERS.register
class PSMEncoder(nn.Module):
    """PSMNet's feature extractor: ``(B, C_in, H, W)`` -> ``(B, channels, H/4, W/4)``.

    The input is a normalised image in [-1, 1] (the model maps [0, 1] images there), with
    a fourth channel for early fusion. H and W should be multiples of 4.

    Args:
        channels: output channels (32).
        width: base width (32); see :class:`PSMEncoderSpec`.
        blocks: residual blocks per stage (3, 16, 3, 3).
        pool_sizes: windows of the pyramid pooling branches (64, 32, 16, 8).
        dilation: dilation of the last stage (2).
        in_channels: input channels, set by the model: 3, or 4 with early fusion.

    Example:
        >>> enc = PSMEncoder(channels=8, width=4, blocks=(1, 1, 1, 1))
        >>> enc(torch.zeros(1, 3, 32, 64)).shape
        torch.Size([1, 8, 8, 16])
    """

    Spec = PSMEncoderSpec
    stride = 4

    def __init__(self, channels: int = 32, width: int = 32,
                 blocks: tuple[int, int, int, int] = (3, 16, 3, 3),
                 pool_sizes: tuple[int, ...] = (64, 32, 16, 8), dilation: int = 2, *,
                 in_channels: int = 3):
        super().__init__()
        w = width
        self.in_channels = in_channels
        self.out_channels = channels
        self.firstconv = nn.Sequential(
            conv_bn(in_channels, w, 3, 2), nn.ReLU(inplace=True),
            conv_bn(w, w, 3, 1), nn.ReLU(inplace=True),
            conv_bn(w, w, 3, 1), nn.ReLU(inplace=True),
        )
        self.layer1 = residual_stage(w, w, blocks[0])
        self.layer2 = residual_stage(w, 2 * w, blocks[1], stride=2)
        self.layer3 = residual_stage(2 * w, 4 * w, blocks[2])
        self.layer4 = residual_stage(4 * w, 4 * w, blocks[3], dilation=dilation)
        self.branch_names = [f"branch{i + 1}" for i in range(len(pool_sizes))]
        for name, size in zip(self.branch_names, pool_sizes):
            self.add_module(name, PoolBranch(size, 4 * w, w))
        self.lastconv = nn.Sequential(
            conv_bn(2 * w + 4 * w + len(pool_sizes) * w, 4 * w, 3), nn.ReLU(inplace=True),
            nn.Conv2d(4 * w, channels, 1, bias=False),
        )
        init_psmnet_(self)

    def forward(self, image: Tensor) -> Tensor:
        x = self.layer1(self.firstconv(image))
        raw = self.layer2(x)                       # conv2_16, 1/4
        skip = self.layer4(self.layer3(raw))       # conv4_3
        size = skip.shape[-2:]
        # PSMNet concatenates the branches from the finest pooling to the coarsest.
        branches = [F.interpolate(getattr(self, n)(skip), size, mode="bilinear",
                                  align_corners=True) for n in reversed(self.branch_names)]
        return self.lastconv(torch.cat([raw, skip, *branches], dim=1))
