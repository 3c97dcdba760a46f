"""The paper's total loss (Eq. 2): ``L = L_l + mu_1 L_w + mu_2 L_s + mu_3 L_p``.

Registered as loss ``lidarstereonet``; ``lsn.build_loss("lidarstereonet")`` gives it with the
paper's weights, and every term is an optional sub-spec, so each row of the loss ablation
(Table 5) is a spec with some terms set to None (see :mod:`lsn.losses.presets`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Annotated, Any, Literal, Sequence

import torch
from pydantic import Field, model_validator
from torch import Tensor, nn

from lsn.checks import (check_disparity_layout, check_floating, check_image_layout,
                        check_same_size, check_shape)
from lsn.errors import InputError, InputTypeError
from lsn.losses.common import check_mask
from lsn.losses.lidar import LidarLossSpec
from lsn.losses.plane import PlaneLossSpec, check_segments
from lsn.losses.smoothness import SmoothnessLossSpec
from lsn.losses.view import View, build_term
from lsn.losses.warping import WarpingLossSpec
from lsn.config.registries import LOSSES
from lsn.config.spec import Component, Spec, default, validate

TERMS = ("lidar", "warping", "smoothness", "plane", "supervised", "proxy")
"""The terms of Eq. 2, in its order, and the optional supervised and proxy terms (not the
paper's)."""


@dataclass
class LossOutput:
    """What the total loss returns.

    Attributes:
        total: the scalar loss to back-propagate.
        terms: detached scalars for logging, unweighted (before ``mu``), averaged over the
            views and summed over the stages with their stage weights: ``"lidar"``,
            ``"warping"``, ``"photometric"``, ``"census"``, ``"gradient"``, ``"smoothness"``,
            ``"plane"``, ``"supervised"``, ``"proxy"``, whichever are on. ``total`` is the
            ``mu``-weighted sum of the terms (the four of Eq. 2 and the optional ones).
    """

    total: Tensor
    terms: dict[str, Tensor]


class LidarStereoNetLossSpec(Spec):
    """The total loss of Eq. 2 with the paper's weights; each term may be None (off)."""

    type: Literal["lidarstereonet"] = "lidarstereonet"
    lidar: Component(LOSSES) | None = default(LOSSES, "lidar")
    warping: Component(LOSSES) | None = default(LOSSES, "warping")
    smoothness: Component(LOSSES) | None = default(LOSSES, "smoothness")
    plane: Component(LOSSES) | None = default(LOSSES, "plane")
    supervised: Component(LOSSES) | None = Field(
        None, description="not the paper's: a term on ground-truth disparity, for pretraining "
        "on data that has it (the synthetic generator); None = off, the paper")
    proxy: Component(LOSSES) | None = Field(
        None, description="not the paper's: a term on a classical matcher's confident "
        "disparities (the sample's proxy_* maps, Tonioni et al. 2017); None = off, the paper")
    mu_1: float = Field(1.0, ge=0, description="weight of the warping loss L_w")
    mu_2: float = Field(0.001, ge=0, description="weight of the smoothness loss L_s")
    mu_3: float = Field(0.01, ge=0, description="weight of the plane fitting loss L_p")
    mu_gt: float = Field(1.0, ge=0, description="weight of the supervised term, when on")
    mu_proxy: float = Field(1.0, ge=0, description="weight of the proxy term, when on")
    occlusion_threshold: float | None = Field(
        1.0, gt=0, description="left-right consistency threshold of the occlusion mask O, "
        "pixels; None = no check (O = where the warp samples inside the other image)")
    stage_weights: list[Annotated[float, Field(ge=0)]] | None = Field(
        None, min_length=1, description="weight of each output stage, intermediate first, "
        "final last (PSMNet: [0.5, 0.7, 1.0]); None = the final output only (the paper)")

    @model_validator(mode="after")
    def _sensible(self) -> "LidarStereoNetLossSpec":
        if all(getattr(self, name) is None for name in TERMS):
            raise InputError(f"every term ({', '.join(TERMS)}) is off: at least one must "
                             "be on")
        if self.stage_weights is not None and not any(w > 0 for w in self.stage_weights):
            raise InputError(f"stage_weights: expected at least one positive weight, "
                             f"got {self.stage_weights}")
        return self


@LOSSES.register
class LidarStereoNetLoss(nn.Module):
    """``L = L_l + mu_1 L_w + mu_2 L_s + mu_3 L_p`` on both views (Eq. 2).

    Each term is built from its sub-spec (None = off) and must be a
    :class:`lsn.losses.ViewLoss`, so registered third-party terms can take any slot. The loss
    is evaluated on each view (left, and right when its disparities are given) of each output
    stage with a positive stage weight; each term is averaged over the views and summed over
    the stages with their weights. A view without Lidar points (``lidar_*=None``, or an empty
    mask) contributes 0 to ``L_l`` and still counts as one of the views averaged.

    Example:
        >>> loss = LidarStereoNetLoss(plane=None)
        >>> left, right = torch.rand(1, 3, 16, 32), torch.rand(1, 3, 16, 32)
        >>> d = torch.full((1, 1, 16, 32), 2.0, requires_grad=True)
        >>> out = loss(left, right, d, d)
        >>> sorted(out.terms)
        ['census', 'gradient', 'lidar', 'photometric', 'smoothness', 'warping']
    """

    Spec = LidarStereoNetLossSpec

    def __init__(self, lidar: Any = LidarLossSpec(), warping: Any = WarpingLossSpec(),
                 smoothness: Any = SmoothnessLossSpec(), plane: Any = PlaneLossSpec(),
                 supervised: Any = None, proxy: Any = None, mu_1: float = 1.0,
                 mu_2: float = 0.001, mu_3: float = 0.01, mu_gt: float = 1.0,
                 mu_proxy: float = 1.0, occlusion_threshold: float | None = 1.0,
                 stage_weights: Sequence[float] | None = None):
        super().__init__()
        spec = validate(LidarStereoNetLossSpec, {
            "lidar": lidar, "warping": warping, "smoothness": smoothness, "plane": plane,
            "supervised": supervised, "proxy": proxy, "mu_1": mu_1, "mu_2": mu_2,
            "mu_3": mu_3, "mu_gt": mu_gt, "mu_proxy": mu_proxy,
            "occlusion_threshold": occlusion_threshold,
            "stage_weights": None if stage_weights is None else list(stage_weights)}, "loss")
        self.weights = {"lidar": 1.0, "warping": mu_1, "smoothness": mu_2, "plane": mu_3}
        if spec.supervised is not None:
            self.weights["supervised"] = mu_gt
        if spec.proxy is not None:
            self.weights["proxy"] = mu_proxy
        self.terms = nn.ModuleDict({
            name: term for name in TERMS
            if (term := build_term(getattr(spec, name), f"loss.{name}")) is not None
        })
        self.occlusion_threshold = occlusion_threshold
        self.stage_weights = spec.stage_weights

    def weights_of_stages(self, n: int) -> list[float]:
        """The weight of each of ``n`` stages (intermediate first, final last)."""
        if self.stage_weights is None:
            return [0.0] * (n - 1) + [1.0]
        if len(self.stage_weights) != n:
            raise InputError(f"disparities_left: expected {len(self.stage_weights)} stages "
                             f"(stage_weights={self.stage_weights}), got {n}")
        return list(self.stage_weights)

    def forward(self, left: Tensor, right: Tensor,
                disparities_left: Tensor | Sequence[Tensor],
                disparities_right: Tensor | Sequence[Tensor] | None = None, *,
                lidar_left: Tensor | None = None, lidar_right: Tensor | None = None,
                mask_left: Tensor | None = None, mask_right: Tensor | None = None,
                segments_left: Tensor | None = None, segments_right: Tensor | None = None,
                step: int | None = None, truth_left: Tensor | None = None,
                truth_right: Tensor | None = None, proxy_left: Tensor | None = None,
                proxy_right: Tensor | None = None,
                proxy_confidence_left: Tensor | None = None,
                proxy_confidence_right: Tensor | None = None) -> LossOutput:
        """The total loss and its terms.

        Args:
            left, right: ``(B, 3, H, W)`` images in [0, 1].
            disparities_left: ``(B, 1, H, W)`` predicted left disparity, pixels, or a sequence
                of them (intermediate stages first, final last).
            disparities_right: the same for the right view, with as many stages; None = a
                left-only loss: no right view, and ``O`` is only the warp's validity (no
                left-right check). The right Lidar, mask and segments are then unused.
            lidar_left, lidar_right: ``(B, 1, H, W)`` cleaned Lidar disparities ``D^{sc}``,
                pixels, 0 = no point; None = no Lidar (``L_l`` is 0 on that view).
            mask_left, mask_right: ``(B, 1, H, W)`` bool ``M`` from the Verify phase;
                None = every Lidar point.
            segments_left, segments_right: ``(B, H, W)`` int64 SLIC labels; required (one per
                view evaluated) when the plane term is on: a missing one raises ValueError.
            step: the training step, for the Lidar term's L1 warm-up; None = after warm-up.
            truth_left, truth_right: ``(B, 1, H, W)`` ground-truth disparities (0 = unknown),
                read only by the optional ``supervised`` term; None = none.
            proxy_left, proxy_right: ``(B, 1, H, W)`` a classical matcher's disparities
                (0 = none), read only by the optional ``proxy`` term; None = none.
            proxy_confidence_left, proxy_confidence_right: ``(B, 1, H, W)`` their
                confidences in [0, 1]; None = every proxy pixel counts.

        Returns:
            :class:`LossOutput`.

        Types, shapes and dtypes are checked; values (finite, ranges) are not: reading them
        would wait for the GPU and break ``torch.compile`` (see :mod:`lsn.checks`).
        """
        check_image_layout(left, "left")
        check_image_layout(right, "right")
        check_same_size([("left", left), ("right", right)])
        stages_left = _stages(disparities_left, "disparities_left", left)
        sides = [("left", left, right, stages_left, lidar_left, mask_left, segments_left,
                  truth_left, proxy_left, proxy_confidence_left)]
        if disparities_right is not None:
            stages_right = _stages(disparities_right, "disparities_right", left)
            if len(stages_right) != len(stages_left):
                raise InputError(f"disparities_right: expected {len(stages_left)} stages like "
                                 f"disparities_left, got {len(stages_right)}")
            sides.append(("right", right, left, stages_right, lidar_right, mask_right,
                          segments_right, truth_right, proxy_right, proxy_confidence_right))
        for side, *_, lidar, mask, segments, truth, proxy, confidence in sides:
            if truth is not None:
                check_disparity_layout(truth, f"truth_{side}")
                check_same_size([("left", left), (f"truth_{side}", truth)])
            if lidar is not None:
                check_disparity_layout(lidar, f"lidar_{side}")
                check_same_size([("left", left), (f"lidar_{side}", lidar)])
            if mask is not None:
                check_mask(mask, f"mask_{side}", left, "left", boolean=True)
            if segments is not None:
                check_segments(segments, f"segments_{side}", left, "left")
            if proxy is not None:
                check_disparity_layout(proxy, f"proxy_{side}")
                check_same_size([("left", left), (f"proxy_{side}", proxy)])
            if confidence is not None:
                check_mask(confidence, f"proxy_confidence_{side}", left, "left")

        sums: dict[str, Tensor] = {}
        for s, weight in enumerate(self.weights_of_stages(len(stages_left))):
            if weight == 0:
                continue
            views = [self._constrained(View(
                side, image, other, stages[s], None, self.occlusion_threshold, lidar, mask,
                segments, step, truth, proxy, confidence))
                for side, image, other, stages, lidar, mask, segments, truth, proxy, confidence
                in sides]
            if len(views) == 2:
                views = [replace(views[0], other_disparity=views[1].disparity),
                         replace(views[1], other_disparity=views[0].disparity)]
            for view in views:
                for name, term in self.terms.items():
                    value, parts = term.evaluate(view)
                    for key, v in ((name, value), *parts.items()):
                        sums[key] = sums[key] + weight * v if key in sums else weight * v
        values = {key: v / len(sides) for key, v in sums.items()}
        total = torch.stack([self.weights[name] * values[name] for name in self.terms]).sum()
        return LossOutput(total, {key: v.detach() for key, v in values.items()})

    def _constrained(self, view: View) -> View:
        for term in self.terms.values():
            view = replace(view, disparity=term.constrain(view))
        return view

    def extra_repr(self) -> str:
        weights = ", ".join(f"{k}={v:g}" for k, v in self.weights.items() if k in self.terms)
        return (f"weights=({weights}), occlusion_threshold={self.occlusion_threshold}, "
                f"stage_weights={self.stage_weights}")


def _stages(value: object, name: str, like: Tensor) -> list[Tensor]:
    """The stages of ``value``: a ``(B, 1, H, W)`` tensor or a non-empty sequence of them."""
    stages = [value] if isinstance(value, Tensor) else value
    if not isinstance(stages, (list, tuple)) or not stages:
        raise InputTypeError(f"{name}: expected a (B, 1, H, W) tensor or a non-empty sequence of "
                        f"them (intermediate stages first), got {type(value).__name__}"
                        + (" (empty)" if isinstance(stages, (list, tuple)) else ""))
    for i, stage in enumerate(stages):
        label = name if isinstance(value, Tensor) else f"{name}[{i}]"
        check_shape(stage, label, "B, C, H, W", channels=1)
        check_floating(stage, label)
        check_same_size([("left", like), (label, stage)])
    return list(stages)
