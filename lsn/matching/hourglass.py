"""``hourglass``: PSMNet's stacked-hourglass matching and soft-argmin (Section 4.1, Fig. 4).

Feature matching and disparity computing "share the same structures with PSMnet"
(supplementary Section 1): the fused features of the two views form a concatenation
volume of ``max_disparity / 4`` planes at 1/4 resolution; two 3D residual blocks
(``dres0``, ``dres1``) and three stacked hourglasses (``dres2..4``), each followed by a
classifier (``classif1..3``) whose scores are accumulated, give one score volume per
hourglass; each is regressed to a full-resolution disparity by soft-argmin. In training
all of them are returned (the intermediate outputs the loss also sees), in eval only the
last one is.

Module names follow PSMNet's (and the released code's), so their checkpoints load. The
number of hourglasses, the 3D width and the maximum disparity are spec fields, and the
Lidar can guide the volume (:mod:`lsn.matching.guidance`; off in the paper).
"""

from __future__ import annotations

from typing import Literal

import torch
from pydantic import Field, field_validator
from torch import Tensor, nn

from lsn.checks import check_shape
from lsn.errors import InputError
from lsn.weight_init import init_psmnet_
from lsn.matching.cost_volume import concat_volume, concat_volume_conv
from lsn.matching.guidance import (GUIDANCE_MODES, Guidance, gaussian_modulation, hint_plane,
                                   pool_hints)
from lsn.matching.layers import Conv3d, conv_bn_3d, deconv_bn_3d
from lsn.matching.recompute import recompute
from lsn.matching.regression import DisparityRegression
from lsn.config.registries import MATCHING
from lsn.sides import Side
from lsn.config.spec import Spec

STRIDE = 4
"""Resolution of the features and of the volume relative to the image (1/4)."""


class Hourglass(nn.Module):
    """One hourglass: 1/4 -> 1/8 -> 1/16 -> 1/8 -> 1/4, channels C -> 2C -> C.

    ``forward(x, presqu, postsqu) -> (out, pre, post)`` as in PSMNet: ``pre`` (1/8) and
    ``post`` (1/8) are passed to the next hourglass, which adds the previous ``post`` to its
    own ``pre`` and the first hourglass's ``pre`` to its ``post``. Volumes are
    ``(B, C, H, W, D)`` with every axis divisible by 4.
    """

    def __init__(self, channels: int):
        super().__init__()
        c = channels
        self.conv1 = nn.Sequential(conv_bn_3d(c, 2 * c, stride=2), nn.ReLU(inplace=True))
        self.conv2 = conv_bn_3d(2 * c, 2 * c)
        self.conv3 = nn.Sequential(conv_bn_3d(2 * c, 2 * c, stride=2), nn.ReLU(inplace=True))
        self.conv4 = nn.Sequential(conv_bn_3d(2 * c, 2 * c), nn.ReLU(inplace=True))
        self.conv5 = deconv_bn_3d(2 * c, 2 * c)
        self.conv6 = deconv_bn_3d(2 * c, c)

    def forward(self, x: Tensor, presqu: Tensor | None,
                postsqu: Tensor | None) -> tuple[Tensor, Tensor, Tensor]:
        # in-place sums on fresh convolution outputs (no autograd node keeps them)
        pre = self.conv2(self.conv1(x))
        pre = torch.relu_(pre if postsqu is None else pre.add_(postsqu))
        out = self.conv4(self.conv3(pre))
        post = torch.relu_(self.conv5(out).add_(pre if presqu is None else presqu))
        return self.conv6(post), pre, post


class HourglassSpec(Spec):
    """PSMNet's stacked-hourglass matching head with soft-argmin."""

    type: Literal["hourglass"] = "hourglass"
    max_disparity: int = Field(192, description="D: disparities 0 .. D-1 px; a multiple of 16")
    channels: int = Field(32, ge=1, description="width of the 3D convolutions")
    hourglasses: int = Field(3, ge=1, description="stacked hourglasses (PSMNet: 3)")
    guidance: Guidance = Field(
        "none", description="Lidar guidance of the volume: none (the paper), gaussian "
        "(Guided Stereo's modulation) or hint_plane (an extra volume channel)")
    guidance_k: float = Field(10.0, gt=0, description="gaussian: peak gain k")
    guidance_c: float = Field(1.0, gt=0, description="Gaussian width c, in planes of 4 px")

    @field_validator("max_disparity")
    @classmethod
    def _multiple_of_16(cls, value: int) -> int:
        if value < 16 or value % 16:
            raise InputError("expected a positive multiple of 16 (the volume has D/4 planes, "
                             f"halved twice by each hourglass), got {value}")
        return value


