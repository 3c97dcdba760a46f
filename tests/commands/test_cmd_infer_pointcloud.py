"""``lsn infer --pointcloud`` on a real KITTI frame: the PLY projected back with the
calibration is the written disparity PNG, and its depths agree with the Lidar."""

import numpy as np
import pytest
import torch
from shared_data import DATA, needs_shared_data

from lsn.data.calibration import read_calibration
from lsn.data.geometry import project_to_depth
from lsn.io import read_disparity_png, read_image, read_points, read_raw_image, to_uint8
from lsn.pointcloud import camera_points_to_disparity, read_ply

MAX_DEPTH = 80.0


@pytest.mark.slow
@needs_shared_data("kitti_object/training")
def test_pointcloud_round_trip_on_a_kitti_frame(measured, run_lsn, tmp_path):
    base = DATA / "kitti_object" / "training"
    left, right = base / "image_2" / "000000.png", base / "image_3" / "000000.png"
    scan, calib = base / "velodyne" / "000000.bin", base / "calib" / "000000.txt"
    code, out, err = run_lsn("infer", left, right, "--lidar", scan, "--calib", calib,
                             "--pointcloud", "--scale", "0.25", "--checkpoint", "default",
                             "--threads", "1", "--out", tmp_path)
    assert code == 0, err
    assert "pointcloud/000000.ply" in out
    cloud = read_ply(tmp_path / "pointcloud" / "000000.ply")
    points, colors, confidence = cloud["points"], cloud["colors"], cloud["confidence"]
    assert points.dtype == np.float32 and colors.dtype == np.uint8
    written = read_disparity_png(tmp_path / "disparity" / "000000.png")
    height, width = written.shape

    # projected back with the calibration's own f, cx, cy (the left camera's frame)
    calibration = read_calibration(calib)
    f, baseline, doffs = calibration.focal, calibration.baseline, calibration.doffs
    cx, cy = calibration.P_left[0, 2], calibration.P_left[1, 2]
    back = camera_points_to_disparity(points, f, baseline, cx, cy, (height, width), doffs)
    there = back > 0
    assert there.sum() == len(points)                 # each point on a pixel of its own
    error = np.abs(back[there] - written[there])
    print(f"round trip: {len(points)} points, max |D_ply - D_png| = {error.max():.3g} px")
    assert error.max() <= 1 / 512 + 1e-4              # the PNG's rounding, plus float32's
    # every pixel with a value within --max-depth has its point; the rest none
    near = (written > 0) & (f * baseline / np.where(written > 0, written, 1) < MAX_DEPTH - 0.5)
    assert there[near].all()
    assert there.mean() > 0.8 and (points[:, 2] <= MAX_DEPTH).all()

    # colours are the left image's, confidences the confidence PNG's, at each point's pixel
    u = np.floor(f * points[:, 0] / points[:, 2] + cx + 0.5).astype(int)
    v = np.floor(f * points[:, 1] / points[:, 2] + cy + 0.5).astype(int)
    assert np.array_equal(colors, to_uint8(read_image(left))[v, u])
    png = read_raw_image(tmp_path / "confidence" / "000000.png")
    assert np.abs(confidence * 65535 - png[v, u]).max() <= 0.5 + 1e-3

    # metric and in the camera's frame: depths agree with the Lidar's at its pixels
    lidar = project_to_depth(torch.from_numpy(read_points(scan)),
                             calibration.lidar_projection("left"), height, width).numpy()
    depth = np.zeros((height, width))
    depth[v, u] = points[:, 2]
    both = (lidar > 0) & (depth > 0) & (lidar < 40)
    assert both.sum() > 5000
    assert np.median(np.abs(depth[both] - lidar[both]) / lidar[both]) < 0.05
