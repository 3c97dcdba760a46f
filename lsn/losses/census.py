"""Census loss ``L_c`` (the paper's Eq. 5) with a differentiable (soft) census transform."""

from __future__ import annotations

from typing import Iterator, Literal

import torch
import torch.nn.functional as F
from kornia.color import rgb_to_grayscale
from pydantic import Field, model_validator
from torch import Tensor

from lsn.checks import check_floating, check_shape, check_tensor
from lsn.errors import InputError
from lsn.losses.common import charbonnier, check_image_pair, masked_mean
from lsn.losses.view import ImageLoss
from lsn.config.registries import LOSSES
from lsn.config.spec import Spec, validate

CENSUS_BETA = 0.9 / 255
"""Softness of the census comparison, intensity units for images in [0, 1] (0.9 grey levels)."""


def census_offsets(window: int = 7, stride: int = 1) -> list[tuple[int, int]]:
    """The ``(dy, dx)`` taps of a census window: ``{-r, -r + stride, ..., r}^2`` without ``(0, 0)``.

    ``window=7, stride=1`` gives the full 7x7 census (48 taps); ``stride=2`` the sampled
    16-tap census ``{-3, -1, 1, 3}^2``.
    """
    _check_window(window, stride)
    r = window // 2
    ks = range(-r, r + 1, stride)
    return [(dy, dx) for dy in ks for dx in ks if (dy, dx) != (0, 0)]


def _check_window(window: int, stride: int) -> None:
    if window < 3 or window % 2 == 0:
        raise InputError(f"window: expected an odd size >= 3, got {window}")
    if stride < 1 or (window - 1) % stride != 0:
        raise InputError(f"stride: expected a divisor of window - 1 = {window - 1}, got {stride}")


def _luminance(image: Tensor) -> Tensor:
    """``(B, 1, H, W)`` luminance: ``rgb_to_grayscale`` of three channels, one channel as is."""
    check_shape(check_tensor(image, "image"), "image", "B, C, H, W")
    check_floating(image, "image")
    if image.shape[1] not in (1, 3):
        raise InputError(f"image: expected 1 or 3 channels, got {image.shape[1]}")
    return rgb_to_grayscale(image) if image.shape[1] == 3 else image


def _soft_census(gray: Tensor, window: int, stride: int, beta: float) -> Iterator[Tensor]:
    """``C_q`` for each tap ``q`` of :func:`census_offsets`, one ``(B, 1, H, W)`` map at a time."""
    r = window // 2
    h, w = gray.shape[-2:]
    padded = F.pad(gray, (r, r, r, r), mode="replicate")
    for dy, dx in census_offsets(window, stride):
        delta = padded[..., r + dy:r + dy + h, r + dx:r + dx + w] - gray
        yield delta * torch.rsqrt(delta * delta + beta * beta)


def census_transform(image: Tensor, window: int = 7, stride: int = 1,
                     beta: float = CENSUS_BETA) -> Tensor:
    """The soft census transform of ``image``: one channel per tap of the window.

    For each pixel ``p`` and tap ``q`` of :func:`census_offsets`, with ``g`` the luminance
    (``kornia.color.rgb_to_grayscale`` for three channels, the image itself for one) and the
    border replicated::

        C_q(p) = delta / sqrt(delta^2 + beta^2),   delta = g(p + q) - g(p)

    a smooth stand-in for the census bit ``sign(delta)`` (as in UnFlow, Meister et al. 2018),
    in (-1, 1). It is differentiable, and exactly invariant to adding a constant to the image.

    Args:
        image: ``(B, 3, H, W)`` or ``(B, 1, H, W)``, intensities in [0, 1].
        window: odd window size (7 = the paper's 7x7 patches).
        stride: spacing of the taps; 2 samples a 7x7 window with 16 taps.
        beta: softness, intensity units.

    Returns:
        ``(B, K, H, W)``, one channel per tap of :func:`census_offsets` in its order
        (``K = 48`` for the 7x7 window, 16 with ``stride=2``).
    """
    _check_window(window, stride)
    return torch.cat(list(_soft_census(_luminance(image), window, stride, beta)), dim=1)


def census_loss(image: Tensor, warped: Tensor, mask: Tensor | None = None, window: int = 7,
                stride: int = 1, beta: float = CENSUS_BETA) -> Tensor:
    """``L_c = sum_ij phi(\\hat C(i,j) - C(i,j)) O(i,j) / sum_ij O(i,j)``.

    ``C = census_transform(image)`` and ``\\hat C = census_transform(warped)``; ``phi`` is the
    Charbonnier penalty, averaged over the taps and the masked pixels. An empty mask gives 0.
    The taps are processed one at a time (the ``(B, K, H, W)`` transforms are never stored),
    which is about 2.5x faster on a CPU.

    Args:
        image: ``(B, C, H, W)`` the observed image ``I`` (1 or 3 channels), in [0, 1].
        warped: ``(B, C, H, W)`` the warped image ``\\hat I``.
        mask: ``(B, 1, H, W)`` the occlusion mask ``O``; None = all pixels.
        window, stride, beta: see :func:`census_transform`.

    Returns:
        A scalar tensor (census units: each tap lies in (-1, 1)).

    Example:
        >>> image = torch.rand(1, 3, 16, 16)
        >>> bool(census_loss(image, image + 0.1) < 0.0011)  # a brightness change costs nothing
        True
    """
    check_image_pair(image, warped, mask)
    _check_window(window, stride)
    taps = zip(_soft_census(_luminance(warped), window, stride, beta),
               _soft_census(_luminance(image), window, stride, beta))
    total = sum(charbonnier(c_warped - c_image) for c_warped, c_image in taps)
    return masked_mean(total / len(census_offsets(window, stride)), mask)


class CensusLossSpec(Spec):
    """Census loss ``L_c`` (Eq. 5): soft census of observed and warped images under O."""

    type: Literal["census"] = "census"
    window: int = Field(7, description="odd census window size, pixels (the paper: 7x7)")
    stride: int = Field(1, description="tap spacing: 1 = every pixel of the window (48 taps "
                        "at 7x7), 2 = 16 taps, about 3x cheaper")
    beta: float = Field(CENSUS_BETA, gt=0, description="softness of the soft census "
                        "comparison, intensity units")

    @model_validator(mode="after")
    def _window(self) -> "CensusLossSpec":
        _check_window(self.window, self.stride)
        return self


@LOSSES.register
class CensusLoss(ImageLoss):
    """Module form of :func:`census_loss`: ``forward(image, warped, mask=None)``."""

    Spec = CensusLossSpec

    def __init__(self, window: int = 7, stride: int = 1, beta: float = CENSUS_BETA):
        super().__init__()
        validate(CensusLossSpec, {"window": window, "stride": stride, "beta": beta}, "census")
        self.window, self.stride, self.beta = window, stride, beta

    def forward(self, image: Tensor, warped: Tensor, mask: Tensor | None = None) -> Tensor:
        return census_loss(image, warped, mask, self.window, self.stride, self.beta)

    def extra_repr(self) -> str:
        return f"window={self.window}, stride={self.stride}, beta={self.beta:.4g}"
