"""The feedback loop (Section 3.2): the filter on a synthetic frame, the three modes of
Table 4, the Verify pass's gradients and batch-norm statistics, test-time cleaning (its
picture, Fig. 7, is tested in tests/test_viz.py)."""

import copy
from dataclasses import dataclass

import pytest
import torch
from torch import nn

import lsn
from lsn.data.synthetic import SyntheticScenes
from lsn.filters.loop import FeedbackLoop, clean_lidar
from lsn.filters import (
    FeedbackFilter,
    FilterOutput,
    RobustOnly,
    feedback_filter,
)
from lsn.model import StereoOutput


# -- (a) the filter on a synthetic frame, given the true disparity ----------------------------
def inject_outliers(lidar, wrong, generator, fraction=0.1, low=10.0, high=50.0):
    """Move a ``fraction`` of the good points (valid, not ``wrong``) by ``low``-``high`` px.

    The direction is random, upwards where moving down would leave no positive disparity.
    Returns the moved Lidar and the moved points, (B, 1, H, W) bool.
    """
    good = (lidar > 0) & ~wrong
    moved = good & (torch.rand(lidar.shape, generator=generator) < fraction)
    shift = low + (high - low) * torch.rand(lidar.shape, generator=generator)
    down = (torch.rand(lidar.shape, generator=generator) < 0.5) & (lidar - shift > 0)
    shifted = torch.where(down, lidar - shift, lidar + shift)
    return torch.where(moved, shifted, lidar), moved


def test_filter_removes_injected_outliers_on_a_synthetic_frame():
    """The feedback filter (3 px / 5%) with the true disparity as the Verify output.

    A 96 x 192 frame of ``SyntheticScenes(noise="clean", seed=0)``; 10% of the good points
    of each view moved by 10-50 px. The right map also holds the scan's own wrong points
    (seen by the Lidar, hidden from the right camera: ``outliers_right``), which count as
    outliers. Removal as the detection of outliers (precision = removed points that are
    outliers, recall = outliers removed), measured:

    - left: 1176 points, 107 moved; removed 107; injected recall 1.000, overall recall
      1.000, precision 1.000, good points kept 1.000.
    - right: 991 points, 75 wrong in the scan, 101 moved; removed 175; injected recall
      1.000, overall recall 0.994 (one scan point 1-3 px off is kept), precision 1.000,
      good points kept 1.000.
    """
    sample = SyntheticScenes(length=1, size=(96, 192), max_disparity=48, noise="clean",
                             seed=0)[0]
    generator = torch.Generator().manual_seed(0)
    lidar, moved, wrong = {}, {}, {}
    for view in ("left", "right"):
        scan_wrong = sample[f"outliers_{view}"][None]
        lidar[view], moved[view] = inject_outliers(sample[f"lidar_{view}"][None], scan_wrong,
                                                   generator)
        wrong[view] = scan_wrong | moved[view]
    out = feedback_filter(sample["gt_left"][None], lidar["left"], sample["gt_right"][None],
                          lidar["right"])
    for view in ("left", "right"):
        valid = lidar[view] > 0
        kept = getattr(out, f"mask_{view}")
        removed = valid & ~kept
        good = valid & ~wrong[view]
        injected_recall = int((removed & moved[view]).sum()) / int(moved[view].sum())
        recall = int((removed & wrong[view]).sum()) / int(wrong[view].sum())
        precision = int((removed & wrong[view]).sum()) / max(1, int(removed.sum()))
        good_kept = int((kept & good).sum()) / int(good.sum())
        print(f"\n{view}: {int(valid.sum())} points, {int(sample[f'outliers_{view}'].sum())} "
              f"wrong in the scan, {int(moved[view].sum())} moved; removed "
              f"{int(removed.sum())}; injected recall {injected_recall:.3f}, recall "
              f"{recall:.3f}, precision {precision:.3f}, good kept {good_kept:.3f}")
        assert int(moved[view].sum()) > 50
        assert injected_recall >= 0.9
        assert good_kept >= 0.9
        assert precision >= 0.9
        assert out.removed[view] == int(removed.sum())


