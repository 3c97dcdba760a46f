"""What a term of the total loss sees: one :class:`View` of one output stage.

The total loss (:class:`lsn.losses.LidarStereoNetLoss`, the paper's Eq. 2) evaluates each
of its terms on the left and the right view of each output stage it weighs. A term is a
:class:`ViewLoss`: an ``nn.Module`` with its own kornia-style ``forward`` (explicit tensors,
usable on its own) and an :meth:`ViewLoss.evaluate` that picks what it needs from a
``View``. A third-party term joins by subclassing :class:`ViewLoss` (or :class:`ImageLoss`
for a term of the warping loss), giving it a ``Spec`` and registering it in ``LOSSES``::

    class AbsLidarSpec(lsn.Spec):
        type: Literal["abs_lidar"] = "abs_lidar"

    @LOSSES.register
    class AbsLidar(ViewLoss):
        Spec = AbsLidarSpec
        def evaluate(self, view):
            return lidar_loss(view.disparity, view.lidar_or_zeros(), view.lidar_mask, l1=True), {}

    lsn.build_loss({"type": "lidarstereonet", "lidar": {"type": "abs_lidar"}})
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any, Literal

import torch
from torch import Tensor, nn

from lsn.errors import InputTypeError
from lsn.config.registries import LOSSES
from lsn.warp import consistency_mask, warp

Side = Literal["left", "right"]


@dataclass(eq=False)
class View:
    """One view of one output stage, with everything a loss term may use.

    The warped image and the occlusion mask are computed on first use and cached, so the
    photometric, census and gradient terms share one warp.

    Attributes:
        side: ``"left"`` or ``"right"``.
        image: ``(B, 3, H, W)`` in [0, 1], the observed image ``I`` of this view.
        other_image: ``(B, 3, H, W)`` in [0, 1], the image of the other view.
        disparity: ``(B, 1, H, W)`` pixels, the prediction ``\\hat D`` of this view (after any
            term's :meth:`ViewLoss.constrain`, e.g. the hard plane fit).
        other_disparity: ``(B, 1, H, W)`` pixels, the other view's prediction, or None for a
            left-only loss (then there is no left-right check).
        occlusion_threshold: the left-right check's threshold, pixels; None = no check.
        lidar: ``(B, 1, H, W)`` pixels, Lidar disparities ``D^{sc}`` (0 = no point), or None.
        lidar_mask: ``(B, 1, H, W)`` bool, the Verify phase's mask ``M``; None = all points.
        segments: ``(B, H, W)`` int64 superpixel labels, or None.
        step: the training step (for warm-ups), or None.
        truth: ``(B, 1, H, W)`` pixels, ground-truth disparity (0 = unknown), or None; only
            the optional ``supervised`` term reads it.
        proxy: ``(B, 1, H, W)`` pixels, a classical matcher's disparity (0 = none), or None;
            only the optional ``proxy`` term reads it.
        proxy_confidence: ``(B, 1, H, W)`` in [0, 1], the confidence of ``proxy``, or None.
    """

    side: Side
    image: Tensor
    other_image: Tensor
    disparity: Tensor
    other_disparity: Tensor | None = None
    occlusion_threshold: float | None = 1.0
    lidar: Tensor | None = None
    lidar_mask: Tensor | None = None
    segments: Tensor | None = None
    step: int | None = None
    truth: Tensor | None = None
    proxy: Tensor | None = None
    proxy_confidence: Tensor | None = None

    @property
    def direction(self) -> str:
        """The :func:`lsn.warp.warp` direction that brings the other view into this one."""
        return "right_to_left" if self.side == "left" else "left_to_right"

    @cached_property
    def _warp(self) -> tuple[Tensor, Tensor]:
        return warp(self.other_image, self.disparity, self.direction)

    @property
    def warped(self) -> Tensor:
        """``\\hat I``: the other image warped into this view, ``(B, 3, H, W)``, differentiable."""
        return self._warp[0]

    @property
    def valid(self) -> Tensor:
        """``(B, 1, H, W)`` bool: the warp's sample lies inside the other image."""
        return self._warp[1]

    @cached_property
    def occlusion(self) -> Tensor:
        """The occlusion mask ``O`` of Eqs. 4-6, ``(B, 1, H, W)`` bool, True = use the pixel.

        With the other view's disparity and a threshold: the left-right consistency check
        (:func:`lsn.warp.consistency_mask`, which includes the warp's validity). Without
        (a left-only loss, or ``occlusion_threshold=None``): the warp's validity only.
        """
        if self.other_disparity is None or self.occlusion_threshold is None:
            return self.valid
        return consistency_mask(self.disparity, self.other_disparity, self.occlusion_threshold,
                                self.direction)

    def lidar_or_zeros(self) -> Tensor:
        """The Lidar map, or zeros (no point) when there is none."""
        return torch.zeros_like(self.disparity) if self.lidar is None else self.lidar


class ViewLoss(nn.Module):
    """Base of the terms of the total loss: a loss evaluated on one :class:`View`.

    Subclasses implement :meth:`evaluate`; a term that changes the disparity the other terms
    see (the hard plane constraint) also overrides :meth:`constrain`.
    """

    def evaluate(self, view: View) -> tuple[Tensor, dict[str, Tensor]]:
        """The term's unweighted value on ``view`` (a scalar) and its named parts, if any.

        A composite term (the warping loss) returns its sub-terms as parts, so that the total
        loss can log them; a simple term returns an empty dict.
        """
        raise NotImplementedError(f"{type(self).__name__} must implement evaluate(view)")

    def constrain(self, view: View) -> Tensor:
        """The disparity every term evaluates, ``(B, 1, H, W)``; by default ``view.disparity``."""
        return view.disparity


class ImageLoss(ViewLoss):
    """A term of the warping loss: compares the observed image with the warped one under ``O``.

    Subclasses implement ``forward(image, warped, mask=None) -> scalar`` with images
    ``(B, C, H, W)`` and ``mask`` ``(B, 1, H, W)``; on a view the arguments are ``I``,
    ``\\hat I`` and ``O``.
    """

    def evaluate(self, view: View) -> tuple[Tensor, dict[str, Tensor]]:
        return self(view.image, view.warped, view.occlusion), {}


def build_term(spec: Any, path: str, base: type[ViewLoss] = ViewLoss) -> ViewLoss | None:
    """The term that ``spec`` (a spec, dict, name or None) describes, checked to be a ``base``.

    ``path`` names the field in messages (``"loss.warping.census"``). None gives None: the
    term is off.
    """
    if spec is None:
        return None
    term = LOSSES.build(spec)
    if not isinstance(term, base):
        raise InputTypeError(
            f"{path}: expected a term of the total loss ({base.__module__}.{base.__qualname__}), "
            f"got loss {spec.type if hasattr(spec, 'type') else spec!r} "
            f"({type(term).__qualname__}), which cannot be evaluated on a view"
        )
    return term
