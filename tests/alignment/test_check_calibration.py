"""The calibration check (lsn.alignment, issues 31 and 38): its two terms against brute force,
and on the real KITTI frames (not those its tolerances were chosen on, kitti_raw_train): the
true extrinsic passes, and says its correction is not one to apply; a yaw of 0.5 and 1 deg and a
pitch of 0.5 deg added are found and undone within 0.1 deg; 4 deg of yaw, beyond the first
stage of the search, is found within 0.3 deg, and a search too narrow for it says it reached
its bound; a shuffled scan gives the same verdicts and corrections."""

from dataclasses import replace

import cv2
import numpy as np
import pytest

from lsn.alignment import check_calibration
from lsn.alignment.check import correction
from lsn.alignment.edges import (DECAY, LEAST_JUMP, NEIGHBOUR_REACH, REACH, ROW_WEIGHT,
                                 edge_map, scan_discontinuities)
from lsn.data.calibration import read_calibration
from lsn.errors import InputError
from lsn.io import read_points
from shared_data import require_shared_data


def test_scan_discontinuities_against_brute_force():
    rng = np.random.default_rng(0)
    focal = 700.0
    reach = focal * np.radians(NEIGHBOUR_REACH)
    # sparse enough that no point has more than a few others within reach
    cols, rows = rng.uniform(0, 400, 60), rng.uniform(0, 100, 60)
    ranges = rng.uniform(1, 30, 60)
    got = scan_discontinuities(cols, rows, ranges, focal)
    for i in range(60):
        jump = 0.0
        for side in (-1, 1):
            beside = [j for j in range(60) if np.sign(cols[j] - cols[i]) == side
                      and np.hypot(cols[j] - cols[i], ROW_WEIGHT * (rows[j] - rows[i])) <= reach]
            if beside:
                nearest = min(beside, key=lambda j: np.hypot(cols[j] - cols[i],
                                                             ROW_WEIGHT * (rows[j] - rows[i])))
                jump = max(jump, ranges[nearest] - ranges[i])
        assert got[i] == pytest.approx(np.sqrt(jump) if jump >= LEAST_JUMP else 0.0)
    assert (got > 0).sum() >= 5  # the test sees jumps at all


def test_scan_discontinuities_do_not_depend_on_the_points_order():
    """A scan line with a near object in front of a wall: the object's two ends are the edge
    points, in whatever order the points come."""
    cols = np.tile(np.arange(50.0), 2)
    rows = np.repeat([50.0, 60.0], 50)                     # two scan lines 10 px apart
    ranges = 30.0 + 0.01 * cols                            # a wall
    ranges[20:30] = 10.0                                   # the object, on the first line
    got = scan_discontinuities(cols, rows, ranges, 700.0)
    assert np.flatnonzero(got).tolist() == [20, 29]        # not the second line's points
    assert got[20] == pytest.approx(np.sqrt(ranges[19] - 10.0))
    order = np.random.default_rng(1).permutation(100)
    np.testing.assert_array_equal(scan_discontinuities(cols[order], rows[order], ranges[order],
                                                       700.0), got[order])


def test_edge_map_spreads_an_edge_with_its_decay():
    grey = np.zeros((21, 21), np.float32)
    grey[:, 11:] = 100.0  # one vertical edge between columns 10 and 11
    edges = edge_map(grey)
    assert edges[10, 10] == pytest.approx(1.0) and edges[10, 11] == pytest.approx(1.0)
    for distance in range(1, REACH + 1):  # beyond the two edge columns, decaying
        assert edges[10, 10 - distance] == pytest.approx(DECAY ** distance, rel=1e-5)
    assert edges[10, 10 - REACH - 1] == 0


def load(index):
    """(left, right, points, calibration) of KITTI object frame 00000{index}."""
    shared = require_shared_data("kitti_object")
    base = shared / "kitti_object" / "training"
    name = f"00000{index}"
    left, right = (cv2.imread(str(base / side / f"{name}.png"))[..., ::-1].copy()
                   for side in ("image_2", "image_3"))
    return (left, right, read_points(base / "velodyne" / f"{name}.bin"),
            read_calibration(base / "calib" / f"{name}.txt"))


def rotated(calibration, axis, degrees):
    """``calibration`` with ``degrees`` about the camera's ``axis`` (0 x, 1 y, 2 z) added."""
    rotation = np.zeros(3)
    rotation[axis] = degrees
    return replace(calibration, T_velo_to_cam=correction(rotation, np.zeros(3))
                   @ calibration.T_velo_to_cam)