# -- (b) Type 1 / Type 2 / full: what the model and the loss receive -------------------------
@dataclass
class Call:
    lidar_left: torch.Tensor | None
    lidar_right: torch.Tensor | None
    grad_enabled: bool
    both_views: bool | None


class RecordingModel(nn.Module):
    """LidarStereoNet's call signature; records each call's Lidar; returns fixed disparities."""

    def __init__(self, disparity_left, disparity_right):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(()))
        self.disparity_left, self.disparity_right = disparity_left, disparity_right
        self.calls: list[Call] = []

    def forward(self, left, right, lidar_left=None, lidar_right=None, *, both_views=None):
        self.calls.append(Call(lidar_left, lidar_right, torch.is_grad_enabled(), both_views))
        both = self.training if both_views is None else both_views
        return StereoOutput(self.disparity_left * self.weight,
                            self.disparity_right * self.weight if both else None)


H, W = 6, 8
TRUE_LEFT, TRUE_RIGHT = 20.0, 10.0


def scene():
    """Images, raw Lidar (every other pixel) and the points that disagree with the model.

    The model answers 20 px (left) and 10 px (right) everywhere; the Lidar says so too
    except at ``bad_*``, 25 px off, which the feedback filter must remove.
    """
    image = torch.rand(1, 3, H, W, generator=torch.Generator().manual_seed(1))
    points = torch.zeros(1, 1, H, W, dtype=torch.bool)
    points[..., ::2] = True
    bad_left = torch.zeros_like(points)
    bad_left[..., 1, 0] = bad_left[..., 4, 2] = True
    bad_right = torch.zeros_like(points)
    bad_right[..., 3, 6] = True
    raw_left = torch.where(bad_left, TRUE_LEFT + 25, TRUE_LEFT) * points
    raw_right = torch.where(bad_right, TRUE_RIGHT + 25, TRUE_RIGHT) * points
    return image, raw_left, raw_right, points & ~bad_left, points & ~bad_right


def recording_model():
    return RecordingModel(torch.full((1, 1, H, W), TRUE_LEFT),
                          torch.full((1, 1, H, W), TRUE_RIGHT)).train()


# mode: (a Verify pass?, the Update pass's Lidar, the Lidar loss's target and mask)
MODES = {
    "type1": (False, "raw", "raw"),
    "type2": (True, "raw", "cleaned"),
    "full": (True, "cleaned", "cleaned"),
}


@pytest.mark.parametrize("mode", list(MODES))
def test_modes_differ_exactly_in_what_the_model_and_the_loss_receive(mode):
    verify, update_input, loss_target = MODES[mode]
    image, raw_left, raw_right, keep_left, keep_right = scene()
    lidar = {"raw": (raw_left, raw_right),
             "cleaned": (raw_left * keep_left, raw_right * keep_right)}
    masks = {"raw": (raw_left > 0, raw_right > 0), "cleaned": (keep_left, keep_right)}
    model = recording_model()
    step = FeedbackLoop(model, FeedbackFilter(), mode=mode)(image, image, raw_left, raw_right,
                                                              step=0)

    assert len(model.calls) == (2 if verify else 1)
    if verify:
        first = model.calls[0]
        assert not first.grad_enabled and first.both_views is True
        assert torch.equal(first.lidar_left, raw_left)
        assert torch.equal(first.lidar_right, raw_right)
        assert step.filtered.removed == {"left": 2, "right": 1}
    else:
        assert step.filtered is None
    last = model.calls[-1]
    assert last.grad_enabled
    assert torch.equal(last.lidar_left, lidar[update_input][0])
    assert torch.equal(last.lidar_right, lidar[update_input][1])
    assert torch.equal(step.input_left, lidar[update_input][0])
    assert torch.equal(step.input_right, lidar[update_input][1])
    assert torch.equal(step.target_left, lidar[loss_target][0])
    assert torch.equal(step.target_right, lidar[loss_target][1])
    assert torch.equal(step.mask_left, masks[loss_target][0])
    assert torch.equal(step.mask_right, masks[loss_target][1])
    assert step.output.left.grad_fn is not None


