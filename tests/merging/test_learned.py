"""The learned merge (lsn.merging): its evidence against brute force, its choice rule, its
training on separable samples, and lsn.fuse with it (issue 30)."""

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

import lsn
from lsn.classical.base import ClassicalDisparity
from lsn.merging.base import CLASSICAL, FILL, NETWORK
from lsn.merging.evidence import FEATURES, LIDAR_REACH, evidence
from lsn.merging.fit import bad3, train
from lsn.merging.learned import LearnedMerge, MergeNet, choose


def classical(disparity, valid, confidence=0.5):
    valid = np.asarray(valid, bool)
    return ClassicalDisparity(np.where(valid, disparity, 0).astype(np.float32),
                              np.where(valid, confidence, 0).astype(np.float32), valid)


def test_evidence_against_brute_force():
    rng = np.random.default_rng(0)
    left = rng.integers(0, 256, (12, 20), dtype=np.uint8)
    right = np.roll(left, -2, axis=1)
    network = np.full((12, 20), 2.0, np.float32)
    valid = np.ones((12, 20), bool)
    valid[:, :4] = False
    found = classical(np.full((12, 20), 7.0), valid)
    lidar = np.zeros((12, 20), np.float32)
    lidar[6, 10] = 5.0
    features, fill = evidence(network, found, left, right, np.full((12, 20), 0.8), lidar)
    assert features.shape == (12, 20, len(FEATURES)) and features.dtype == np.float32
    f = dict(zip(FEATURES, np.moveaxis(features, -1, 0)))
    np.testing.assert_allclose(f["network"], 0.02)
    np.testing.assert_allclose(f["gap"][valid], 0.5)       # |2 - 7| / 10
    np.testing.assert_allclose(f["gap"][~valid], 5.0)      # no classical value: the cap
    assert (f["classical valid"] == valid).all()
    np.testing.assert_array_equal(fill, 7.0)  # the background fill of a constant map
    # the Lidar channels: distance to the one point (capped at the reach), its gaps
    rows, cols = np.mgrid[:12, :20]
    distance = np.minimum(np.hypot(rows - 6, cols - 10), LIDAR_REACH) / LIDAR_REACH
    np.testing.assert_allclose(f["lidar distance"], distance, atol=1e-6)
    assert f["lidar gap network"][6, 10] == pytest.approx(0.3)     # |5 - 2| / 10
    assert f["lidar gap classical"][6, 10] == pytest.approx(0.2)   # |5 - 7| / 10
    assert f["lidar gap network"][0, 0] == 5.0  # beyond the reach: nothing said


def test_choose_takes_the_likeliest_of_three():
    network = np.array([[1.0, 2.0, 3.0, 4.0]], np.float32)
    found = classical(np.array([[10.0, 20.0, 0.0, 0.0]]), [[1, 1, 0, 0]])
    fill = np.full((1, 4), 9.0, np.float32)
    # p of the network, the classical value, the fill; the fill counts only in holes, the
    # classical value only where valid
    p = np.array([[[0.9, 0.2, 0.95], [0.3, 0.8, 0.1], [0.7, 0.9, 0.6], [0.2, 0.9, 0.4]]],
                 np.float32)
    out = choose(network, found, fill, p)
    assert out.disparity.tolist() == [[1.0, 20.0, 3.0, 9.0]]
    assert out.source.tolist() == [[NETWORK, CLASSICAL, NETWORK, FILL]]
    np.testing.assert_allclose(out.confidence, [[0.9, 0.8, 0.7, 0.4]])
    # without a Lidar (fill_holes) every hole takes the fill, as the rule does
    assert choose(network, found, fill, p, fill_holes=True).disparity.tolist() == \
        [[1.0, 20.0, 9.0, 9.0]]
    # no classical value anywhere: nothing to fill from, the network everywhere
    none = classical(np.zeros((1, 4)), [[0, 0, 0, 0]])
    assert choose(network, none, fill, p).source.tolist() == [[NETWORK] * 4]


def test_oracle3_and_rights_against_brute_force():
    from lsn.merging.fit import SceneMaps, oracle3, rights

    rng = np.random.default_rng(0)
    shape = (6, 7)
    gt = rng.uniform(1, 30, shape).astype(np.float32)
    network = gt + rng.normal(0, 4, shape).astype(np.float32)
    valid = rng.random(shape) < 0.6
    found = classical(gt + rng.normal(0, 4, shape), valid)
    fill = (gt + rng.normal(0, 4, shape)).astype(np.float32)
    zeros = np.zeros(shape, np.float32)
    m = SceneMaps("s@64", "s", network, zeros, found, zeros.astype(np.uint8),
                  zeros.astype(np.uint8), None, network, zeros.astype(np.uint8), zeros, gt,
                  features=np.zeros(shape + (len(FEATURES),), np.float32), fill=fill)
    best, right = oracle3(m), rights(m)
    for i in range(shape[0]):
        for j in range(shape[1]):
            options = [network[i, j], found.disparity[i, j] if valid[i, j] else fill[i, j]]
            assert best[i, j] == min(options, key=lambda v: abs(v - gt[i, j]))
            assert right[i, j, 0] == (abs(network[i, j] - gt[i, j]) <= 3)
            assert right[i, j, 1] == (valid[i, j] and abs(found.disparity[i, j] - gt[i, j]) <= 3)
            assert right[i, j, 2] == (abs(fill[i, j] - gt[i, j]) <= 3)


def test_training_learns_which_estimate_is_right():
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(4000, len(FEATURES), generator=gen)
    labels = torch.stack([x[:, 0] > 0, x[:, 1] > 0.5, x[:, 2] < 0], 1).float()
    mask = torch.ones_like(labels)
    mask[::2, 1] = 0  # the classical label counts only where given
    net = train(x, labels, mask, steps=200)
    with torch.no_grad():
        right = ((net(x) > 0).float() == labels).float().mean(0)
    assert right.min() > 0.95, right
    assert bad3(np.array([1.0, 5.0, 0.0]), np.array([1.0, 1.0, 0.0])) == 0.5


def test_fuse_with_a_learned_merge_reports_its_probability(tmp_path):
    from test_fusion import KW

    rng = np.random.default_rng(0)
    left = rng.integers(0, 256, (64, 128, 3), dtype=np.uint8)
    right = np.roll(left, -4, axis=1)
    lidar = np.zeros((64, 128), np.float32)
    lidar[::5, ::3] = 4.0
    torch.manual_seed(0)
    net = MergeNet()
    path = tmp_path / "merge.safetensors"
    save_file({k: v.contiguous() for k, v in net.state_dict().items()}, str(path))
    result = lsn.fuse(left, right, lidar, merge={"type": "learned", "weights": str(path)},
                      return_details=True, **KW)
    assert result.confidence.shape == lidar.shape
    assert 0 <= result.confidence.min() and result.confidence.max() <= 1
    took = result.source == CLASSICAL
    np.testing.assert_array_equal(result.disparity[took], result.classical.disparity[took])
    with pytest.raises(ValueError, match="weights: expected a learned merge's safetensors file"):
        LearnedMerge(str(tmp_path / "missing.safetensors"))
    # weights of another shape (issue 30's first, two-output merge) are refused by name
    old = {k: v for k, v in net.state_dict().items()}
    old["layers.4.weight"], old["layers.4.bias"] = old["layers.4.weight"][:2], old["layers.4.bias"][:2]
    save_file({k: v.contiguous() for k, v in old.items()}, str(tmp_path / "old.safetensors"))
    with pytest.raises(ValueError, match="is not a learned merge of 3 outputs"):
        LearnedMerge(str(tmp_path / "old.safetensors"))
