"""Photometric loss ``L_i`` (the paper's Eq. 4)."""

from __future__ import annotations

from typing import Literal

from torch import Tensor

from lsn.losses.common import charbonnier, check_image_pair, masked_mean
from lsn.losses.view import ImageLoss
from lsn.config.registries import LOSSES
from lsn.config.spec import Spec


def photometric_loss(image: Tensor, warped: Tensor, mask: Tensor | None = None) -> Tensor:
    """``L_i = sum_ij phi(\\hat I(i,j) - I(i,j)) O(i,j) / sum_ij O(i,j)``.

    ``phi(s) = sqrt(s^2 + 0.001^2)`` (Charbonnier), averaged over the colour channels and
    over the masked pixels of the whole batch. An empty mask gives 0.

    Args:
        image: ``(B, C, H, W)`` the observed image ``I``, in [0, 1].
        warped: ``(B, C, H, W)`` the other view warped into this one, ``\\hat I``.
        mask: ``(B, 1, H, W)`` the occlusion mask ``O`` (bool or weights); None = all pixels.

    Returns:
        A scalar tensor, intensity units (``phi(0) = 0.001``).

    Example:
        >>> image = torch.rand(1, 3, 8, 16)
        >>> round(float(photometric_loss(image, image)), 6)
        0.001
    """
    check_image_pair(image, warped, mask)
    return masked_mean(charbonnier(warped - image), mask)


class PhotometricLossSpec(Spec):
    """Photometric loss ``L_i`` (Eq. 4): Charbonnier of the warped-minus-observed image under O."""

    type: Literal["photometric"] = "photometric"


@LOSSES.register
class PhotometricLoss(ImageLoss):
    """Module form of :func:`photometric_loss`: ``forward(image, warped, mask=None)``."""

    Spec = PhotometricLossSpec

    def forward(self, image: Tensor, warped: Tensor, mask: Tensor | None = None) -> Tensor:
        return photometric_loss(image, warped, mask)