def test_start_step_runs_type1_before_it():
    image, raw_left, raw_right, keep_left, _ = scene()
    model = recording_model()
    loop = FeedbackLoop(model, FeedbackFilter(), mode="full", start_step=3)
    before = loop(image, image, raw_left, raw_right, step=2)
    assert len(model.calls) == 1 and before.filtered is None
    assert torch.equal(model.calls[0].lidar_left, raw_left)
    assert torch.equal(before.mask_left, raw_left > 0)
    model.calls.clear()
    for step in (3, None):  # from start_step on, and when no step is given
        after = loop(image, image, raw_left, raw_right, step=step)
        assert len(model.calls) == 2 and after.filtered is not None
        assert torch.equal(model.calls[1].lidar_left, raw_left * keep_left)
        assert torch.equal(after.mask_left, keep_left)
        model.calls.clear()


def test_without_lidar_or_without_the_right_lidar():
    image, raw_left, _, keep_left, _ = scene()
    model = recording_model()
    loop = FeedbackLoop(model, FeedbackFilter(), mode="full")
    step = loop(image, image, None, None)
    assert len(model.calls) == 1 and model.calls[0].lidar_left is None
    assert step.target_left is None and step.mask_left is None and step.filtered is None
    model.calls.clear()
    step = loop(image, image, raw_left, None)
    assert model.calls[0].both_views is False  # the Verify pass computes the left view only
    assert model.calls[1].lidar_right is None and model.calls[1].both_views is True
    assert torch.equal(step.mask_left, keep_left)
    assert step.mask_right is None and step.target_right is None
    assert step.filtered.kept == {"left": int(keep_left.sum())}


def test_feedback_mode_presets_are_table_4():
    assert lsn.model_spec("lidarstereonet").feedback.mode == "full"
    for name, mode in (("lidarstereonet-type1", "type1"), ("lidarstereonet-type2", "type2")):
        spec = lsn.model_spec(name)
        assert spec.feedback.mode == mode and "Table 4" in lsn.MODEL_PRESETS.describe(name)
        spec.feedback.mode = "full"
        assert spec == lsn.model_spec("lidarstereonet")


# -- (c) the Verify pass on a real network in training mode -----------------------------------
def tiny_network():
    torch.manual_seed(0)
    spec = lsn.model_spec("lidarstereonet-lite")
    spec.image_encoder = {"type": "psm", "channels": 8, "width": 4, "blocks": (1, 1, 1, 1),
                          "pool_sizes": (8, 4, 2, 1)}
    spec.lidar_encoder = {"type": "sparse_conv", "channels": 4}
    spec.matching = {"type": "hourglass", "max_disparity": 16, "channels": 4, "hourglasses": 1}
    return lsn.build_model(spec).train()


def tiny_batch():
    g = torch.Generator().manual_seed(2)
    left, right = torch.rand(2, 1, 3, 32, 64, generator=g)
    lidar = 12 * torch.rand(2, 1, 1, 32, 64, generator=g)
    lidar = lidar * (torch.rand(lidar.shape, generator=g) < 0.1)
    return left, right, lidar[0], lidar[1]


def buffers(model):
    return {name: b.clone() for name, b in model.named_buffers()}


def batch_norm_counters(model):
    return {name: int(b) for name, b in model.named_buffers() if name.endswith("num_batches_tracked")}


