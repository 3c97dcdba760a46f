"""``supervised``: an L1 loss on ground-truth disparity. Not a term of the paper.

LidarStereoNet trains without ground truth, and so does every preset of lsn. This term is
an option for pretraining on data that has exact ground truth at no cost (the synthetic
scene generator): ``{"type": "lidarstereonet", "supervised": {"type": "supervised"},
"mu_gt": 1.0}``. It is off (None) in the paper's loss.
"""

from __future__ import annotations

from typing import Literal

from torch import Tensor

from lsn.losses.common import masked_mean
from lsn.losses.view import View, ViewLoss
from lsn.config.registries import LOSSES
from lsn.config.spec import Spec


class SupervisedLossSpec(Spec):
    """L1 between the predicted and the ground-truth disparity where the truth is known."""

    type: Literal["supervised"] = "supervised"


@LOSSES.register
class SupervisedLoss(ViewLoss):
    """``mean |D - D_gt|`` over the pixels with ground truth (``D_gt > 0``), pixels.

    ``forward(disparity, truth)`` takes ``(B, 1, H, W)`` maps; on a view without ground truth
    the value is 0.
    """

    Spec = SupervisedLossSpec

    def forward(self, disparity: Tensor, truth: Tensor) -> Tensor:
        truth = truth.to(disparity.dtype)
        return masked_mean((disparity - truth).abs(), truth > 0)

    def evaluate(self, view: View) -> tuple[Tensor, dict[str, Tensor]]:
        if view.truth is None:
            return view.disparity.sum() * 0.0, {}
        return self(view.disparity, view.truth), {}