@pytest.fixture(scope="module")
def frame0():
    return load(0)


@pytest.fixture(scope="module")
def truth0(frame0):
    return check_calibration(*frame0)


@pytest.mark.parametrize("index", [0, 1])
def test_the_check_finds_a_known_rotation_and_passes_the_truth(index, frame0, truth0):
    left, right, points, calib = frame0 if index == 0 else load(index)
    truth = truth0 if index == 0 else check_calibration(left, right, points, calib)
    assert truth.verdict == "ok" and truth.explained, truth
    assert truth.points > 15000 and truth.disagreement < 0.15
    for axis, degrees in ((1, 0.5), (1, 1.0), (0, 0.5)):  # yaw, yaw, pitch
        found = check_calibration(left, right, points, rotated(calib, axis, degrees))
        assert found.verdict == "off" and found.explained, found
        np.testing.assert_allclose(found.rotation_deg[axis], -degrees, atol=0.1)
        assert found.score_corrected > found.score
        assert found.disagreement_corrected < found.disagreement
        assert found.at_bound == ()


def test_the_output_names_its_axes_and_calls_an_ok_correction_none_to_apply(truth0):
    """Issue 38: with the true calibration the check found a small correction and printed it
    as the best one, with no axes named."""
    text = str(truth0)
    assert text.startswith("ok: best correction rotation")
    assert "within what one frame can tell" in text and "not one to apply" in text
    assert "x (right), y (down), z (forward) axes of the camera T_velo_to_cam maps into" in text
    assert truth0.to_json()["axes"].startswith("rotation vector about and translation along")


def test_four_degrees_of_yaw_are_found_beyond_the_first_stage(frame0):
    """Issue 38: the search stopped at 2 deg (and 0.2 m) without a word; measured before the
    change: yaw -2.00 deg, translation (-0.200, +0.006, +0.200) m, verdict "off"."""
    left, right, points, calib = frame0
    found = check_calibration(left, right, points, rotated(calib, 1, 4.0))
    assert found.verdict == "off" and found.explained, found
    np.testing.assert_allclose(found.rotation_deg[1], -4.0, atol=0.3)
    assert found.search == (5.0, 0.5) and found.at_bound == ()
    assert found.disagreement_corrected < 0.1 < 0.3 < found.disagreement
    left_over = found.corrected.T_velo_to_cam[:3, :3] @ calib.T_velo_to_cam[:3, :3].T
    assert np.degrees(np.linalg.norm(cv2.Rodrigues(left_over)[0])) < 0.3


def test_a_search_too_narrow_for_the_error_says_so(frame0):
    left, right, points, calib = frame0
    found = check_calibration(left, right, points, rotated(calib, 1, 4.0), search=[(1.0, 0.1)])
    assert found.verdict == "off" and not found.explained, found
    assert "rotation about y" in found.at_bound and found.search == (1.0, 0.1)
    assert -1.0 <= found.rotation_deg[1] <= -0.9
    text = str(found)
    assert text.startswith("off, and the correction found does not explain it")
    assert "the search reached its bound (+-1 deg, +-0.1 m) in rotation about y" in text


def test_a_shuffled_scan_gives_the_same_verdicts_and_corrections(frame0, truth0):
    """Issue 38: the edge term took the points' order for the sweep's. Measured before the
    change on this frame: the true calibration's correction was (+0.00, +0.00, -0.06) deg in
    scan order, (+0.00, -0.25, -0.12) deg shuffled."""
    left, right, points, calib = frame0
    shuffled = points[np.random.default_rng(0).permutation(len(points))]
    for calibration, ordered in ((calib, truth0), (rotated(calib, 1, 1.0), None)):
        ordered = ordered or check_calibration(left, right, points, calibration)
        found = check_calibration(left, right, shuffled, calibration)
        assert found.verdict == ordered.verdict
        np.testing.assert_allclose(found.rotation_deg, ordered.rotation_deg, atol=0.1)


def test_bad_inputs_are_refused(frame0):
    left = np.zeros((20, 40, 3), np.uint8)
    calib = frame0[3]
    with pytest.raises(InputError, match=r"points: expected a non-empty \(N, 3\) or \(N, 4\)"):
        check_calibration(left, left, np.zeros((0, 4)), calib)
    for search in ((2.0, 0.2), [(2.0, 0.2), (1.0, 0.5)], [(0.0, 0.1)], []):
        with pytest.raises(InputError, match=r"search: expected stages of \(deg, m\) bounds"):
            check_calibration(left, left, np.ones((5, 4)), calib, search=search)