@MATCHING.register
class HourglassHead(nn.Module):
    """Matching head: fused features of both views -> disparity of the reference view.

    Args:
        max_disparity: D in px (192); the volume has D/4 planes.
        channels: 3D width (32).
        hourglasses: stacked hourglasses (3).
        guidance: ``none``, ``gaussian`` or ``hint_plane`` (see
            :mod:`lsn.matching.guidance`). Switching between ``none`` and ``gaussian`` on
            a built head is allowed (``head.guidance = "gaussian"``).
        guidance_k, guidance_c: the Gaussian's gain and width (planes).
        in_channels: channels of each view's fused features, set by the model (48 in the
            paper: 32 image + 16 Lidar).

    Example:
        >>> head = HourglassHead(max_disparity=16, channels=4, in_channels=8).eval()
        >>> f = torch.randn(1, 8, 4, 8)
        >>> [d.shape for d in head(f, f)]
        [torch.Size([1, 1, 16, 32])]
    """

    Spec = HourglassSpec
    size_multiple = 16
    """Input images must be multiples of this (1/4 features, then two stride-2 levels)."""

    def __init__(self, max_disparity: int = 192, channels: int = 32, hourglasses: int = 3,
                 guidance: Guidance = "none", guidance_k: float = 10.0,
                 guidance_c: float = 1.0, *, in_channels: int = 48):
        super().__init__()
        HourglassSpec(max_disparity=max_disparity, channels=channels, hourglasses=hourglasses,
                      guidance=guidance, guidance_k=guidance_k, guidance_c=guidance_c)
        c = channels
        self.in_channels = in_channels
        self.regression = DisparityRegression(max_disparity)
        self.guidance_k, self.guidance_c = guidance_k, guidance_c
        self._hint_channel = guidance == "hint_plane"
        self._guidance = guidance
        self.dres0 = nn.Sequential(conv_bn_3d(2 * in_channels + self._hint_channel, c),
                                   nn.ReLU(inplace=True), conv_bn_3d(c, c), nn.ReLU(inplace=True))
        self.dres1 = nn.Sequential(conv_bn_3d(c, c), nn.ReLU(inplace=True), conv_bn_3d(c, c))
        self.stages = hourglasses
        for i in range(hourglasses):
            self.add_module(f"dres{i + 2}", Hourglass(c))
            self.add_module(f"classif{i + 1}", nn.Sequential(
                conv_bn_3d(c, c), nn.ReLU(inplace=True), Conv3d(c, 1, 3, 1, 1, bias=False)))
        init_psmnet_(self)

    @property
    def max_disparity(self) -> int:
        """D, px: the volume covers disparities 0 .. D-1 in D/4 planes.

        Settable on a built (or trained) head, to a positive multiple of 16: no weight
        depends on D (the 3D convolutions slide along the disparity axis), so a head
        trained with one range runs with another (:func:`lsn.pipeline.disparity_range.choose_range`
        picks it from the data).
        """
        return self.regression.max_disparity

    @max_disparity.setter
    def max_disparity(self, value: int) -> None:
        if isinstance(value, bool) or int(value) != value or value < 16 or value % 16:
            raise InputError(f"max_disparity: expected a positive multiple of 16 (px), got "
                             f"{value!r}")
        self.regression.max_disparity = int(value)

    @property
    def planes(self) -> int:
        """D/4: the volume's disparity planes."""
        return self.max_disparity // STRIDE

    @property
    def guidance(self) -> Guidance:
        """The Lidar guidance in use; ``none`` and ``gaussian`` can be swapped at will."""
        return self._guidance

    @guidance.setter
    def guidance(self, mode: Guidance) -> None:
        if mode not in GUIDANCE_MODES:
            raise InputError(f"guidance: expected one of {GUIDANCE_MODES}, got {mode!r}")
        if (mode == "hint_plane") != self._hint_channel:
            raise InputError(
                f"guidance: cannot switch from {self._guidance!r} to {mode!r} on a built head: "
                "'hint_plane' adds an input channel to the 3D convolutions; build the head "
                "with it and train")
        self._guidance = mode

    def forward(self, reference: Tensor, other: Tensor, *, view: Side = "left",
                lidar: Tensor | None = None) -> tuple[Tensor, ...]:
        """Disparities of the reference view.

        Args:
            reference: fused features of the reference view, (B, C, h, w) at 1/4.
            other: fused features of the other view, (B, C, h, w).
            view: ``"left"`` (the other view is the right one) or ``"right"``.
            lidar: the reference view's Lidar disparity (B, 1, 4h, 4w) in px, 0 where
                there is no point; used only by guidance (None: no hints).

        Returns:
            Disparity maps (B, 1, 4h, 4w) in px: one per hourglass in training (final
            last), only the final one in eval.
        """
        check_shape(reference, "reference", "B, C, h, w", channels=self.in_channels)
        h, w = reference.shape[-2:]
        size = (h * STRIDE, w * STRIDE)
        hints = valid = None
        if self._guidance != "none" and lidar is not None:
            hints, valid = pool_hints(lidar, STRIDE)
        # Segments recomputed in the backward pass (see lsn.matching.recompute): each keeps
        # only its inputs, so training stores a few volumes per hourglass, not dozens.
        cost0 = recompute(self, self._matching_volume, reference, other, view, hints, valid)
        x, pre1, post, cost = cost0, None, None, None
        outputs = []
        for i in range(self.stages):
            final = i == self.stages - 1
            x, pre, post = recompute(self, self._hourglass, i, x, pre1, post, cost0)
            pre1 = pre if pre1 is None else pre1
            if final and not self.training:  # inference: only the last classifier's input
                del pre1, pre, post, cost0   # is still needed, then only its scores
            cost = recompute(self, self._classify, i, x, cost)
            if final and not self.training:
                del x
            if self.training or final:
                outputs.append(self.regression(cost, size))
        return tuple(outputs)

    def _matching_volume(self, reference: Tensor, other: Tensor, view: Side,
                         hints: Tensor | None, valid: Tensor | None) -> Tensor:
        """The (guided) concatenation volume through dres0 and dres1: (B, C, h, w, D/4)."""
        extra = None
        if self._guidance == "hint_plane" and hints is not None:
            extra = hint_plane(hints, valid, self.planes, self.guidance_c)
        if self._guidance == "gaussian" and hints is not None:
            # the modulation multiplies every cell: the volume has to be built
            volume = gaussian_modulation(concat_volume(reference, other, self.planes, view),
                                         hints, valid, self.guidance_k, self.guidance_c)
            cost0 = self.dres0[0](volume)
            del volume  # the largest tensor of the head: free it as soon as it is consumed
        else:  # without hints the zero hint plane's input channel is skipped, not convolved
            features = 2 * reference.shape[1]
            cost0 = self.dres0[0].apply_to(lambda weight, bias: concat_volume_conv(
                reference, other, weight if extra is not None else weight[:, :features],
                self.planes, view, extra, bias))
        cost0 = self.dres0[1:](cost0)
        return self.dres1(cost0).add_(cost0)

    def _hourglass(self, i: int, x: Tensor, pre1: Tensor | None, post: Tensor | None,
                   cost0: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Hourglass ``i`` with the residual from the matching volume."""
        x, pre, post = getattr(self, f"dres{i + 2}")(x, pre1, post)
        return x.add_(cost0), pre, post

    def _classify(self, i: int, x: Tensor, cost: Tensor | None) -> Tensor:
        """Classifier ``i``: the scores of this stage, accumulated over the stages."""
        score = getattr(self, f"classif{i + 1}")(x)
        return score if cost is None else score.add_(cost)
