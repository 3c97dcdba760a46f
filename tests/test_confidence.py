"""lsn.pipeline.confidence, lsn.matching.disparity_spread and lsn.metrics.sparsification: the spread
against a materialised volume, the blend, the capture of scores, predict's and fuse's
confidence, and the sparsification curve against brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

import lsn
from lsn.pipeline.confidence_domain import measuring
from lsn.pipeline.confidence import (AGREEMENT_SCALE, SPREAD_SCALE, blend, capture_scores,
                            spread_confidence)
from lsn.matching.regression import disparity_regression, disparity_spread
from lsn.metrics import sparsification
from model_tiny import tiny_spec
from test_fusion import TINY as FUSE_TINY
from test_fusion import pair  # noqa: F401  (the fixture)

TINY = tiny_spec(matching={"type": "hourglass", "max_disparity": 16, "channels": 4,
                           "hourglasses": 1})


# -- the spread ----------------------------------------------------------------------------
def materialised_spread(cost: torch.Tensor, size: tuple[int, int], d: int) -> torch.Tensor:
    """The brute force: the full (D, H, W) volume, its softmax, mean and std."""
    volume = F.interpolate(cost.permute(0, 1, 4, 2, 3), (d, *size), mode="trilinear",
                           align_corners=True)[:, 0]
    p = torch.softmax(volume, dim=1)
    planes = cost.shape[-1]  # the disparity each upsampled plane holds, px
    k = (4 * torch.arange(d, dtype=cost.dtype) * (planes - 1) / (d - 1)).view(1, d, 1, 1)
    mean = (p * k).sum(1, keepdim=True)
    return ((p * (k - mean) ** 2).sum(1, keepdim=True)).sqrt()


def test_spread_equals_the_materialised_volume():
    cost = torch.randn(2, 1, 3, 5, 4, dtype=torch.float64) * 3
    got = disparity_spread(cost, (12, 20), 16)
    assert got.shape == (2, 1, 12, 20) and got.dtype == torch.float64
    assert torch.allclose(got, materialised_spread(cost, (12, 20), 16), atol=1e-10)


def test_spread_of_a_peak_is_zero_and_of_a_flat_distribution_the_uniform_std():
    peak = torch.full((1, 1, 2, 2, 4), -50.0)
    peak[..., 2] = 50.0
    assert disparity_spread(peak, (8, 8), 16).abs().max() < 1e-4
    flat = torch.zeros(1, 1, 2, 2, 4)
    uniform = 0.8 * math.sqrt((16 ** 2 - 1) / 12)  # 0, 0.8, .. 12 px equally likely
    assert torch.allclose(disparity_spread(flat, (8, 8), 16), torch.tensor(uniform))


def test_spread_has_no_gradient_and_leaves_the_regression_alone():
    cost = torch.randn(1, 1, 2, 3, 4, requires_grad=True)
    assert not disparity_spread(cost, (8, 12), 16).requires_grad
    disparity_regression(cost, (8, 12), 16).sum().backward()
    assert cost.grad is not None


# -- blend ---------------------------------------------------------------------------------
def test_blend_against_the_formula():
    own = np.array([[0.2, 0.9, 0.5]], np.float32)
    d = np.array([[10.0, 20.0, 30.0]], np.float32)
    lidar = np.array([[10.0, 0.0, 26.0]], np.float32)
    sgbm = np.array([[13.0, 20.0, 0.0]], np.float32)
    got = blend(own, d, (lidar, 1.0), (sgbm, 0.5))
    a = lambda e: math.exp(-e / AGREEMENT_SCALE)  # noqa: E731
    want = [(0.2 + 1.0 * a(0) + 0.5 * a(3)) / 2.5, (0.9 + 0.5 * a(0)) / 1.5,
            (0.5 + a(4)) / 2.0]
    assert np.allclose(got[0], want, atol=1e-6)
    assert np.array_equal(blend(own, d), own)  # no measurement: c_net itself
    assert np.array_equal(blend(own, d, (None, 1.0), (lidar, 0.0)), own)


def test_blend_rejects_maps_of_another_shape():
    with pytest.raises(TypeError, match=r"measurements: expected maps of shape \(1, 3\)"):
        blend(np.zeros((1, 3)), np.zeros((1, 3)), (np.zeros((3, 1)), 1.0))


def test_spread_confidence():
    spread = torch.tensor([0.0, SPREAD_SCALE, 1e6])
    assert torch.allclose(spread_confidence(spread), torch.tensor([1.0, math.exp(-1), 0.0]))
    assert np.allclose(spread_confidence(spread.numpy()), [1.0, math.exp(-1), 0.0])


# -- capture and predict ---------------------------------------------------------------------
def tiny_net(seed: int = 0):
    torch.manual_seed(seed)
    return lsn.create_model(TINY)


def test_capture_scores_keeps_the_last_regression_and_removes_its_hooks():
    net = tiny_net()
    left, right = torch.rand(1, 3, 32, 64), torch.rand(1, 3, 32, 64)
    with capture_scores(net) as scores, torch.no_grad():
        out = net(left, right)
    assert scores.cost.shape[:2] == (1, 1) and scores.size == (32, 64)
    spread = scores.spread()
    assert spread.shape == (1, 1, 32, 64) and (spread >= 0).all()
    assert all(not m._forward_hooks for m in net.modules())
    assert out.left.shape == (1, 1, 32, 64)
    # the spread came from the regression's own pass, and is the one computed afresh
    assert scores.computed is not None
    torch.testing.assert_close(spread, disparity_spread(scores.cost, scores.size,
                                                        scores.max_disparity), rtol=0, atol=0)
    from lsn.matching.regression import DisparityRegression

    assert all(not m.keep_spread and m.spread is None for m in net.modules()
               if isinstance(m, DisparityRegression))
    # with gradients (training, adaptation) nothing is computed beside the disparity
    with capture_scores(net) as scores:
        net(left, right)
    assert scores.computed is None and scores.spread().shape == (1, 1, 32, 64)


def test_disparity_and_spread_in_one_pass_are_the_two_functions():
    from lsn.matching.regression import disparity_and_spread

    cost = torch.randn(2, 1, 5, 7, 6, dtype=torch.float64) * 3
    disparity, spread = disparity_and_spread(cost, (20, 28), 24)
    assert torch.equal(disparity, disparity_regression(cost, (20, 28), 24))
    assert torch.equal(spread, disparity_spread(cost, (20, 28), 24))


def test_capture_scores_needs_a_soft_argmin():
    with pytest.raises(TypeError, match="no DisparityRegression"):
        with capture_scores(torch.nn.Linear(2, 2)):
            pass


@pytest.mark.parametrize("scale", [1.0, 0.5])
def test_predict_confidence_leaves_the_disparity_as_it_was(scale):
    net = tiny_net()
    rng = np.random.default_rng(1)
    left = rng.integers(0, 256, (64, 128, 3), dtype=np.uint8)
    right = np.roll(left, -3, axis=1)
    lidar = np.zeros((64, 128), np.float32)
    lidar[::4, ::5] = 3.0
    plain = lsn.predict(net, left, right, lidar, scale=scale)
    result = lsn.predict(net, left, right, lidar, scale=scale, return_details=True)
    assert isinstance(result, lsn.PredictResult) and torch.equal(plain, result.disparity)
    confidence = result.confidence
    assert confidence.shape == (1, 1, 64, 128) and confidence.dtype == torch.float32
    assert (confidence >= 0).all() and (confidence <= 1).all()
    assert result.range.max_disparity >= net.max_disparity
    # the old flag still gives the old tuple, with a warning
    with pytest.warns(DeprecationWarning, match="return_details"):
        old = lsn.predict(net, left, right, lidar, scale=scale, return_confidence=True)
    assert torch.equal(old[0], plain) and torch.equal(old[1], confidence)


def test_predict_confidence_rises_where_the_lidar_agrees():
    """The Lidar's agreement is blended in at its points: against the same network with
    the Lidar's points moved 30 px off (the prediction changes a little, the agreement a
    lot), the confidence at those points is higher where they agree."""
    net = tiny_net()
    rng = np.random.default_rng(2)
    left = rng.integers(0, 256, (64, 128, 3), dtype=np.uint8)
    right = np.roll(left, -3, axis=1)
    first = lsn.predict(net, left, right)[0, 0].numpy()
    points = np.zeros((64, 128), bool)
    points[::4, ::5] = True
    agreeing = np.where(points, first, 0.0).astype(np.float32)
    wrong = np.where(points, first + 30.0, 0.0).astype(np.float32)
    c_agree = lsn.predict(net, left, right, agreeing, return_details=True,
                          max_disparity=None).confidence
    c_wrong = lsn.predict(net, left, right, wrong, return_details=True,
                          max_disparity=None).confidence
    assert c_agree[0, 0].numpy()[points].mean() > c_wrong[0, 0].numpy()[points].mean() + 0.2


# -- fuse ----------------------------------------------------------------------------------
def test_fuse_details_carry_a_confidence(pair):  # noqa: F811
    """With a classical matcher, the calibrated probability of what the merge took; without
    one, the blend of c_net and the kept Lidar's agreement (what lsn.fuse computes: the
    network here is a random one, whose confidence lsn.fuse withholds outside
    ``measuring()``, tests/test_confidence_domain.py)."""
    with measuring():
        from lsn.merging.evidence import evidence
        from lsn.merging.merge_model import shipped

        left, right, lidar = pair
        kw = dict(model=FUSE_TINY, pretrained=False, progress=False, return_details=True)
        r = lsn.fuse(left, right, lidar, guide_lidar="raw", **kw)
        assert r.confidence.shape == left.shape[:2] and r.confidence.dtype == np.float32
        assert (r.confidence >= 0).all() and (r.confidence <= 1).all()
        assert r.network_confidence.shape == left.shape[:2]
        model = shipped()
        features, _ = evidence(r.network, r.classical, left, right, r.network_confidence, lidar)
        p = model.probabilities(features)
        # the default merge (the learned one) keeps the rule's choice where its model is unsure:
        # there the rule's calibration, where it overruled the rule the learned choice's
        from lsn.merging.confidence_merge import confidence_merge

        rule = confidence_merge(r.network, r.classical, left, right,
                                network_confidence=r.network_confidence).source
        want = np.where(r.source == rule, model.confidence(p, r.source, "rule"),
                        model.confidence(p, r.source, "learned"))
        np.testing.assert_allclose(r.confidence, want, atol=1e-5)
        assert {"rule", "learned"} <= set(model.calibration)  # the shipped weights carry both
        ruled = lsn.fuse(left, right, lidar, guide_lidar="raw", merge="confidence", **kw)
        np.testing.assert_allclose(ruled.confidence, model.confidence(p, ruled.source, "rule"),
                                   atol=1e-5)
        # the module's formula, pixel by pixel, without a matcher:
        # c = (c_net + w_l a_l) / (1 + w_l), a = exp(-|d - m| / 2 px), at the kept Lidar points
        from lsn.pipeline.confidence import AGREEMENT_SCALE, LIDAR_WEIGHT

        r = lsn.fuse(left, right, lidar, classical=None, **kw)
        d = r.disparity.astype(np.float64)
        kept = np.where(r.kept_left, r.lidar_left, 0.0)
        total = r.network_confidence.astype(np.float64).copy()
        weights = np.ones_like(total)
        for y, x in zip(*np.nonzero(kept > 0)):
            total[y, x] += LIDAR_WEIGHT * np.exp(-abs(d[y, x] - kept[y, x]) / AGREEMENT_SCALE)
            weights[y, x] += LIDAR_WEIGHT
        np.testing.assert_allclose(r.confidence, total / weights, atol=1e-5)
        # and it is not c_net alone: the measurements moved it where they exist
        assert np.abs(r.confidence - r.network_confidence)[kept > 0].max() > 1e-3


# -- sparsification ------------------------------------------------------------------------
def brute_sparsification(error, confidence, threshold, steps):
    order = sorted(range(len(error)), key=lambda i: -confidence[i])  # stable, as argsort
    curve = []
    for k in range(steps):
        keep = max(1, round(len(error) * (1 - k / steps)))
        curve.append(sum(error[i] > threshold for i in order[:keep]) / keep)
    return curve


def test_sparsification_against_brute_force():
    rng = np.random.default_rng(0)
    error = rng.exponential(3.0, 101)
    confidence = rng.random(101)
    curve, auc = sparsification(error, confidence, threshold=3.0, steps=20)
    want = brute_sparsification(error.tolist(), confidence.tolist(), 3.0, 20)
    assert np.allclose(curve, want) and math.isclose(auc, float(np.mean(want)))


def test_the_oracle_curve_falls_and_bounds_every_other():
    rng = np.random.default_rng(1)
    error = rng.exponential(3.0, 500)
    oracle, best = sparsification(error, -error)
    assert (np.diff(oracle) <= 1e-12).all()
    for _ in range(5):
        assert sparsification(error, rng.random(500))[1] >= best
    assert math.isclose(oracle[0], float((error > 3).mean()))


@pytest.mark.parametrize("error, confidence, message", [
    (np.zeros(3), np.zeros(4), "confidence: expected the shape of error"),
    (np.zeros(0), np.zeros(0), "error: expected at least one judged pixel"),
    (np.array([np.nan]), np.zeros(1), "expected finite values"),
])
def test_sparsification_errors_name_the_argument(error, confidence, message):
    with pytest.raises(ValueError, match=message):
        sparsification(error, confidence)
