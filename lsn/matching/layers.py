"""3D layers on volumes laid out ``(B, C, H, W, D)``, with PSMNet's parameters.

The parameters keep PyTorch's and PSMNet's layout (``(C_out, C_in, k_D, k_H, k_W)`` for a
convolution), so PSMNet-family checkpoints load unchanged; each call permutes the kernel
to the disparity-last volume (a few kilobytes). See :mod:`lsn.matching.cost_volume` for why
the volume is disparity-last and channels-last.

:class:`ConvBN3d` folds its batch norm into the convolution in eval mode: one pass over the
volume instead of three (convolution, normalisation, and the copy between them).
"""

from __future__ import annotations

from typing import Callable

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def _hwd(t: tuple[int, int, int]) -> tuple[int, int, int]:
    """(D, H, W)-ordered stride/padding/dilation -> (H, W, D)."""
    return (t[1], t[2], t[0])


class Conv3d(nn.Conv3d):
    """:class:`torch.nn.Conv3d` applied to ``(B, C, H, W, D)`` volumes."""

    def forward(self, x: Tensor) -> Tensor:
        return self.conv(x, self.weight, self.bias)

    def conv(self, x: Tensor, weight: Tensor, bias: Tensor | None) -> Tensor:
        weight = weight.permute(0, 1, 3, 4, 2)
        if self._by_rows(x, weight):
            return _one_channel_by_rows(x, weight, bias)
        return F.conv3d(x, weight, bias, _hwd(self.stride), _hwd(self.padding),
                        _hwd(self.dilation), self.groups)

    def _by_rows(self, x: Tensor, weight: Tensor) -> bool:
        """Whether :func:`_one_channel_by_rows` computes this call: a 3x3x3 "same"
        convolution into one channel (the classifiers' last layer) on a channels-last CPU
        volume, without gradients (oneDNN runs such a 3D convolution at a sixth of its
        usual rate; its values are the same up to the order of the sums)."""
        return (x.device.type == "cpu" and not torch.is_grad_enabled() and x.dim() == 5
                and weight.shape[0] == 1 and tuple(weight.shape[2:]) == (3, 3, 3)
                and self.stride == (1, 1, 1) and self.padding == (1, 1, 1)
                and self.dilation == (1, 1, 1) and self.groups == 1
                and x.is_contiguous(memory_format=torch.channels_last_3d))


def _one_channel_by_rows(x: Tensor, weight: Tensor, bias: Tensor | None) -> Tensor:
    """A 3x3x3 convolution ("same" padding) of ``x`` (B, C, h, w, D), channels-last, into one
    channel: (B, 1, h, w, D).

    Each row ``y`` of the volume is a channels-last image (C, w, D) without a copy, so one 2D
    convolution over (w, D) gives, for every row, its three 3x3 kernel slices' sums (one
    output channel per row offset); the output row ``y`` adds those of rows ``y - 1``,
    ``y`` and ``y + 1``. ``weight`` is (1, C, 3, 3, 3) in the volume's axis order (h, w, D).
    """
    batch, _, height, width, planes = x.shape
    rows = x.permute(0, 2, 1, 3, 4).reshape(batch * height, x.shape[1], width, planes)
    slices = F.conv2d(rows, weight[0].transpose(0, 1), padding=1)  # (B h, 3, w, D)
    slices = slices.view(batch, height, 3, width, planes)
    out = slices[:, :, 1].clone()
    out[:, 1:] += slices[:, :-1, 0]
    out[:, :-1] += slices[:, 1:, 2]
    if bias is not None:
        out += bias[0]
    return out.unsqueeze(1)


class ConvTranspose3d(nn.ConvTranspose3d):
    """:class:`torch.nn.ConvTranspose3d` applied to ``(B, C, H, W, D)`` volumes."""

    def forward(self, x: Tensor) -> Tensor:
        return self.conv(x, self.weight, self.bias)

    def conv(self, x: Tensor, weight: Tensor, bias: Tensor | None) -> Tensor:
        return F.conv_transpose3d(x, weight.permute(0, 1, 3, 4, 2), bias, _hwd(self.stride),
                                  _hwd(self.padding), _hwd(self.output_padding), self.groups,
                                  _hwd(self.dilation))


class ConvBN3d(nn.Sequential):
    """PSMNet's ``convbn_3d``: a bias-free (transposed) 3D convolution then batch norm.

    Children ``0`` (the convolution) and ``1`` (the batch norm), as in PSMNet. In eval mode
    the normalisation is folded into the convolution's weight and bias.
    """

    def __init__(self, conv: Conv3d | ConvTranspose3d):
        super().__init__(conv, nn.BatchNorm3d(conv.out_channels))

    def forward(self, x: Tensor) -> Tensor:
        return self.apply_to(lambda weight, bias: self[0].conv(x, weight, bias))

    def apply_to(self, conv: Callable[[Tensor, Tensor | None], Tensor]) -> Tensor:
        """The layer with its convolution computed by ``conv(weight, bias)``.

        ``conv`` receives the parameters in PyTorch's layout (for the layer's own input,
        ``self[0].conv(x, weight, bias)``); it lets a caller compute the same convolution
        another way (:func:`lsn.matching.cost_volume.concat_volume_conv`)."""
        module, bn = self[0], self[1]
        if bn.training or bn.running_mean is None:
            return bn(conv(module.weight, module.bias))
        scale = bn.weight * (bn.running_var + bn.eps).rsqrt()
        shift = bn.bias - bn.running_mean * scale
        if module.bias is not None:
            shift = shift + module.bias * scale
        axis = 1 if isinstance(module, nn.ConvTranspose3d) else 0  # the output-channel axis
        shape = [1] * 5
        shape[axis] = -1
        return conv(module.weight * scale.view(shape), shift)


def conv_bn_3d(in_channels: int, out_channels: int, stride: int = 1) -> ConvBN3d:
    """A 3x3x3 convolution ("same" padding) and batch norm."""
    return ConvBN3d(Conv3d(in_channels, out_channels, 3, stride, 1, bias=False))


def deconv_bn_3d(in_channels: int, out_channels: int) -> ConvBN3d:
    """A 3x3x3 transposed convolution that doubles every axis, and batch norm."""
    return ConvBN3d(ConvTranspose3d(in_channels, out_channels, 3, 2, 1, output_padding=1,
                                    bias=False))
