import numpy as np
import pytest
import torch

from lsn.data.calibration import (Calibration, parse_calibration_text, pinhole_calibration,
                                  read_calibration, read_kitti_object_calibration,
                                  read_kitti_odometry_calibration, read_kitti_raw_calibration,
                                  write_calibration)
from lsn.data.geometry import lidar_disparity_maps
from lsn.io import read_points
from shared_data import DATA, needs_shared_data

needs_data = needs_shared_data()

P0 = [[718.856, 0, 607.1928, 0], [0, 718.856, 185.2157, 0], [0, 0, 1, 0]]
P1 = [[718.856, 0, 607.1928, -386.1448], [0, 718.856, 185.2157, 0], [0, 0, 1, 0]]
P2 = [[718.856, 0, 607.1928, 45.38225], [0, 718.856, 185.2157, -0.1130887], [0, 0, 1, 0.003779761]]
P3 = [[718.856, 0, 607.1928, -337.2877], [0, 718.856, 185.2157, 2.369057],
      [0, 0, 1, 0.004915215]]
TR = [[0.0004276802, -0.9999672, -0.008084491, -0.01198459],
      [-0.007210626, 0.008081198, -0.9999413, -0.05403984],
      [0.9999738, 0.0004859485, -0.007206933, -0.2921968]]


def _line(key, matrix):
    return f"{key}: " + " ".join(f"{v:.12e}" for v in np.ravel(matrix)) + "\n"


def write_odometry_calib(path):
    path.write_text(_line("P0", P0) + _line("P1", P1) + _line("P2", P2) + _line("P3", P3)
                    + _line("Tr", TR))
    return path


def test_calibration_focal_baseline_doffs():
    calib = Calibration(P_left=P2, P_right=P3, T_velo_to_cam=TR)
    assert calib.focal == 718.856
    assert calib.baseline == pytest.approx((45.38225 + 337.2877) / 718.856)
    assert calib.doffs == 0.0
    assert calib.T_velo_to_cam.shape == (4, 4) and calib.T_velo_to_cam[3].tolist() == [0, 0, 0, 1]
    np.testing.assert_allclose(calib.lidar_projection("right"),
                               np.array(P3) @ np.vstack([TR, [0, 0, 0, 1]]))


def test_calibration_rejects_bad_matrices():
    with pytest.raises(ValueError, match=r"P_left: expected a 3 x 4 matrix, got shape \(3, 3\)"):
        Calibration(P_left=np.eye(3), P_right=P3)
    with pytest.raises(ValueError, match="are P_left and P_right swapped"):
        Calibration(P_left=P3, P_right=P2)
    with pytest.raises(ValueError, match="view: expected 'left' or 'right'"):
        Calibration(P_left=P2, P_right=P3).projection("middle")


def test_odometry_reader(tmp_path):
    calib = read_kitti_odometry_calibration(write_odometry_calib(tmp_path / "calib.txt"))
    np.testing.assert_array_equal(calib.P_left, P2)
    np.testing.assert_array_equal(calib.R_rect, np.eye(3))
    np.testing.assert_array_equal(calib.T_velo_to_cam[:3], TR)
    grey = read_kitti_odometry_calibration(tmp_path / "calib.txt", cameras=(0, 1))
    assert grey.baseline == pytest.approx(386.1448 / 718.856)
    assert read_calibration(tmp_path / "calib.txt").baseline == calib.baseline


def test_write_then_read_is_exact(tmp_path):
    calib = Calibration(P_left=P2, P_right=P3, R_rect=np.eye(3) * 0.5 + 0.5 / 3,
                        T_velo_to_cam=TR, image_size=(376, 1241))
    write_calibration(tmp_path / "rig.txt", calib)
    again = read_calibration(tmp_path / "rig.txt")
    for name in ("P_left", "P_right", "R_rect", "T_velo_to_cam"):
        np.testing.assert_array_equal(getattr(again, name), getattr(calib, name))
    assert again.image_size == (376, 1241)
    assert [p.name for p in tmp_path.iterdir()] == ["rig.txt"]  # no temporary left behind


def test_reader_errors_name_the_problem(tmp_path):
    bad = tmp_path / "bad.txt"
    bad.write_text("P2: 1 2 3\nR0_rect: 1 0 0 0 1 0 0 0 1\n")
    with pytest.raises(ValueError, match=r"'P2' expected 12 numbers \(3 x 4\), got 3"):
        read_kitti_object_calibration(bad)
    bad.write_text("K: 1 2 3\n")
    with pytest.raises(ValueError, match="unknown format, found keys"):
        read_calibration(bad)
    bad.write_text(_line("P2", P2) + _line("P3", P3))
    with pytest.raises(ValueError, match="cameras: expected two different KITTI camera ids"):
        read_kitti_object_calibration(bad, cameras=(2, 2))
    with pytest.raises(FileNotFoundError, match="does not exist"):
        read_kitti_raw_calibration(tmp_path / "missing")


def test_parse_skips_non_numeric_lines(tmp_path):
    path = tmp_path / "calib_velo_to_cam.txt"
    path.write_text("calib_time: 15-Mar-2012 11:37:16\nR: 1 0 0 0 1 0 0 0 1\n\nT: 1 2 3\n")
    assert sorted(parse_calibration_text(path)) == ["R", "T"]


@needs_data
def test_raw_and_object_calibrations_of_one_frame_agree():
    raw = read_kitti_raw_calibration(DATA / "kitti_raw/2011_09_26")
    obj = read_kitti_object_calibration(DATA / "kitti_object/training/calib/000001.txt")
    for name in ("P_left", "P_right", "R_rect", "T_velo_to_cam"):
        np.testing.assert_allclose(getattr(raw, name), getattr(obj, name), rtol=1e-9, atol=1e-12)
    assert raw.image_size == (375, 1242) and obj.image_size is None
    assert raw.focal == 721.5377
    assert raw.baseline == pytest.approx(0.5327, abs=1e-4)
    # The same scan projected with either calibration gives the same Lidar maps.
    scan = DATA / "kitti_raw/2011_09_26/2011_09_26_drive_sample_sync/velodyne_points/data"
    points = torch.from_numpy(read_points(scan / "0000000001.bin"))
    for a, b in zip(lidar_disparity_maps(points, raw, 375, 1242),
                    lidar_disparity_maps(points, obj, 375, 1242)):
        torch.testing.assert_close(a, b)
        assert 17_000 < int((a > 0).sum()) < 20_000


@needs_data
def test_read_calibration_detects_the_raw_and_object_formats():
    folder = read_calibration(DATA / "kitti_raw/2011_09_26")
    file = read_calibration(DATA / "kitti_raw/2011_09_26/calib_cam_to_cam.txt")
    obj = read_calibration(DATA / "kitti_object/training/calib/000000.txt")
    np.testing.assert_array_equal(folder.T_velo_to_cam, file.T_velo_to_cam)
    np.testing.assert_allclose(folder.P_right, obj.P_right)


def test_pinhole_calibration():
    calib = pinhole_calibration(700.0, 0.2, (320.5, 240.0), doffs=12.0, image_size=(480, 640))
    assert (calib.focal, calib.baseline, calib.doffs) == (700.0, pytest.approx(0.2), 12.0)
    assert calib.P_left[0, 2] == 320.5 and calib.P_left[1, 2] == 240.0
    assert calib.image_size == (480, 640) and np.array_equal(calib.T_velo_to_cam, np.eye(4))
