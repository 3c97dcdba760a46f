"""``s2d``: the RGB + sparse-depth encoder-decoder of Ma & Karaman ("Sparse-to-Dense: Depth
Prediction from Sparse Depth Samples and a Single Image", ICRA 2018), a depth-completion
baseline, at a width a CPU trains in minutes.

The image and the sparse disparity (divided by ``scale``, px) enter as one tensor of 4
channels, 5 with the validity mask (``use_mask``), zeros where there is no point, and go
through ordinary (dense) convolutions, as Ma & Karaman feed their RGBd input to a ResNet:

- encoder: a 7x7 stride-2 stem (convolution, batch norm, ReLU), then four residual stages
  of ``width``, 2, 4 and 8 ``width`` channels with strides 1, 2, 2, 2 (ResNet's basic
  blocks, ``blocks`` per stage, a ReLU after each sum): 1/16 resolution;
- a 1x1 convolution and batch norm to half the channels (their ``conv2``);
- decoder: three up-projections (Laina et al., 3DV 2016: a 2x un-pooling that puts each
  value at the top-left of its 2x2 cell, then a 5x5 conv-bn-relu and 3x3 conv-bn branch
  plus a 5x5 conv-bn projection, summed and rectified), each halving the channels: 1/2
  resolution; a 3x3 convolution to one channel and a bilinear 2x upsampling (their
  ``conv3`` and ``bilinear``).

Inputs whose height or width is not a multiple of 16 are padded (the image by replicating
its border, the Lidar with no points) and the output cropped back.
"""

from __future__ import annotations

from typing import Literal

import torch
import torch.nn.functional as F
from pydantic import Field, PositiveInt
from torch import Tensor, nn

from lsn.completion.base import completion_inputs
from lsn.encoders.psm import conv_bn
from lsn.weight_init import init_psmnet_
from lsn.config.registries import COMPLETION
from lsn.config.spec import Spec

STRIDE = 16
"""The encoder's total stride: inputs are padded to a multiple of it."""


class S2DSpec(Spec):
    """RGB + sparse-disparity encoder-decoder (Ma & Karaman, ICRA 2018), small."""

    type: Literal["s2d"] = "s2d"
    width: int = Field(16, ge=2, description="channels of the stem and the first stage "
                       "(then 2x, 4x, 8x)")
    blocks: tuple[PositiveInt, PositiveInt, PositiveInt, PositiveInt] = Field(
        (1, 1, 1, 1), description="residual blocks per encoder stage")
    use_mask: bool = Field(True, description="give the validity mask as a fifth channel")
    scale: float = Field(64.0, gt=0, description="px: the disparity is divided by this on "
                         "the way in and the output multiplied by it")


class ResidualBlock(nn.Module):
    """ResNet's basic block: conv-bn-relu, conv-bn, plus the (projected) input, then ReLU."""

    def __init__(self, in_channels: int, channels: int, stride: int = 1):
        super().__init__()
        self.conv1 = nn.Sequential(conv_bn(in_channels, channels, 3, stride), nn.ReLU())
        self.conv2 = conv_bn(channels, channels, 3)
        self.downsample = None
        if stride != 1 or in_channels != channels:
            self.downsample = conv_bn(in_channels, channels, 1, stride)

    def forward(self, x: Tensor) -> Tensor:
        shortcut = x if self.downsample is None else self.downsample(x)
        return F.relu(self.conv2(self.conv1(x)) + shortcut)


def unpool(x: Tensor) -> Tensor:
    """2x un-pooling: ``(B, C, H, W) -> (B, C, 2H, 2W)``, each value at the top-left of its
    2x2 cell, zeros elsewhere."""
    b, c, h, w = x.shape
    return F.pad(x[:, :, :, None, :, None], (0, 1, 0, 0, 0, 1)).reshape(b, c, 2 * h, 2 * w)


class UpProjection(nn.Module):
    """Laina et al.'s up-projection: ``(B, C_in, H, W) -> (B, C_out, 2H, 2W)``."""

    def __init__(self, in_channels: int, channels: int):
        super().__init__()
        self.branch = nn.Sequential(conv_bn(in_channels, channels, 5), nn.ReLU(),
                                    conv_bn(channels, channels, 3))
        self.projection = conv_bn(in_channels, channels, 5)

    def forward(self, x: Tensor) -> Tensor:
        x = unpool(x)
        return F.relu(self.branch(x) + self.projection(x))


@COMPLETION.register
class S2D(nn.Module):
    """Dense disparity from an image and a sparse disparity: ``(image, lidar) -> (B, 1, H, W)``.

    Args:
        width: channels of the stem and the first stage (16).
        blocks: residual blocks of the four encoder stages (1, 1, 1, 1).
        use_mask: give the validity mask as an input channel (True).
        scale: px; the disparity is divided by it and the output multiplied by it (64).

    ``forward(image, lidar, mask=None)``: ``image`` (B, 3, H, W) in [0, 1]; ``lidar``
    (B, 1, H, W) px, 0 where there is no point; ``mask`` (B, 1, H, W), 1 at the points,
    ``lidar > 0`` by default (values off it are ignored).

    Example:
        >>> import torch
        >>> net = S2D(width=4).eval()
        >>> lidar = torch.zeros(1, 1, 20, 36); lidar[..., ::3, ::3] = 10.0
        >>> net(torch.rand(1, 3, 20, 36), lidar).shape
        torch.Size([1, 1, 20, 36])
    """

    Spec = S2DSpec
    uses_image = True

    def __init__(self, width: int = 16, blocks: tuple[int, int, int, int] = (1, 1, 1, 1),
                 use_mask: bool = True, scale: float = 64.0):
        super().__init__()
        S2DSpec(width=width, blocks=blocks, use_mask=use_mask, scale=scale)  # validate
        self.use_mask, self.scale = bool(use_mask), float(scale)
        self.stem = nn.Sequential(conv_bn(5 if use_mask else 4, width, 7, 2), nn.ReLU())
        stages, channels = [], width
        for i, count in enumerate(blocks):
            out = width * 2 ** i
            stages += [ResidualBlock(channels if j == 0 else out, out, 2 if i and not j else 1)
                       for j in range(count)]
            channels = out
        self.encoder = nn.Sequential(*stages)
        self.bottleneck = conv_bn(channels, channels // 2, 1)
        channels //= 2
        ups = []
        for _ in range(3):
            ups.append(UpProjection(channels, max(channels // 2, 1)))
            channels = max(channels // 2, 1)
        self.decoder = nn.Sequential(*ups)
        self.output = nn.Conv2d(channels, 1, 3, 1, 1)
        init_psmnet_(self)

    def forward(self, image: Tensor, lidar: Tensor, mask: Tensor | None = None) -> Tensor:
        image, lidar, mask = completion_inputs(image, lidar, mask)
        height, width = lidar.shape[-2:]
        pad_h, pad_w = -height % STRIDE, -width % STRIDE
        parts = [image.to(lidar.dtype), lidar / self.scale] + ([mask] if self.use_mask else [])
        if pad_h or pad_w:
            image_part = F.pad(parts[0], (0, pad_w, 0, pad_h), mode="replicate")
            parts = [image_part] + [F.pad(p, (0, pad_w, 0, pad_h)) for p in parts[1:]]
        x = self.stem(torch.cat(parts, dim=1))
        x = self.decoder(self.bottleneck(self.encoder(x)))
        x = F.interpolate(self.output(x), scale_factor=2, mode="bilinear", align_corners=False)
        return x[..., :height, :width] * self.scale
