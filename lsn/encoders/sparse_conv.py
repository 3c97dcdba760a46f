"""``sparse_conv``: the sparsity-invariant Lidar branch (Section 4.1; Uhrig et al., 3DV 2017).

A sparsity-invariant convolution sees only the valid inputs under its kernel and
normalises by how many there are:

    y(u) = sum_k w_k * (m * x)(u + k) / max(n(u), 1e-5) + b,    m'(u) = max_k m(u + k)

with ``m`` the validity mask (1 where the Lidar has a point), ``n(u)`` the number of valid
input values under the kernel at ``u`` (valid pixels times input channels, as the released
code counts them) and ``m'`` the mask passed on to the next layer (max-pooling with the
layer's kernel and stride). A region with no valid input gives ``b`` and stays invalid.

The branch (supplementary Table 1, "Lidar feature extraction"): five such layers with
kernels 11, 7, 5, 3, 3 and 16 channels, each followed by a ReLU, then a convolution over
``[features, mask]`` (17 -> 16 channels). Two layouts of the same idea:

- ``released`` (the authors' code and the table): strides 1, 2, 1, 2, 1, so the features
  are at 1/4 resolution after the sparse layers, and a 1x1 final convolution.
- ``paper`` (the text of Section 4.1): stride-1 sparse layers at full resolution, then a
  plain convolution with stride 4. Its kernel is 1x1, which is what the paper's count of
  25.87K parameters implies (both layouts have 25,856).
"""

from __future__ import annotations

from typing import Annotated, Literal

import torch
import torch.nn.functional as F
from pydantic import AfterValidator, Field, model_validator
from torch import Tensor, nn

from lsn.checks import check_shape
from lsn.errors import InputError
from lsn.weight_init import init_psmnet_
from lsn.config.registries import ENCODERS
from lsn.config.spec import Spec


def sparse_conv2d(x: Tensor, mask: Tensor, weight: Tensor, bias: Tensor | None = None,
                  stride: int = 1, eps: float = 1e-5, *, channels_last: bool = False
                  ) -> tuple[Tensor, Tensor]:
    """Sparsity-invariant convolution with "same" padding.

    Args:
        x: input features, (B, C_in, H, W); values where ``mask`` is 0 are ignored.
        mask: validity, (B, 1, H, W), 1 at valid pixels and 0 elsewhere.
        weight: (C_out, C_in, k, k), k odd.
        bias: (C_out,) or None.
        stride: the convolution's (and the mask pooling's) stride.
        eps: the smallest count divided by (a guard for regions with no valid input).
        channels_last: a one-channel input's shifted columns stored channels-last (see
            :func:`_conv`): for inference only (no weight gradient then).

    Returns:
        The features (B, C_out, H', W') and the propagated mask (B, 1, H', W').

    Example:
        >>> x, m = torch.ones(1, 1, 8, 8), torch.zeros(1, 1, 8, 8)
        >>> m[..., ::2, ::2] = 1
        >>> y, m2 = sparse_conv2d(x * 5, m, torch.ones(1, 1, 3, 3))
        >>> float(y[0, 0, 4, 4]), float(m2.min())
        (5.0, 1.0)
    """
    check_shape(mask, "mask", "B, C, H, W", channels=1)
    k = weight.shape[-1]
    pad = (k - 1) // 2
    out = _conv(x * mask, weight, stride, pad, channels_last)
    valid = box_count(mask, k, stride)  # n(u) / C_in
    out = out / (valid * x.shape[1]).clamp_min(eps)
    if bias is not None:
        out = out + bias.view(1, -1, 1, 1)
    # m' = max_k m(u + k): for a 0/1 mask, 1 exactly where a valid pixel is under the kernel
    return out, (valid > 0).to(mask.dtype)


def _conv(x: Tensor, weight: Tensor, stride: int, pad: int, channels_last: bool = False
          ) -> Tensor:
    """``F.conv2d(x, weight, None, stride, pad)``; a one-channel input (the first layer's
    Lidar disparity) as ``k`` channels, its columns shifted by 0 .. k-1, under a ``k x 1``
    kernel: the same sums in another order, and 2-2.6x faster on a CPU at 11x11, which
    oneDNN runs slowly with one input channel. With ``channels_last`` those channels are
    stored channels-last, 3x faster again in oneDNN; only for inference: PyTorch's own
    convolution, which small and float64 inputs get, computes no weight gradient of such an
    input."""
    k = weight.shape[-1]
    if x.shape[1] != 1 or k == 1:
        return F.conv2d(x, weight, None, stride, pad)
    width = (x.shape[-1] + 2 * pad - k) // stride + 1
    padded = F.pad(x, (pad, pad))
    shifted = [padded[:, 0, :, j:j + stride * (width - 1) + 1:stride] for j in range(k)]
    # (B, k, H, W'): channel j the columns shifted by j
    columns = (torch.stack(shifted, dim=-1).permute(0, 3, 1, 2) if channels_last
               else torch.stack(shifted, dim=1))
    return F.conv2d(columns, weight[:, 0].transpose(1, 2).unsqueeze(-1), None, (stride, 1),
                    (pad, 0))


