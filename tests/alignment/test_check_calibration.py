"""The calibration check (lsn.alignment, issue 31): its two terms against brute force, and on
the real KITTI frames (not those its tolerances were chosen on, kitti_raw_train): the true
extrinsic passes, a yaw of 0.5 and 1 deg and a pitch of 0.5 deg added are found and undone
within 0.1 deg."""

import cv2
import numpy as np
import pytest
from dataclasses import replace

from lsn.alignment import check_calibration
from lsn.alignment.check import correction
from lsn.alignment.edges import DECAY, LEAST_JUMP, REACH, edge_map, scan_discontinuities
from lsn.data.calibration import read_calibration
from lsn.io import read_points
from shared_data import require_shared_data


def test_scan_discontinuities_against_brute_force():
    rng = np.random.default_rng(0)
    points = rng.uniform(1, 30, (50, 3))
    r = np.linalg.norm(points, axis=1)
    got = scan_discontinuities(points)
    for i in range(50):
        jumps = [r[j] - r[i] for j in (i - 1, i + 1) if 0 <= j < 50]
        jump = max(max(jumps), 0.0)
        assert got[i] == pytest.approx(np.sqrt(jump) if jump >= LEAST_JUMP else 0.0)


def test_edge_map_spreads_an_edge_with_its_decay():
    grey = np.zeros((21, 21), np.float32)
    grey[:, 11:] = 100.0  # one vertical edge between columns 10 and 11
    edges = edge_map(grey)
    assert edges[10, 10] == pytest.approx(1.0) and edges[10, 11] == pytest.approx(1.0)
    for distance in range(1, REACH + 1):  # beyond the two edge columns, decaying
        assert edges[10, 10 - distance] == pytest.approx(DECAY ** distance, rel=1e-5)
    assert edges[10, 10 - REACH - 1] == 0


def frames():
    shared = require_shared_data("kitti_object", "kitti_raw")
    base = shared / "kitti_object" / "training"
    out = [(base / "image_2" / f"{f}.png", base / "image_3" / f"{f}.png",
            base / "velodyne" / f"{f}.bin", read_calibration(base / "calib" / f"{f}.txt"))
           for f in ("000000", "000001")]
    return out


@pytest.mark.parametrize("index", [0, 1])
def test_the_check_finds_a_known_rotation_and_passes_the_truth(index):
    left, right, scan, calib = frames()[index]
    left, right = (cv2.imread(str(p))[..., ::-1].copy() for p in (left, right))
    points = read_points(scan)
    truth = check_calibration(left, right, points, calib)
    assert truth.verdict == "ok", truth
    assert truth.points > 15000 and truth.disagreement < 0.15
    for axis, degrees in ((1, 0.5), (1, 1.0), (0, 0.5)):  # yaw, yaw, pitch
        rotation = np.zeros(3)
        rotation[axis] = degrees
        wrong = replace(calib, T_velo_to_cam=correction(rotation, np.zeros(3))
                        @ calib.T_velo_to_cam)
        found = check_calibration(left, right, points, wrong)
        assert found.verdict == "off", found
        np.testing.assert_allclose(found.rotation_deg[axis], -degrees, atol=0.1)
        assert found.score_corrected > found.score
        assert found.disagreement_corrected < found.disagreement


def test_an_empty_scan_is_refused():
    left = np.zeros((20, 40, 3), np.uint8)
    with pytest.raises(ValueError, match=r"points: expected a non-empty \(N, 3\) or \(N, 4\)"):
        check_calibration(left, left, np.zeros((0, 4)), frames()[0][3])
