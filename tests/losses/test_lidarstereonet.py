"""The total loss (Eq. 2), its spec, its presets and its call contract."""

import inspect
import json
from typing import Literal

import pytest
import torch

import lsn
from lsn.losses import (LidarStereoNetLoss, LidarStereoNetLossSpec, LossOutput,
                        ViewLoss, lidar_loss, photometric_loss, plane_fit, plane_loss,
                        smoothness_loss)
from lsn.config.modelspec import ModelSpec
from lsn.config.registries import LOSSES
from lsn.config.spec import Spec, SpecError
from lsn.warp import warp

from losses_synthetic import make_pair

ALL_TERMS = {"lidar", "warping", "photometric", "census", "gradient", "smoothness", "plane"}


def sparse_lidar(disparity, every=3):
    lidar = torch.zeros_like(disparity)
    lidar[..., ::every, ::every] = disparity[..., ::every, ::every]
    return lidar


def call(loss, pair, d_left, d_right, **kwargs):
    lidar = sparse_lidar(pair.disparity)
    inputs = dict(lidar_left=lidar, lidar_right=lidar, segments_left=pair.segments,
                  segments_right=pair.segments)
    inputs.update(kwargs)
    return loss(pair.left, pair.right, d_left, d_right, **inputs)


def test_build_gives_the_papers_weights():
    loss = lsn.build_loss("lidarstereonet")
    assert isinstance(loss, LidarStereoNetLoss)
    assert loss.weights == {"lidar": 1.0, "warping": 1.0, "smoothness": 0.001, "plane": 0.01}
    assert list(loss.terms) == ["lidar", "warping", "smoothness", "plane"]
    warping = loss.terms["warping"]
    assert warping.weights == {"photometric": 1.0, "census": 0.1, "gradient": 1.0}
    assert warping.terms["census"].window == 7
    assert loss.terms["smoothness"].alpha_1 == 0.5 == loss.terms["smoothness"].alpha_2
    assert loss.stage_weights is None and loss.occlusion_threshold == 1.0
    assert ModelSpec.model_fields["loss"].default_factory() == LidarStereoNetLossSpec()


def test_constructor_defaults_equal_the_spec_defaults():
    spec = LidarStereoNetLossSpec()
    for name, param in inspect.signature(LidarStereoNetLoss).parameters.items():
        assert param.default == getattr(spec, name), name


def test_total_is_the_weighted_sum_of_the_terms(pair):
    out = call(lsn.build_loss("lidarstereonet"), pair, pair.disparity + 0.3,
               pair.disparity + 0.3)
    assert isinstance(out, LossOutput) and set(out.terms) == ALL_TERMS
    t = out.terms
    assert all(not v.requires_grad and v.dim() == 0 for v in t.values())
    expected = t["lidar"] + t["warping"] + 0.001 * t["smoothness"] + 0.01 * t["plane"]
    torch.testing.assert_close(out.total.detach(), expected)
    torch.testing.assert_close(t["warping"], t["photometric"] + 0.1 * t["census"] + t["gradient"])


def test_terms_average_the_two_views(pair):
    d_left = pair.disparity + 0.4
    d_right = pair.disparity + 1.1
    out = call(LidarStereoNetLoss(), pair, d_left, d_right)
    lidar = sparse_lidar(pair.disparity)
    torch.testing.assert_close(out.terms["lidar"], 0.5 * (lidar_loss(d_left, lidar)
                                                          + lidar_loss(d_right, lidar)))
    torch.testing.assert_close(out.terms["smoothness"], 0.5 * (
        smoothness_loss(d_left, pair.left) + smoothness_loss(d_right, pair.right)))
    torch.testing.assert_close(out.terms["plane"], 0.5 * (
        plane_loss(d_left, pair.segments) + plane_loss(d_right, pair.segments)))


