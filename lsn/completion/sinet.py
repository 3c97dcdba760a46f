"""``sinet``: the sparsity-invariant CNN of Uhrig et al. ("Sparsity Invariant CNNs", 3DV
2017), a depth-completion baseline that sees the Lidar alone.

Five sparsity-invariant convolutions (:class:`lsn.encoders.sparse_conv.SparseConv2d`, the
layer of lsn's own Lidar branch) with kernels 11, 7, 5, 3, 3 and 16 channels, each followed
by a ReLU, all at full resolution (stride 1), then a 1x1 sparse convolution to one
channel: the dense disparity. Every layer sees only the valid inputs under its kernel and
normalises by how many there are, and passes on the max-pooled mask; a pixel that no valid
input reaches through the whole stack gets the last layer's bias.

The disparity is divided by ``scale`` (px) on the way in and the output multiplied by it,
so the weights work with values of order 1. The image is not used.

The weights are kept at the scale of an ordinary convolution: a layer uses ``k^2 C_in``
times its stored weight, so that over a kernel full of valid inputs it computes the ordinary
convolution, and over a partly valid one that convolution rescaled by the inverse of the
valid share (as partial convolutions put it). The function is Uhrig et al.'s; stored at the
normalised scale, its weights would have to reach ``k^2 C_in`` times larger values, which an
optimiser at an ordinary learning rate takes thousands of steps to do.
"""

from __future__ import annotations

from typing import Literal

import torch.nn.functional as F
from pydantic import Field
from torch import Tensor, nn

from lsn.completion.base import completion_inputs
from lsn.encoders.sparse_conv import OddKernels, SparseConv2d, sparse_conv2d
from lsn.weight_init import init_psmnet_
from lsn.config.registries import COMPLETION
from lsn.config.spec import Spec


class SINetSpec(Spec):
    """Sparsity-invariant CNN on the Lidar alone (Uhrig et al., 3DV 2017)."""

    type: Literal["sinet"] = "sinet"
    channels: int = Field(16, ge=1, description="channels of every sparse layer")
    kernels: OddKernels = Field((11, 7, 5, 3, 3), description="odd kernel sizes of the "
                                "sparse layers (stride 1)")
    scale: float = Field(64.0, gt=0, description="px: the disparity is divided by this on "
                         "the way in and the output multiplied by it")


@COMPLETION.register
class SINet(nn.Module):
    """Dense disparity from the Lidar alone: ``(image, lidar) -> (B, 1, H, W)`` px.

    Args:
        channels: channels of every sparse layer (16).
        kernels: kernel sizes of the sparse layers (11, 7, 5, 3, 3).
        scale: px; inputs are divided by it and the output multiplied by it (64).

    ``forward(image, lidar, mask=None)``: ``image`` (B, 3, H, W) is ignored (it may be
    None); ``lidar`` (B, 1, H, W) is the sparse disparity in px, 0 where there is no point;
    ``mask`` (B, 1, H, W), 1 at the points, is ``lidar > 0`` by default. Values of ``lidar``
    where ``mask`` is 0 do not change the output.

    Example:
        >>> import torch
        >>> lidar = torch.zeros(1, 1, 16, 32); lidar[..., ::3, ::3] = 10.0
        >>> SINet()(None, lidar).shape
        torch.Size([1, 1, 16, 32])
    """

    Spec = SINetSpec
    uses_image = False

    def __init__(self, channels: int = 16, kernels: tuple[int, ...] = (11, 7, 5, 3, 3),
                 scale: float = 64.0):
        super().__init__()
        SINetSpec(channels=channels, kernels=kernels, scale=scale)  # validate
        self.scale = float(scale)
        self.layers = nn.ModuleList(
            SparseConv2d(1 if i == 0 else channels, channels, k) for i, k in enumerate(kernels))
        self.output = SparseConv2d(channels, 1, 1)
        init_psmnet_(self)

    def forward(self, image: Tensor | None, lidar: Tensor, mask: Tensor | None = None
                ) -> Tensor:
        _, lidar, mask = completion_inputs(image, lidar, mask, needs_image=False)
        x, m = lidar / self.scale, mask
        for layer in self.layers:
            x, m = _layer(layer, x, m)
            x = F.relu(x)
        x, _ = _layer(self.output, x, m)
        return x * self.scale


def _layer(layer: SparseConv2d, x: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
    """``layer`` applied with its weight at the scale of an ordinary convolution (times the
    number of its inputs, ``k^2 C_in``: see the module)."""
    weight = layer.conv.weight
    gain = weight.shape[1] * weight.shape[2] * weight.shape[3]
    return sparse_conv2d(x, mask, weight * gain, layer.bias, layer.stride)
