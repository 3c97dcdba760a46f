"""``lsn infer --bag``: a ROS bag with two image topics and a PointCloud2 topic gives the
outputs of the same data given as files (issue 31), and a stopped run resumes."""

import cv2
import numpy as np

from conftest import SCALE
from lsn.io import read_disparity_png
from ros_bags import cloud_msg, compressed_msg, image_msg, write_bag


def test_infer_a_bag_as_the_files(shared, run_lsn, model_args, tmp_path):
    root = shared / "kitti_raw" / "2011_09_26"
    drive = root / "2011_09_26_drive_sample_sync"
    left_png, right_png = (drive / f"image_0{i}" / "data" / "0000000001.png" for i in (2, 3))
    scan = drive / "velodyne_points" / "data" / "0000000001.bin"
    left = cv2.imread(str(left_png))[..., ::-1].copy()
    right = cv2.imread(str(right_png))[..., ::-1].copy()
    points = np.fromfile(scan, np.float32).reshape(-1, 4)
    messages = []
    for stamp in (10.0, 10.1):
        messages += [
            ("/stereo/left/image_rect_color", "sensor_msgs/msg/Image", stamp,
             lambda ts, s=stamp: image_msg(ts, s, left)),
            ("/stereo/right/image_rect_color/compressed", "sensor_msgs/msg/CompressedImage",
             stamp + 0.002, lambda ts, s=stamp + 0.002: compressed_msg(ts, s, right)),
            ("/velodyne_points", "sensor_msgs/msg/PointCloud2", stamp + 0.02,
             lambda ts, s=stamp + 0.02: cloud_msg(ts, s, points))]
    bag = write_bag(tmp_path / "drive", "ros2-mcap", messages)
    topics = ["--left", "/stereo/left/image_rect_color",
              "--right", "/stereo/right/image_rect_color/compressed",
              "--lidar", "/velodyne_points"]
    common = ["--calib", root, "--scale", SCALE, *model_args]
    code, out, err = run_lsn("infer", "--bag", bag, *topics, "--out", tmp_path / "bag", *common)
    assert code == 0, err
    assert "2 left, 2 right images, 2 scans; dropped 0 left images" in out
    code, out_files, err = run_lsn("infer", left_png, right_png, "--lidar", scan,
                                   "--out", tmp_path / "files", *common)
    assert code == 0, err
    want = read_disparity_png(tmp_path / "files" / "disparity" / "0000000001.png")
    for name in ("10000000000", "10100000000"):  # named by the left stamp, ns
        got = read_disparity_png(tmp_path / "bag" / "disparity" / f"{name}.png")
        np.testing.assert_array_equal(got, want)  # the same pixels, the same scan
        assert (tmp_path / "bag" / "depth" / f"{name}.png").is_file()
    # run again: every frame is done, nothing is redone
    code, out, err = run_lsn("infer", "--bag", bag, *topics, "--out", tmp_path / "bag", *common)
    assert code == 0, err
    assert "2 of 2 frames already have all their outputs" in out


def test_bag_options_are_checked(run_lsn, model_args, tmp_path):
    code, _, err = run_lsn("infer", "--left", "/a", "--right", "/b", *model_args)
    assert code != 0 and "--left, --right: topics of a recording, only with --bag" in err
    code, _, err = run_lsn("infer", "--bag", tmp_path, "--left", "/a", *model_args)
    assert code != 0 and "--bag: needs --left TOPIC and --right TOPIC" in err