def test_smaller_at_the_true_disparity(pair):
    loss = LidarStereoNetLoss()
    truth = call(loss, pair, pair.disparity, pair.disparity)
    for wrong in (pair.disparity + 1.0, pair.disparity * 1.3,
                  pair.disparity + torch.rand_like(pair.disparity)):
        out = call(loss, pair, wrong, wrong)
        assert float(out.total) > float(truth.total) + 0.05
    assert float(truth.terms["lidar"]) == 0.0 and float(truth.terms["plane"]) < 1e-9
    assert float(truth.terms["photometric"]) == pytest.approx(0.001, abs=1e-9)


def test_left_only_uses_the_warp_validity_as_occlusion(pair):
    loss = LidarStereoNetLoss(lidar=None, smoothness=None, plane=None)
    d = pair.disparity.clone()
    d[..., 4:8, 20:30] = 9.0  # an inconsistent patch: the check would mask it out
    with_check = call(loss, pair, d, pair.disparity)
    left_only = call(loss, pair, d, None)
    assert float(left_only.terms["photometric"]) > float(with_check.terms["photometric"])
    warped, valid = warp(pair.right, d)
    torch.testing.assert_close(left_only.terms["photometric"],
                               photometric_loss(pair.left, warped, valid))
    no_check = call(LidarStereoNetLoss(lidar=None, smoothness=None, plane=None,
                                       occlusion_threshold=None), pair, d, pair.disparity)
    right_warped, right_valid = warp(pair.left, pair.disparity, "left_to_right")
    torch.testing.assert_close(no_check.terms["photometric"], 0.5 * (
        photometric_loss(pair.left, warped, valid)
        + photometric_loss(pair.right, right_warped, right_valid)))


def test_stage_weights(pair):
    stages = [pair.disparity + 2.0, pair.disparity + 1.0, pair.disparity + 0.2]
    final = call(LidarStereoNetLoss(), pair, stages, stages)
    torch.testing.assert_close(final.total, call(LidarStereoNetLoss(), pair, stages[-1],
                                                 stages[-1]).total)
    psm = LidarStereoNetLoss(stage_weights=[0.5, 0.7, 1.0])
    each = [call(LidarStereoNetLoss(), pair, s, s).total for s in stages]
    torch.testing.assert_close(call(psm, pair, stages, stages).total,
                               0.5 * each[0] + 0.7 * each[1] + each[2])
    with pytest.raises(ValueError, match=r"disparities_left: expected 3 stages \(stage_weights"):
        call(psm, pair, stages[:2], stages[:2])
    with pytest.raises(ValueError, match="disparities_right: expected 3 stages like"):
        call(LidarStereoNetLoss(), pair, stages, stages[:2])


def test_segments_are_required_by_the_plane_term(pair):
    with pytest.raises(ValueError, match="segments_left: the plane loss is on"):
        call(LidarStereoNetLoss(), pair, pair.disparity, pair.disparity, segments_left=None)
    out = call(LidarStereoNetLoss(plane=None), pair, pair.disparity, pair.disparity,
               segments_left=None, segments_right=None)
    assert "plane" not in out.terms


def test_no_lidar_gives_a_zero_lidar_term(pair):
    d = (pair.disparity + 0.5).requires_grad_()
    out = call(LidarStereoNetLoss(), pair, d, d, lidar_left=None, lidar_right=None)
    assert float(out.terms["lidar"]) == 0.0
    out.total.backward()
    assert bool(torch.isfinite(d.grad).all())
    empty = torch.zeros_like(pair.disparity, dtype=torch.bool)
    masked = call(LidarStereoNetLoss(), pair, d, d, mask_left=empty, mask_right=empty)
    assert float(masked.terms["lidar"]) == 0.0


def test_empty_occlusion_gives_finite_gradients(pair):
    d = torch.full_like(pair.disparity, 300.0, requires_grad=True)  # everything out of view
    out = call(LidarStereoNetLoss(lidar=None, smoothness=None, plane=None), pair, d, d)
    out.total.backward()
    assert float(out.total.detach()) == 0.0 and bool(torch.isfinite(d.grad).all())


