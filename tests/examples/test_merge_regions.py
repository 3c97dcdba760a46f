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
