"""The Lidar filters: the feedback rule against a brute-force reference, counts, errors."""

import numpy as np
import pytest
import torch

import lsn
from lsn.filters import FeedbackFilter, feedback_filter, robust_only_filter


def brute_force_keep(verify, lidar, px, rel):
    keep = np.zeros_like(lidar, dtype=bool)
    for idx in np.ndindex(lidar.shape):
        if lidar[idx] > 0:
            keep[idx] = abs(verify[idx] - lidar[idx]) <= max(px, rel * lidar[idx])
    return keep


def random_pair(seed=0, shape=(2, 1, 6, 9)):
    g = torch.Generator().manual_seed(seed)
    verify = torch.rand(shape, generator=g) * 60
    lidar = (verify + torch.randn(shape, generator=g) * 4).clamp(min=0)
    lidar = lidar * (torch.rand(shape, generator=g) < 0.5)
    return verify, lidar


@pytest.mark.parametrize("px,rel", [(3.0, 0.05), (1.0, 0.0), (0.5, 0.2)])
def test_feedback_matches_brute_force(px, rel):
    verify, lidar = random_pair()
    out = feedback_filter(verify, lidar, threshold_px=px, threshold_rel=rel)
    want = brute_force_keep(verify.numpy(), lidar.numpy(), px, rel)
    np.testing.assert_array_equal(out.mask_left.numpy(), want)
    np.testing.assert_array_equal(out.lidar_left.numpy(), lidar.numpy() * want)
    assert out.kept["left"] == want.sum()
    assert out.removed["left"] == (lidar > 0).sum().item() - want.sum()
    assert out.lidar_right is None and "right" not in out.kept


def test_feedback_both_views_and_module_equals_function():
    verify_l, lidar_l = random_pair(1)
    verify_r, lidar_r = random_pair(2)
    module = FeedbackFilter(threshold_px=2.0, threshold_rel=0.1)
    a = module(verify_l, lidar_l, verify_r, lidar_r)
    b = feedback_filter(verify_l, lidar_l, verify_r, lidar_r, threshold_px=2.0, threshold_rel=0.1)
    for x, y in [(a.mask_left, b.mask_left), (a.mask_right, b.mask_right),
                 (a.lidar_right, b.lidar_right)]:
        assert torch.equal(x, y)
    assert a.kept["right"] + a.removed["right"] == int((lidar_r > 0).sum())


def test_removes_moved_points_keeps_good_ones():
    truth = torch.full((1, 1, 20, 30), 40.0)
    lidar = truth.clone() + torch.randn_like(truth) * 0.3
    moved = torch.zeros_like(truth, dtype=torch.bool)
    moved[..., ::3, ::2] = True
    lidar[moved] += 25.0
    out = feedback_filter(truth, lidar)
    assert not out.mask_left[moved].any()
    assert out.mask_left[~moved].all()


def test_robust_only_keeps_every_point():
    verify, lidar = random_pair()
    out = robust_only_filter(verify, lidar)
    assert torch.equal(out.mask_left, lidar > 0)
    assert torch.equal(out.lidar_left, lidar)
    assert out.removed["left"] == 0 and out.kept["left"] == int((lidar > 0).sum())
    assert torch.equal(lsn.build_filter("robust_only")(None, lidar).mask_left, lidar > 0)


def test_empty_lidar_keeps_nothing_without_error():
    verify = torch.rand(1, 1, 4, 5)
    out = feedback_filter(verify, torch.zeros(1, 1, 4, 5))
    assert out.kept == {"left": 0} and out.removed == {"left": 0}
    assert not out.mask_left.any()


def test_bad_inputs_name_the_argument():
    verify, lidar = random_pair()
    with pytest.raises(TypeError, match="lidar_left: expected a floating-point tensor"):
        feedback_filter(verify, lidar.long())
    with pytest.raises(ValueError, match="verify_left: expected batch and size"):
        feedback_filter(verify[..., :4], lidar)
    with pytest.raises(TypeError, match="verify_left: expected a floating-point tensor"):
        feedback_filter(verify.long(), lidar)
    with pytest.raises(ValueError, match="verify_right: expected a right Verify disparity"):
        feedback_filter(verify, lidar, None, lidar)
    with pytest.raises(ValueError, match=r"lidar_left: expected shape \(B, 1, H, W\)"):
        feedback_filter(verify, lidar[:, 0])


def test_threshold_spec_is_validated():
    with pytest.raises(lsn.SpecError, match="filter.threshold_px: Input should be greater than 0"):
        lsn.build_filter({"type": "feedback", "threshold_px": 0})