def test_lidar_warm_up_follows_the_step(pair):
    loss = LidarStereoNetLoss(lidar={"type": "lidar", "warmup_steps": 10}, warping=None,
                              smoothness=None, plane=None)
    d = pair.disparity + 5.0  # beyond epsilon: no gradient from the truncated L2
    early = call(loss, pair, d, d, step=3)
    late = call(loss, pair, d, d, step=10)
    assert float(early.terms["lidar"]) == pytest.approx(5.0)
    assert float(late.terms["lidar"]) == pytest.approx(0.5 * 3.0 ** 2)


def test_hard_plane_replaces_the_disparity(pair):
    d = pair.disparity + torch.rand_like(pair.disparity)
    hard = lsn.build_loss("hard-plane")
    assert hard.terms["plane"].hard
    out = call(hard, pair, d, d)
    fitted = plane_fit(d, pair.segments)
    reference = call(LidarStereoNetLoss(), pair, fitted, fitted)
    for name in ("lidar", "photometric", "census", "gradient", "smoothness"):
        torch.testing.assert_close(out.terms[name], reference.terms[name])
    assert float(out.terms["plane"]) < 1e-9


@pytest.mark.parametrize("name,on", [
    ("lidar-only", {"lidar"}),
    ("warping-smoothness", {"warping", "smoothness"}),
    ("warping-smoothness-lidar", {"warping", "smoothness", "lidar"}),
    ("warping-smoothness-lidar-plane", {"warping", "smoothness", "lidar", "plane"}),
    ("hard-plane", {"warping", "smoothness", "lidar", "plane"}),
])
def test_presets_are_the_ablation_rows(name, on, pair):
    assert name in lsn.LOSS_PRESETS.names()
    loss = lsn.build_loss(name)
    assert set(loss.terms) == on
    out = call(loss, pair, pair.disparity + 0.5, pair.disparity + 0.5)
    assert bool(torch.isfinite(out.total)) and on <= set(out.terms)


@pytest.mark.parametrize("name", lsn.LOSS_PRESETS.names())
def test_every_preset_round_trips_through_json(name):
    spec = lsn.LOSS_PRESETS.get(name)
    again = lsn.build.loss_spec(json.loads(json.dumps(spec.model_dump())))
    assert again == spec
    assert lsn.LOSS_PRESETS.describe(name)


def test_gradcheck_float64():
    pair = make_pair(h=6, w=14)
    g = torch.Generator().manual_seed(0)
    lidar = sparse_lidar(pair.disparity, 2)
    loss = LidarStereoNetLoss(warping={"type": "warping",
                                       "census": {"type": "census", "window": 3, "beta": 0.1}},
                              occlusion_threshold=5.0)
    d_left = (pair.disparity + 0.3 + 0.4 * torch.rand(pair.disparity.shape, generator=g,
                                                      dtype=torch.float64)).requires_grad_()
    d_right = (pair.disparity + 0.3 + 0.4 * torch.rand(pair.disparity.shape, generator=g,
                                                       dtype=torch.float64)).requires_grad_()

    def total(dl, dr):
        return loss(pair.left, pair.right, dl, dr, lidar_left=lidar, lidar_right=lidar,
                    segments_left=pair.segments, segments_right=pair.segments).total

    assert torch.autograd.gradcheck(total, (d_left, d_right), fast_mode=True)


class HalfSmoothSpec(Spec):
    type: Literal["test_half_smooth"] = "test_half_smooth"


class HalfSmooth(ViewLoss):
    """A third-party smoothness term: half the first-order smoothness."""

    Spec = HalfSmoothSpec

    def evaluate(self, view):
        return 0.5 * smoothness_loss(view.disparity, view.image, 0.0, 0.0), {}


@pytest.fixture
def third_party_term():
    LOSSES.register(HalfSmooth)
    yield "test_half_smooth"
    LOSSES._entries.pop("test_half_smooth")


