"""The disparity range from the data (lsn.pipeline.disparity_range) and its use by predict / fuse."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

import lsn
from lsn.pipeline.disparity_range import (MARGIN, PAD, DisparityRange, RangeWarning, choose_range,
                                 classical_max_disparity, robust_max, using_range)
from lsn.pipeline.inference import predict

from pairs import shifted_pair


def test_robust_max_ignores_a_few_outliers():
    d = np.zeros((100, 100), np.float32)
    d[::2, ::2] = 40.0
    d[0, :5] = 500.0  # 5 of 2,505 points: a wrong return each
    assert robust_max(d) == pytest.approx(40.0)
    assert robust_max(np.zeros((3, 3))) == 0.0
    assert robust_max(torch.full((2, 2), 7.0)) == pytest.approx(7.0)


def test_range_from_the_lidar_rounds_up_and_never_shrinks_below_the_model():
    lidar = np.zeros((40, 400), np.float32)
    lidar[20, ::4] = 150.0
    r = choose_range(96, lidar.shape, lidar=lidar)
    assert r == DisparityRange(192, pytest.approx(150 * MARGIN + PAD), "lidar", True)
    lidar[lidar > 0] = 20.0
    assert choose_range(96, lidar.shape, lidar=lidar).max_disparity == 96
    with pytest.warns(RangeWarning):  # within the width (rounded up to 16): not covered
        assert choose_range(96, (40, 60), lidar=np.where(lidar > 0, 50.0, 0.0)
                            ).max_disparity == 64


def test_a_user_range_below_the_need_is_kept_with_a_warning():
    lidar = np.zeros((40, 400), np.float32)
    lidar[20, ::4] = 150.0
    with pytest.warns(RangeWarning, match=r"needs disparities up to 18\d px .* runs with 112"):
        r = choose_range(96, lidar.shape, lidar=lidar, max_disparity=100)
    assert (r.max_disparity, r.source, r.covered) == (112, "user", False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert choose_range(96, lidar.shape, lidar=lidar, max_disparity=200).covered
    with pytest.raises(ValueError, match="max_disparity: expected a positive number"):
        choose_range(96, lidar.shape, max_disparity=-3)


def test_without_lidar_the_range_comes_from_sgbm():
    left, right, _ = shifted_pair(130, width=400)
    found = classical_max_disparity(left, right)
    assert 125 <= found <= 135
    r = choose_range(96, left.shape[:2], left=left, right=right)
    assert (r.max_disparity, r.source) == (160, "classical")  # 130 * 1.15 + 8 = 157.5
    assert classical_max_disparity(left[:, :20], right[:, :20]) == 0.0  # too narrow to search


def test_using_range_restores_the_network_and_its_spec():
    net = lsn.build_model("lidarstereonet-lite").eval()
    with using_range(net, 192):
        assert (net.max_disparity, net.matching.planes) == (192, 48)
        assert net.spec.matching.max_disparity == 192
        with torch.no_grad():
            assert net(torch.rand(1, 3, 32, 64), torch.rand(1, 3, 32, 64)).left.shape == (
                1, 1, 32, 64)
    assert (net.max_disparity, net.spec.matching.max_disparity) == (96, 96)
    with pytest.raises(ValueError, match="max_disparity: expected a positive multiple of 16"):
        net.max_disparity = 100


def test_a_head_with_a_fixed_range_says_so():
    net = lsn.build_model("lidarstereonet-lite")

    class Fixed(torch.nn.Module):
        max_disparity = 64

    net.matching = Fixed()
    with pytest.raises(TypeError, match="max_disparity: the matching head Fixed has a fixed"):
        net.max_disparity = 128


def test_a_checkpoint_loads_into_another_range(tmp_path):
    from lsn.checkpoint import save_checkpoint

    net = lsn.build_model("lidarstereonet-lite")
    path = tmp_path / "c.pt"
    save_checkpoint(path, model=net, spec=net.spec)
    loaded = lsn.create_model("lidarstereonet-lite", pretrained=path,
                              matching={"max_disparity": 192})
    assert loaded.max_disparity == 192
    for a, b in zip(loaded.state_dict().values(), net.state_dict().values()):
        assert torch.equal(a, b)


def test_disparities_beyond_the_presets_range_are_not_clipped():
    """The lite preset's range is 96 px; a pair shifted by 120 px comes out at 120 px."""
    left, right, truth = shifted_pair(120)
    lidar = np.where(np.random.default_rng(1).random(truth.shape) < 0.05, truth, 0.0)
    net = lsn.create_model("lidarstereonet-lite", pretrained=True)
    judged = truth > 0
    own = predict(net, left, right, lidar, max_disparity=None)[0, 0].numpy()
    auto = predict(net, left, right, lidar)[0, 0].numpy()
    assert own[judged].max() < 96  # the network's own range clips
    assert abs(np.median(auto[judged]) - 120) < 2
    assert net.max_disparity == 96  # predict left the network as it was
    fused = lsn.fuse(left, right, lidar, progress=False, return_details=True)
    assert fused.range.max_disparity == 160 and fused.range.source == "lidar"
    assert abs(np.median(fused.disparity[judged]) - 120) < 2
