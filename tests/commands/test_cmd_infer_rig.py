"""``lsn infer --rig``: a rig described only by an OpenCV YAML and unrectified images gives
the outputs of the same data given as KITTI (issue 31), and its point cloud comes out in the
frame asked for."""

import cv2
import numpy as np

from kitti_rig import kitti_raw, unrectify
from lsn.io import read_disparity_png
from lsn.pointcloud import read_ply
from lsn.rig import Rig, write_rig

from conftest import SCALE


def test_infer_an_unrectified_rig_as_kitti(run_lsn, model_args, tmp_path):
    root, raw, kitti_rotations, kitti = kitti_raw()
    rig = Rig.from_opencv(**raw, rectification=kitti_rotations)
    write_rig(tmp_path / "rig.yaml", rig)
    drive = root / "2011_09_26_drive_sample_sync"
    names = [drive / f"image_0{i}" / "data" / "0000000001.png" for i in (2, 3)]
    for path, image in zip(("left.png", "right.png"),
                           unrectify(rig, *(cv2.imread(str(n)) for n in names))):
        cv2.imwrite(str(tmp_path / path), image)
    scan = drive / "velodyne_points" / "data" / "0000000001.bin"
    common = ["--lidar", scan, "--scale", SCALE, "--pointcloud", *model_args]
    code, out, err = run_lsn("infer", names[0], names[1], "--calib", root,
                             "--out", tmp_path / "kitti", *common)
    assert code == 0, err
    code, out_rig, err = run_lsn("infer", tmp_path / "left.png", tmp_path / "right.png",
                                 "--rig", tmp_path / "rig.yaml", "--out", tmp_path / "rig",
                                 "--points-frame", "lidar", *common)
    assert code == 0, err
    a = read_disparity_png(tmp_path / "kitti" / "disparity" / "left.png".replace(
        "left", "0000000001"))
    b = read_disparity_png(tmp_path / "rig" / "disparity" / "left.png")
    assert a.shape == b.shape == (375, 1242)
    inner = (slice(40, 335), slice(60, 1180))  # the resampled border aside
    close = np.abs(a[inner] - b[inner]) <= 1.0
    assert close.mean() > 0.97, close.mean()  # 0.986 here, median 0.04 px
    # the same Lidar points land in the image (a few at the resampled border aside)
    count = [int(text.split(" Lidar points")[0].rsplit(" ", 1)[1]) for text in (out, out_rig)]
    assert abs(count[0] - count[1]) < 0.02 * count[0], count
    # the rig's cloud in the Lidar frame: x forward (KITTI's Velodyne), where the scan is
    cloud = read_ply(tmp_path / "rig" / "pointcloud" / "left.ply")
    points = cloud[0] if isinstance(cloud, tuple) else cloud["points"]
    assert np.median(points[:, 0]) > 3 and abs(np.median(points[:, 2])) < 3
    velodyne = np.fromfile(scan, np.float32).reshape(-1, 4)[:, :3]
    assert np.median(velodyne[velodyne[:, 0] > 3, 2]) < 0  # a road below the sensor ...
    assert np.percentile(points[:, 2], 10) < -1.0          # ... in the cloud too


def test_infer_rig_options_are_checked(run_lsn, model_args, tmp_path, small_pair):
    code, _, err = run_lsn("infer", *small_pair, "--rig-right", small_pair[0], *model_args)
    assert code != 0 and "--rig-right: only with --rig" in err
    code, _, err = run_lsn("infer", *small_pair, "--points-frame", "lidar", "--focal", "500",
                           "--baseline", "0.5", "--pointcloud", "--out", tmp_path, *model_args)
    assert code != 0 and "--points-frame lidar: needs a calibration" in err