def test_a_third_party_term_takes_a_slot(third_party_term, pair):
    spec = {"type": "lidarstereonet", "smoothness": {"type": third_party_term}, "plane": None}
    loss = lsn.build_loss(spec)
    d = pair.disparity + torch.rand_like(pair.disparity)
    out = call(loss, pair, d, d)
    expected = 0.25 * (smoothness_loss(d, pair.left, 0, 0) + smoothness_loss(d, pair.right, 0, 0))
    torch.testing.assert_close(out.terms["smoothness"], expected)


def test_spec_errors():
    with pytest.raises(SpecError, match="every term .* is off"):
        LidarStereoNetLoss(lidar=None, warping=None, smoothness=None, plane=None)
    with pytest.raises(SpecError, match="loss.mu_2"):
        lsn.build_loss({"type": "lidarstereonet", "mu_2": -1})
    with pytest.raises(SpecError, match="loss.occlusion_threshold"):
        LidarStereoNetLoss(occlusion_threshold=0)
    with pytest.raises(SpecError, match="stage_weights: expected at least one positive"):
        LidarStereoNetLoss(stage_weights=[0, 0])
    with pytest.raises(SpecError, match="unknown field 'mu_4'"):
        lsn.build_loss({"type": "lidarstereonet", "mu_4": 1})
    with pytest.raises(SpecError, match="unknown loss 'lidr'.*did you mean 'lidar'"):
        lsn.build_loss({"type": "lidarstereonet", "lidar": "lidr"})
    with pytest.raises(TypeError, match="loss.lidar: expected a term of the total loss"):
        LidarStereoNetLoss(lidar="lidarstereonet")


def test_input_errors(pair):
    loss = LidarStereoNetLoss(plane=None)
    d = pair.disparity
    with pytest.raises(ValueError, match=r"left: expected shape \(B, 3, H, W\)"):
        loss(pair.left[:, :1], pair.right, d, d)
    with pytest.raises(ValueError, match="right: expected batch and size"):
        loss(pair.left, pair.right[..., :-1], d, d)
    with pytest.raises(ValueError, match=r"disparities_left\[1\]: expected shape"):
        loss(pair.left, pair.right, [d, pair.left], [d, d])
    with pytest.raises(TypeError, match="disparities_left: expected a .* non-empty sequence"):
        loss(pair.left, pair.right, [], d)
    with pytest.raises(ValueError, match="disparities_right: expected batch and size"):
        loss(pair.left, pair.right, d, d[..., :-2])
    with pytest.raises(TypeError, match="lidar_right: expected a floating-point tensor"):
        loss(pair.left, pair.right, d, d, lidar_right=d.long())
    with pytest.raises(TypeError, match="mask_left: expected a bool mask"):
        loss(pair.left, pair.right, d, d, mask_left=torch.ones_like(d))
    with pytest.raises(TypeError, match="segments_right: expected integer"):
        loss(pair.left, pair.right, d, d, segments_right=pair.segments.double())


def test_supervised_term_is_off_in_the_paper_and_an_l1_on_known_truth_when_on():
    assert lsn.build_loss("lidarstereonet").terms.keys() == {"lidar", "warping", "smoothness",
                                                            "plane"}
    loss = lsn.build_loss({"type": "lidarstereonet", "lidar": None, "warping": None,
                           "smoothness": None, "plane": None,
                           "supervised": {"type": "supervised"}, "mu_gt": 2.0})
    image = torch.rand(1, 3, 4, 6)
    d = torch.full((1, 1, 4, 6), 5.0, requires_grad=True)
    truth = torch.zeros(1, 1, 4, 6)
    truth[..., 0, :3] = 7.0          # 3 known pixels, |5 - 7| = 2
    truth[..., 1, :3] = 4.0          # 3 known pixels, |5 - 4| = 1
    out = loss(image, image, d, d, truth_left=truth, truth_right=None)
    # left view: mean over the 6 known pixels = 1.5; right view has no truth: 0; mean 0.75
    assert float(out.terms["supervised"]) == pytest.approx(0.75)
    assert float(out.total.detach()) == pytest.approx(1.5)
    out.total.backward()
    assert torch.isfinite(d.grad).all() and d.grad.abs().sum() > 0