def box_count(mask: Tensor, k: int, stride: int = 1) -> Tensor:
    """The sum of ``mask`` (B, 1, H, W) under a ``k x k`` window, zero padding ``(k-1)/2``
    ("same"), at ``stride``: (B, 1, H', W'), the shape of ``F.conv2d`` with that kernel.

    As two 1D window sums (along the rows, then the columns), each the difference of two
    running sums (:func:`_window_sums`). For a 0/1 mask every partial sum is an integer
    below 2^24, so the counts are exact, equal to the ``k x k`` convolution of ones in any
    order of summation; 15-40x faster on a CPU than that convolution (oneDNN runs a
    1-channel input slowly: 22 ms against 0.6 ms at 384 x 1248, 11 x 11).
    """
    pad = (k - 1) // 2
    return _window_sums(_window_sums(mask, -1, k, stride, pad), -2, k, stride, pad)


def _window_sums(x: Tensor, dim: int, k: int, stride: int, pad: int) -> Tensor:
    """Sums of ``k`` neighbours along ``dim`` with ``pad`` zeros each side, at ``stride``
    (a 1D convolution of ones): ``S[j s + k] - S[j s]`` of the running sum ``S`` (in
    float32 at least: a bfloat16 running sum would round above 256), in ``x``'s dtype."""
    length = (x.shape[dim] + 2 * pad - k) // stride + 1
    widths = [0, 0] * (x.dim() - 1 - dim % x.dim()) + [pad + 1, pad]  # S[0] = 0
    running = F.pad(x, widths).cumsum(dim, dtype=torch.promote_types(x.dtype, torch.float32))
    at = [slice(None)] * x.dim()
    at[dim] = slice(k, k + stride * (length - 1) + 1, stride)
    ends = running[tuple(at)]
    at[dim] = slice(0, stride * (length - 1) + 1, stride)
    starts = running[tuple(at)]
    return (ends - starts).to(x.dtype)


class SparseConv2d(nn.Module):
    """Module form of :func:`sparse_conv2d`: ``(x, mask) -> (y, mask')``.

    Args:
        in_channels, out_channels: feature channels.
        kernel_size: odd kernel size.
        stride: stride of the convolution and of the mask's max-pooling.
    """

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, stride: int = 1):
        super().__init__()
        if kernel_size % 2 != 1:
            raise InputError(f"kernel_size: expected an odd size, got {kernel_size}")
        self.stride = stride
        self.conv = nn.Conv2d(in_channels, out_channels, kernel_size, stride,
                              (kernel_size - 1) // 2, bias=False)
        self.bias = nn.Parameter(torch.zeros(out_channels))

    def forward(self, x: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
        return sparse_conv2d(x, mask, self.conv.weight, self.bias, self.stride,
                             channels_last=not self.training and not torch.is_grad_enabled())


def _odd_kernels(kernels: tuple[int, ...]) -> tuple[int, ...]:
    if not kernels or any(k < 1 or k % 2 == 0 for k in kernels):
        raise InputError(f"expected one or more odd kernel sizes, got {kernels}")
    return kernels


OddKernels = Annotated[tuple[int, ...], AfterValidator(_odd_kernels)]
"""Kernel sizes of a stack of sparse convolutions: one or more, each odd."""


class SparseConvSpec(Spec):
    """Sparsity-invariant Lidar branch (Uhrig et al.): 16 channels at 1/4 resolution."""

    type: Literal["sparse_conv"] = "sparse_conv"
    channels: int = Field(16, ge=1, description="channels of every layer and of the output")
    kernels: OddKernels = Field((11, 7, 5, 3, 3), description="odd kernel sizes")
    layout: Literal["released", "paper"] = Field(
        "released", description="released: strides 1,2,1,2,1 and a 1x1 final conv; "
        "paper: stride-1 sparse layers and a stride-4 final conv")

    @model_validator(mode="after")
    def _enough_layers(self) -> "SparseConvSpec":
        if self.layout == "released" and len(self.kernels) < 4:
            raise InputError("the released layout strides layers 2 and 4 (to reach 1/4 "
                             f"resolution) and needs at least 4 kernels, got {self.kernels}")
        return self


@ENCODERS.register
class SparseConvEncoder(nn.Module):
    """Lidar features: ``(disparity, mask)`` (B, 1, H, W) each -> (B, channels, H/4, W/4).

    Args:
        channels: channels of every sparse layer and of the output (16).
        kernels: kernel sizes of the sparse layers (11, 7, 5, 3, 3).
        layout: ``released`` or ``paper`` (see the module docstring).

    The disparity is in pixels, 0 where there is no point; ``mask`` is 1 at the points. An
    empty mask (no Lidar) gives features that do not depend on the disparity values.

    Example:
        >>> enc = SparseConvEncoder()
        >>> d = torch.zeros(1, 1, 32, 64)
        >>> enc(d, (d > 0).float()).shape
        torch.Size([1, 16, 8, 16])
    """

    Spec = SparseConvSpec
    stride = 4

    def __init__(self, channels: int = 16, kernels: tuple[int, ...] = (11, 7, 5, 3, 3),
                 layout: Literal["released", "paper"] = "released"):
        super().__init__()
        SparseConvSpec(channels=channels, kernels=kernels, layout=layout)  # validate
        self.out_channels = channels
        self.layout = layout
        strides = [2 if layout == "released" and i in (1, 3) else 1 for i in range(len(kernels))]
        self.layers = nn.ModuleList(
            SparseConv2d(1 if i == 0 else channels, channels, k, s)
            for i, (k, s) in enumerate(zip(kernels, strides)))
        self.mask_conv = nn.Conv2d(channels + 1, channels, 1, 1 if layout == "released" else 4)
        init_psmnet_(self)

    def forward(self, disparity: Tensor, mask: Tensor) -> Tensor:
        x, m = disparity, mask
        for layer in self.layers:
            x, m = layer(x, m)
            x = F.relu(x)
        return self.mask_conv(torch.cat([x, m], dim=1))
