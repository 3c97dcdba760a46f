"""Image gradient loss ``L_g`` (the paper's Eq. 6)."""

from __future__ import annotations

from typing import Literal

from kornia.filters import spatial_gradient
from torch import Tensor

from lsn.losses.common import charbonnier, check_image_pair, masked_mean
from lsn.losses.view import ImageLoss
from lsn.config.registries import LOSSES
from lsn.config.spec import Spec


def gradient_loss(image: Tensor, warped: Tensor, mask: Tensor | None = None) -> Tensor:
    """``L_g = sum_ij phi(grad \\hat I(i,j) - grad I(i,j)) O(i,j) / sum_ij O(i,j)``.

    ``grad`` is the normalised Sobel derivative in x and y of each channel
    (``kornia.filters.spatial_gradient``, border replicated: a ramp of slope ``s`` gives
    ``s``); ``phi`` is the Charbonnier penalty, averaged over the channels, both directions
    and the masked pixels. An empty mask gives 0.

    Args:
        image: ``(B, C, H, W)`` the observed image ``I``, in [0, 1].
        warped: ``(B, C, H, W)`` the warped image ``\\hat I``.
        mask: ``(B, 1, H, W)`` the occlusion mask ``O``; None = all pixels.

    Returns:
        A scalar tensor, intensity per pixel.

    Example:
        >>> image = torch.rand(1, 3, 8, 16)
        >>> bool(gradient_loss(image, image + 0.2) < 0.0011)  # gradients ignore an offset
        True
    """
    check_image_pair(image, warped, mask)
    diff = spatial_gradient(warped) - spatial_gradient(image)  # (B, C, 2, H, W)
    return masked_mean(charbonnier(diff.flatten(1, 2)), mask)


class GradientLossSpec(Spec):
    """Image gradient loss ``L_g`` (Eq. 6): Charbonnier of the gradient difference under O."""

    type: Literal["gradient"] = "gradient"


@LOSSES.register
class GradientLoss(ImageLoss):
    """Module form of :func:`gradient_loss`: ``forward(image, warped, mask=None)``."""

    Spec = GradientLossSpec

    def forward(self, image: Tensor, warped: Tensor, mask: Tensor | None = None) -> Tensor:
        return gradient_loss(image, warped, mask)
