"""The feedback loop (Section 3.2, Fig. 3): Verify, filter, then Update.

Verify phase: a forward pass without gradients on (I_l, I_r, D_l^s, D_r^s) gives
(D_l^v, D_r^v); the Lidar filter keeps the points that agree, (D_l^sc, D_r^sc), and the
mask M. Update phase: a forward pass with gradients; all losses are evaluated on its
outputs (D_l^f, D_r^f).

Which Lidar reaches the network and which the loss is the ablation of Table 4:

=========  ====================  =====================
mode       Update input          Lidar loss target, M
=========  ====================  =====================
``type1``  D^s (raw)             D^s, M = D^s > 0
``type2``  D^s (raw)             D^sc, M from the filter
``full``   D^sc (cleaned)        D^sc, M from the filter
=========  ====================  =====================

Batch normalisation: the Verify pass runs in the model's current mode, so in training it
normalises with the batch's own statistics exactly like the Update pass it is checking
(eval-mode running statistics are still poor early in training and would make the two
passes disagree). It must not move the running statistics, though: the same batch would
count twice, once with the noisy Lidar. So every buffer of the model is saved before the
Verify pass and restored after it.

At test time the paper feeds the raw Lidar ("we remove the feedback loop module and only
use the Core Architecture in testing"); ``ModelSpec.feedback.at_test`` asks for a Verify
pass first ("clean the Lidar, then fuse"), which inference code does with
:func:`clean_lidar`.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from typing import Iterator, Literal

import torch
from torch import Tensor, nn

from lsn.errors import InputError
from lsn.filters.base import FilterOutput
from lsn.filters.robust_only import robust_only_filter

Mode = Literal["full", "type2", "type1"]


@dataclass
class FeedbackStep:
    """One pass of the loop: what the network and the loss received, and the outputs.

    Attributes:
        output: the Update phase's output (a ``StereoOutput``, with gradients).
        input_left, input_right: the Lidar the Update pass received, (B, 1, H, W) px.
        target_left, target_right: the Lidar the Lidar loss compares with, (B, 1, H, W) px.
        mask_left, mask_right: M, (B, 1, H, W) bool, the points the Lidar loss uses.
        filtered: the filter's result (kept/removed counts), None in ``type1``.
    """

    output: object
    input_left: Tensor | None
    input_right: Tensor | None
    target_left: Tensor | None
    target_right: Tensor | None
    mask_left: Tensor | None
    mask_right: Tensor | None
    filtered: FilterOutput | None


@contextmanager
def frozen_buffers(model: nn.Module) -> Iterator[None]:
    """Restore every buffer of ``model`` (batch-norm running statistics, counters) on exit."""
    saved = [(b, b.detach().clone()) for b in model.buffers()]
    try:
        yield
    finally:
        with torch.no_grad():
            for buffer, value in saved:
                buffer.copy_(value)


def clean_lidar(model: nn.Module, lidar_filter: nn.Module, left: Tensor, right: Tensor,
                lidar_left: Tensor, lidar_right: Tensor | None = None) -> FilterOutput:
    """The Verify phase: a pass without gradients on the raw Lidar, then the filter.

    The loop's Verify step in training, and the test-time option ``feedback.at_test``:
    fuse ``out.lidar_left`` (and ``out.lidar_right``) instead of the raw Lidar. The pass
    runs in the model's current mode (train or eval) and leaves every buffer as it was.

    Args:
        model: a ``LidarStereoNet`` (any module with its call signature).
        lidar_filter: a registered Lidar filter module (``feedback``, ``robust_only``, ...).
        left, right: rectified images (B, 3, H, W) in [0, 1].
        lidar_left: D_l^s, (B, 1, H, W) px, 0 where there is no point.
        lidar_right: D_r^s, likewise, or None: then only the left view is computed and
            cleaned.

    Returns:
        :class:`~lsn.filters.FilterOutput`: D^sc, the masks M and the kept/removed counts.
    """
    if lidar_left is None:
        raise InputError("lidar_left: expected a Lidar disparity map (B, 1, H, W) px to clean, "
                         "got None")
    both = lidar_right is not None
    with torch.no_grad(), frozen_buffers(model):
        out = model(left, right, lidar_left, lidar_right, both_views=both)
    return lidar_filter(out.left, lidar_left, out.right if both else None, lidar_right)


class FeedbackLoop:
    """Runs a model through the Verify and Update phases.

    Args:
        model: a ``LidarStereoNet`` (any module with its call signature).
        lidar_filter: a registered Lidar filter (``feedback``, ``robust_only``, ...).
        mode: ``full``, ``type2`` or ``type1`` (see the module docstring).
        start_step: the step from which the filter acts; before it the loop runs as type1
            (the Verify disparities of an untrained network say nothing about the Lidar).
    """

    def __init__(self, model: nn.Module, lidar_filter: nn.Module, mode: Mode = "full",
                 start_step: int = 0):
        if mode not in ("full", "type2", "type1"):
            raise InputError(f"mode: expected 'full', 'type2' or 'type1', got {mode!r}")
        self.model = model
        self.filter = lidar_filter
        self.mode = mode
        self.start_step = start_step

    def verify(self, left: Tensor, right: Tensor, lidar_left: Tensor,
               lidar_right: Tensor | None) -> FilterOutput:
        """Verify phase: :func:`clean_lidar` with this loop's model and filter."""
        return clean_lidar(self.model, self.filter, left, right, lidar_left, lidar_right)

    def __call__(self, left: Tensor, right: Tensor, lidar_left: Tensor | None,
                 lidar_right: Tensor | None, *, step: int | None = None,
                 both_views: bool = True) -> FeedbackStep:
        """Verify (unless type1 or before ``start_step``), then the Update pass."""
        mode = self.mode
        if lidar_left is None or (step is not None and step < self.start_step):
            mode = "type1"
        filtered = None
        if lidar_left is None:
            inputs = targets = (None, None)
            masks = (None, None)
        elif mode == "type1":
            raw = robust_only_filter(None, lidar_left, None, lidar_right)
            inputs = targets = (lidar_left, lidar_right)
            masks = (raw.mask_left, raw.mask_right)
        else:
            filtered = self.verify(left, right, lidar_left, lidar_right)
            cleaned = (filtered.lidar_left, filtered.lidar_right)
            inputs = cleaned if mode == "full" else (lidar_left, lidar_right)
            targets = cleaned
            masks = (filtered.mask_left, filtered.mask_right)
        output = self.model(left, right, inputs[0], inputs[1], both_views=both_views)
        return FeedbackStep(output, *inputs, *targets, *masks, filtered)