def test_verify_takes_no_gradient_and_leaves_batch_norm_statistics():
    model = tiny_network()
    batch = tiny_batch()
    outputs = []
    model.register_forward_hook(lambda module, args, output: outputs.append(output))
    before = buffers(model)
    loop = FeedbackLoop(model, FeedbackFilter(), mode="full")

    filtered = loop.verify(*batch)
    verified = outputs[0]
    for disparity in (verified.left, verified.right):
        assert disparity.grad_fn is None and not disparity.requires_grad
    assert filtered.lidar_left.grad_fn is None and filtered.mask_left.shape == (1, 1, 32, 64)
    assert model.training
    assert all(p.grad is None for p in model.parameters())
    after = buffers(model)
    assert after.keys() == before.keys() and batch_norm_counters(model)
    for name in before:
        assert torch.equal(after[name], before[name]), name


def test_update_pass_alone_moves_batch_norm_statistics():
    """A full loop step leaves the statistics exactly as one Update pass alone would."""
    model = tiny_network()
    alone = copy.deepcopy(model)
    batch = tiny_batch()
    outputs = []
    model.register_forward_hook(lambda module, args, output: outputs.append(output))
    counters = batch_norm_counters(model)
    # robust_only keeps every point: the Update pass gets the Verify pass's very inputs.
    step = FeedbackLoop(model, RobustOnly(), mode="full")(*batch)
    alone(*batch, both_views=True)

    assert len(outputs) == 2
    # in training both passes normalise with the batch's own statistics: same answer
    torch.testing.assert_close(outputs[0].left, step.output.left)
    assert outputs[0].left.grad_fn is None and step.output.left.grad_fn is not None
    # the backward pass recomputes segments (lsn.matching.recompute): no extra counting either
    step.output.left.mean().backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in model.parameters())
    # each view goes through the shared layers, so a pass may count a layer more than once
    assert batch_norm_counters(model) == batch_norm_counters(alone)
    assert all(n > counters[name] for name, n in batch_norm_counters(model).items())
    moved = buffers(model)
    for name, value in buffers(alone).items():
        torch.testing.assert_close(moved[name], value, rtol=0, atol=1e-6, msg=name)
    assert any(not torch.equal(moved[n], b) for n, b in buffers(tiny_network()).items()
               if n.endswith("running_mean"))


# -- test time: clean the Lidar, then fuse -----------------------------------------------------
def test_clean_lidar_at_test_time():
    image, raw_left, raw_right, keep_left, keep_right = scene()
    model = recording_model().eval()
    out = clean_lidar(model, FeedbackFilter(), image, image, raw_left)
    assert isinstance(out, FilterOutput) and not model.training
    assert len(model.calls) == 1 and not model.calls[0].grad_enabled
    assert model.calls[0].both_views is False and model.calls[0].lidar_right is None
    assert torch.equal(out.lidar_left, raw_left * keep_left) and out.lidar_right is None
    assert out.removed == {"left": 2}
    both = clean_lidar(model, FeedbackFilter(), image, image, raw_left, raw_right)
    assert model.calls[1].both_views is True
    assert torch.equal(both.mask_right, keep_right) and both.removed == {"left": 2, "right": 1}
    with pytest.raises(ValueError, match="lidar_left: expected a Lidar disparity map"):
        clean_lidar(model, FeedbackFilter(), image, image, None)


def test_clean_lidar_on_a_real_network_in_eval_mode():
    model = tiny_network().eval()
    left, right, lidar, _ = tiny_batch()
    before = buffers(model)
    out = clean_lidar(model, FeedbackFilter(threshold_px=2.0), left, right, lidar)
    fused = model(left, right, out.lidar_left)
    assert fused.left.shape == (1, 1, 32, 64) and not model.training
    assert torch.equal(out.lidar_left, lidar * out.mask_left)
    assert out.kept["left"] + out.removed["left"] == int((lidar > 0).sum())
    for name, value in buffers(model).items():
        assert torch.equal(value, before[name]), name
