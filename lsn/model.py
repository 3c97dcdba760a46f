"""``LidarStereoNet``: the core architecture (Section 4.1, Fig. 4, supplementary Table 1).

    (D_l, D_r) = F(I_l, I_r, D_l^s, D_r^s; Theta)                                   (Eq. 1)

Each view's image goes through the image encoder (PSMNet features), its Lidar disparity
through the Lidar encoder (sparsity-invariant convolutions), with the same weights for
both views. Late fusion (the paper) concatenates the two feature maps per view; early
fusion instead feeds the Lidar disparity to the image encoder as a fourth channel. The
matching head turns the fused features of both views into a disparity map per view.

Inputs of any size are zero-padded at the right and bottom to what the components need
(multiples of 16) and the outputs cropped back, as the released code does. Images are
mapped from [0, 1] to [-1, 1] (mean 0.5, std 0.5, as the released code), or with ImageNet's
mean and std for PSMNet's weights (the spec's ``image_normalisation``, :data:`NORMALISATIONS`). A missing Lidar
(``None``, or a map of zeros) is an empty mask: the pure-stereo case.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lsn.checks import check_disparity_layout, check_image_layout, check_same_size
from lsn.errors import InputError, InputTypeError
from lsn.matching.recompute import recompute
from lsn.config.modelspec import ModelSpec
from lsn.config.registries import ENCODERS, MATCHING

FusionStrategy = Literal["late", "early"]
"""Where the Lidar joins the images: ``late`` (the paper) or ``early``."""


NORMALISATIONS = {"released": ((0.5, 0.5, 0.5), (0.5, 0.5, 0.5)),
                  "imagenet": ((0.485, 0.456, 0.406), (0.229, 0.224, 0.225))}
"""The spec's ``image_normalisation``: per-channel (mean, std) of images in [0, 1]."""


@dataclass
class StereoOutput:
    """What :class:`LidarStereoNet` returns.

    Attributes:
        left: the left disparity D_l, (B, 1, H, W) in pixels.
        right: the right disparity D_r, (B, 1, H, W), or None when only the left view
            was computed.
        left_stages: every matching output for the left view at full resolution, final
            last (three hourglasses in training; only the final one in eval).
        right_stages: likewise for the right view; empty when it was not computed.
    """

    left: Tensor
    right: Tensor | None = None
    left_stages: tuple[Tensor, ...] = ()
    right_stages: tuple[Tensor, ...] = ()


