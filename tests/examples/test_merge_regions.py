"""examples/merge_regions.py: its regions and KITTI's rule against brute force on a tiny map."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def load():
    spec = importlib.util.spec_from_file_location("merge_regions", EXAMPLES / "merge_regions.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_regions_and_the_rule_against_brute_force():
    module = load()
    from lsn.classical.base import ClassicalDisparity
    from lsn.merging.fit import SceneMaps

    rng = np.random.default_rng(0)
    shape = (6, 5)
    gt = rng.choice([0.0, 10.0, 20.0, 50.0], shape).astype(np.float32)
    objects = (rng.random(shape) < 0.3).astype(np.int32)
    lidar = np.zeros(shape, np.float32)
    lidar[3, :3] = 9.0  # columns 0-2 have their first point in row 3; 3-4 none
    valid = rng.random(shape) < 0.6
    zeros = np.zeros(shape, np.float32)
    found = ClassicalDisparity(zeros, zeros, valid)
    m = SceneMaps("d@scan", "d", zeros, zeros, found, zeros.astype(np.uint8),
                  zeros.astype(np.uint8), lidar, zeros, zeros.astype(np.uint8), zeros, gt,
                  features=np.zeros(shape + (20,), np.float32), fill=zeros, objects=objects)
    masks = module.regions(m)
    assert list(masks) == list(module.REGIONS)
    for i in range(shape[0]):
        for j in range(shape[1]):
            judged = gt[i, j] > 0
            above = i < (3 if j < 3 else shape[0])
            expected = {"all": judged, "cars": judged and objects[i, j] > 0,
                        "far (< 15 px)": judged and gt[i, j] < 15,
                        "near (> 40 px)": judged and gt[i, j] > 40,
                        "above the scan": judged and above,
                        "matcher's holes": judged and not valid[i, j]}
            expected["rest"] = judged and not any(
                v for k, v in expected.items() if k != "all")
            for name, value in expected.items():
                assert masks[name][i, j] == value, (name, i, j)
    pred = np.array([10.0, 10.0, 100.0, 100.0])
    truth = np.array([12.9, 13.1, 105.2, 106.0])  # 3 px, or 5% of the truth
    assert module.right(pred, truth).tolist() == [True, False, True, False]


def test_the_choice_cnn_crops_and_reads_the_evidence_as_an_image():
    spec = importlib.util.spec_from_file_location("merge_cnn", EXAMPLES / "merge_cnn.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    import torch

    from lsn.classical.base import ClassicalDisparity
    from lsn.merging.fit import SceneMaps

    rng = np.random.default_rng(0)
    shape = (70, 80)
    gt = rng.uniform(5, 30, shape).astype(np.float32)
    network = (gt + rng.normal(0, 4, shape)).astype(np.float32)
    valid = rng.random(shape) < 0.7
    found = ClassicalDisparity(
        np.where(valid, np.maximum(gt + rng.normal(0, 4, shape), 0.5), 0).astype(np.float32),
        valid.astype(np.float32), valid)
    image = rng.integers(0, 256, shape + (3,), dtype=np.uint8)
    zeros = np.zeros(shape, np.float32)
    m = SceneMaps("s@64", "s", network, np.full(shape, 0.5, np.float32), found, image, image,
                  None, network, zeros.astype(np.uint8), zeros, gt)
    (x, label, counts), = module.crops(m, np.random.default_rng(1), 1)
    assert x.shape == (20, 64, 64) and label.shape == counts.shape == (64, 64)
    # the whole map as one crop: the label and where it counts, pixel by pixel
    m.gt, m.network = gt[:64, :64], network[:64, :64]
    for name in ("left", "right"):
        setattr(m, name, image[:64, :64])
    m.classical = ClassicalDisparity(found.disparity[:64, :64], found.confidence[:64, :64],
                                     valid[:64, :64])
    m.network_confidence = np.full((64, 64), 0.5, np.float32)
    m.features = None
    m.__post_init__()
    (x, label, counts), = module.crops(m, np.random.default_rng(1), 1)
    right = np.abs(m.network - m.gt) <= 3
    other = np.where(valid[:64, :64], np.abs(m.classical.disparity - m.gt) <= 3,
                     np.abs(m.fill - m.gt) <= 3)
    np.testing.assert_array_equal(label, right)
    np.testing.assert_array_equal(counts, right != other)
    np.testing.assert_array_equal(x, m.features.transpose(2, 0, 1).astype(np.float16))
    net = module.train([(x, label, counts)] * 4, steps=2)
    bigger = np.zeros((1, 20) + shape, np.float32)
    assert net(torch.from_numpy(bigger)).shape == (1, 1) + shape  # fully convolutional


def test_the_probes_context_channels_are_box_means_of_the_named_channels():
    spec = importlib.util.spec_from_file_location("merge_probe", EXAMPLES / "merge_probe.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    from lsn.merging.evidence import FEATURES

    rng = np.random.default_rng(2)
    features = rng.random((7, 9, len(FEATURES))).astype(np.float32)
    out = module.with_context(features, (3, 5))
    assert out.shape == (7, 9, len(FEATURES) + 2 * len(module.CONTEXT))
    np.testing.assert_array_equal(out[..., :len(FEATURES)], features)
    # brute force: the window's mean with the border mirrored (d c b a | a b c d)
    rows = np.r_[np.arange(5)[::-1], np.arange(7), np.arange(7)[::-1][:5]]
    cols = np.r_[np.arange(5)[::-1], np.arange(9), np.arange(9)[::-1][:5]]
    k = len(FEATURES)
    for w, size in enumerate((3, 5)):
        for c, name in enumerate(module.CONTEXT):
            plane = features[..., FEATURES.index(name)][np.ix_(rows, cols)]
            half = size // 2
            for i in range(7):
                for j in range(9):
                    window = plane[i + 5 - half:i + 5 + half + 1, j + 5 - half:j + 5 + half + 1]
                    assert abs(out[i, j, k + w * len(module.CONTEXT) + c] - window.mean()) < 1e-5
    assert module.windows_of("15,41") == (15, 41) and module.windows_of("none") == ()


def test_the_probes_cross_channels_against_brute_force():
    """merge_probe's cross-examination channels: 1 - S_min / S(d) with S linearly interpolated
    between planes, and the network's probability within 3 px of a map, from the distribution
    of the trilinear upsampled scores (the soft-argmin's), on tiny inputs."""
    import torch
    import torch.nn.functional as F
    from types import SimpleNamespace

    from lsn.matching.regression import disparity_regression, plane_disparities

    spec = importlib.util.spec_from_file_location("merge_probe", EXAMPLES / "merge_probe.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    rng = np.random.default_rng(3)
    aggregate = rng.integers(1, 500, (3, 4, 8)).astype(np.int16)
    disparity = rng.uniform(-1.0, 9.0, (3, 4)).astype(np.float32)
    disparity[0, 0] = np.nan
    ratio = module.sgm_ratio(aggregate, disparity)
    for (y, x), d in np.ndenumerate(np.clip(np.nan_to_num(disparity), 0, 7)):
        low = int(np.floor(d))
        high = min(low + 1, 7)
        at = aggregate[y, x, low] * (1 - (d - low)) + aggregate[y, x, high] * (d - low)
        assert abs(ratio[y, x] - (1 - aggregate[y, x].min() / max(at, 1.0))) < 1e-5
    assert ratio[0, 0] == np.float32(1 - aggregate[0, 0].min() / max(aggregate[0, 0, 0], 1))

    cost = torch.from_numpy(rng.normal(0, 3, (1, 1, 2, 3, 4)).astype(np.float32))
    scores = SimpleNamespace(cost=cost, size=(8, 12), max_disparity=16)
    target = rng.uniform(0, 15, (7, 11)).astype(np.float32)  # cropped to 7 x 11
    own = disparity_regression(cost, (8, 12), 16)[0, 0, :7, :11].numpy()
    mass = module.mass_within(scores, [target, own], (7, 11))
    p = torch.softmax(F.interpolate(cost.permute(0, 1, 4, 2, 3), (16, 8, 12), mode="trilinear",
                                    align_corners=True), dim=2)[0, 0, :, :7, :11].numpy()
    values = plane_disparities(4, 16).numpy()
    for i, t in enumerate((target, own)):
        near = np.abs(values[:, None, None] - t[None]) <= 3.0
        np.testing.assert_allclose(mass[i], (p * near).sum(0), atol=1e-5)
    assert module.indices_of("0,2") == [0, 2] and module.indices_of("none") == []