class LidarStereoNet(nn.Module):
    """The core architecture: stereo pair + sparse Lidar -> dense disparity per view.

    Args:
        image_encoder: maps normalised images (B, 3 or 4, H, W) to (B, C_i, H/4, W/4).
        lidar_encoder: maps ``(disparity, mask)`` to (B, C_l, H/4, W/4) (``none``: C_l = 0).
        matching: a head built with ``in_channels = C_i + C_l`` (see :mod:`lsn.matching`).
        fusion: ``late`` (concatenate features, the paper) or ``early`` (the Lidar
            disparity, divided by the head's maximum disparity, as a fourth image channel;
            the image encoder must then take 4 channels).
        spec: the :class:`~lsn.config.modelspec.ModelSpec` it was built from, if any.

    Build it with :func:`lsn.build_model` or :meth:`from_spec`; call it as
    ``model(left, right, lidar_left=None, lidar_right=None, *, both_views=None)``.

    Example:
        >>> import lsn
        >>> from lsn.encoders import PSMEncoder, SparseConvEncoder
        >>> from lsn.matching import HourglassHead
        >>> net = LidarStereoNet(PSMEncoder(8, 4, (1, 1, 1, 1)), SparseConvEncoder(4),
        ...                      HourglassHead(16, 4, 1, in_channels=12)).eval()
        >>> out = net(torch.rand(1, 3, 20, 30), torch.rand(1, 3, 20, 30))
        >>> out.left.shape, out.right
        (torch.Size([1, 1, 20, 30]), None)
    """

    def __init__(self, image_encoder: nn.Module, lidar_encoder: nn.Module, matching: nn.Module,
                 fusion: FusionStrategy = "late", spec: ModelSpec | None = None):
        super().__init__()
        if fusion not in ("late", "early"):
            raise InputError(f"fusion: expected 'late' or 'early', got {fusion!r}")
        want = 4 if fusion == "early" else 3
        got = getattr(image_encoder, "in_channels", want)
        if got != want:
            raise InputError(f"image_encoder: {fusion} fusion needs in_channels={want}, "
                             f"got {got}")
        fused = image_encoder.out_channels + lidar_encoder.out_channels
        if getattr(matching, "in_channels", fused) != fused:
            raise InputError(f"matching: expected in_channels={fused} (image "
                             f"{image_encoder.out_channels} + Lidar "
                             f"{lidar_encoder.out_channels}), got {matching.in_channels}")
        self.image_encoder = image_encoder
        self.lidar_encoder = lidar_encoder
        self.matching = matching
        self.fusion = fusion
        self.spec = spec
        # early fusion's fourth channel is D^s / D of the range the network was built with;
        # fixed here, so that running it with another range (max_disparity) keeps its input
        self.early_scale = float(getattr(matching, "max_disparity", 1))
        mean, std = NORMALISATIONS[spec.image_normalisation if spec is not None else "released"]
        self.register_buffer("image_mean", torch.tensor(mean).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("image_std", torch.tensor(std).view(1, 3, 1, 1), persistent=False)
        self.size_multiple = math.lcm(getattr(matching, "size_multiple", 1),
                                      getattr(image_encoder, "stride", 1),
                                      getattr(lidar_encoder, "stride", 1))

    @classmethod
    def from_spec(cls, spec: ModelSpec) -> "LidarStereoNet":
        """The network of ``spec`` (its ``loss``, ``filter`` and ``feedback`` are for training)."""
        image = ENCODERS.build(spec.image_encoder, in_channels=4 if spec.fusion == "early" else 3)
        lidar = ENCODERS.build(spec.lidar_encoder)
        head = MATCHING.build(spec.matching, in_channels=image.out_channels + lidar.out_channels)
        return cls(image, lidar, head, spec.fusion, spec)

    @property
    def max_disparity(self) -> int:
        """The matching head's range D, px (disparities 0 .. D-1 at the input's scale)."""
        return int(self.matching.max_disparity)

    @max_disparity.setter
    def max_disparity(self, value: int) -> None:
        """Run the same weights over another range (a multiple of 16, see
        :func:`lsn.pipeline.disparity_range.choose_range`); the spec follows."""
        settable = getattr(type(self.matching), "max_disparity", None)
        if not (isinstance(settable, property) and settable.fset is not None):
            raise InputTypeError(f"max_disparity: the matching head "
                            f"{type(self.matching).__name__} has a fixed range "
                            f"({self.matching.max_disparity} px)")
        self.matching.max_disparity = value
        if self.spec is not None and hasattr(self.spec.matching, "max_disparity"):
            matching = self.spec.matching.model_copy(update={"max_disparity": int(value)})
            self.spec = self.spec.model_copy(update={"matching": matching})

    # -- forward ------------------------------------------------------------------------
    def _check(self, left: Any, right: Any, lidar_left: Any, lidar_right: Any) -> None:
        """Types, shapes and dtypes, no values (see :meth:`forward`)."""
        check_image_layout(left, "left")
        check_image_layout(right, "right")
        for name, lidar in (("lidar_left", lidar_left), ("lidar_right", lidar_right)):
            if lidar is not None:
                check_disparity_layout(lidar, name)
        check_same_size([("left", left), ("right", right), ("lidar_left", lidar_left),
                         ("lidar_right", lidar_right)])
        dtype = next(self.parameters()).dtype
        for name, x in (("left", left), ("right", right), ("lidar_left", lidar_left),
                        ("lidar_right", lidar_right)):
            if x is not None and x.dtype != dtype:
                raise InputTypeError(f"{name}: expected dtype {dtype} (the model's parameters), "
                                f"got {x.dtype}")

    def _features(self, image: Tensor, lidar: Tensor) -> Tensor:
        """Fused features of one (padded) view, (B, C_i + C_l, H/4, W/4)."""
        image = (image - self.image_mean.to(image.dtype)) / self.image_std.to(image.dtype)
        mask = (lidar > 0).to(lidar.dtype)
        if self.fusion == "early":
            image = torch.cat([image, lidar / self.early_scale], dim=1)
        if image.device.type == "cpu" and not self.training and not torch.is_grad_enabled():
            # inference: oneDNN's 2D convolutions run 1.5x faster on a channels-last image
            # (PyTorch's own convolution, which small and float64 inputs get, computes no
            # weight gradient of one; and training's two passes compute alike)
            image = image.contiguous(memory_format=torch.channels_last)
        return torch.cat([self.image_encoder(image), self.lidar_encoder(lidar, mask)], dim=1)

    def forward(self, left: Tensor, right: Tensor, lidar_left: Tensor | None = None,
                lidar_right: Tensor | None = None, *,
                both_views: bool | None = None) -> StereoOutput:
        """Disparities of the left (and right) view.

        Args:
            left, right: rectified images (B, 3, H, W) in [0, 1], the model's dtype.
            lidar_left, lidar_right: projected Lidar disparities D_l^s, D_r^s (B, 1, H, W)
                in pixels, >= 0, 0 where there is no point; None for no Lidar.
            both_views: compute the right view too. None: in training yes, in eval no.

        Returns:
            A :class:`StereoOutput`; disparities are (B, 1, H, W) in pixels.

        Types, shapes and dtypes are checked; values (finite, ranges) are not, so that a
        step needs no host sync and compiles: :func:`lsn.predict` checks them.
        """
        self._check(left, right, lidar_left, lidar_right)
        both = self.training if both_views is None else both_views
        height, width = left.shape[-2:]
        m = self.size_multiple
        pad = (0, -width % m, 0, -height % m)
        no_lidar = left.new_zeros(left.shape[0], 1, height, width)
        lidar_l = no_lidar if lidar_left is None else lidar_left
        lidar_r = no_lidar if lidar_right is None else lidar_right
        left, right, lidar_l, lidar_r = (F.pad(x, pad) for x in (left, right, lidar_l, lidar_r))

        feat_l = recompute(self, self._features, left, lidar_l)
        feat_r = recompute(self, self._features, right, lidar_r)
        hints_l = None if lidar_left is None else lidar_l
        hints_r = None if lidar_right is None else lidar_r
        left_stages = self.matching(feat_l, feat_r, view="left", lidar=hints_l)
        right_stages = self.matching(feat_r, feat_l, view="right", lidar=hints_r) if both else ()

        def crop(stages: tuple[Tensor, ...]) -> tuple[Tensor, ...]:
            return tuple(s[..., :height, :width] for s in stages)

        left_stages, right_stages = crop(left_stages), crop(right_stages)
        return StereoOutput(left=left_stages[-1],
                            right=right_stages[-1] if right_stages else None,
                            left_stages=left_stages, right_stages=right_stages)
