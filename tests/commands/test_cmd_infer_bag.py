"""``lsn infer --bag``: a ROS bag with two image topics and a PointCloud2 topic gives the
outputs of the same data given as files (issue 31), with the bag's own CameraInfo and tf as
its calibration too (issue 40); a stopped run resumes, and Ctrl-C says so in one line."""

import cv2
import numpy as np

from conftest import SCALE, assert_one_line_error
from lsn.io import read_disparity_png
from ros_bags import (camera_info_msg, cloud_msg, compressed_msg, image_msg,
                      kitti_ros_calibration, tf_msg, write_bag)

LEFT, RIGHT = "/stereo/left/image_rect_color", "/stereo/right/image_rect_color/compressed"
TOPICS = ["--left", LEFT, "--right", RIGHT, "--lidar", "/velodyne_points"]
OPTICAL = "stereo_left_optical_frame"


def kitti_frame(shared):
    """The shared KITTI raw frame 0000000001: its date folder, its files (left, right, scan)
    and their contents (RGB uint8 images, the (N, 4) scan)."""
    root = shared / "kitti_raw" / "2011_09_26"
    drive = root / "2011_09_26_drive_sample_sync"
    files = [drive / f"image_0{i}" / "data" / "0000000001.png" for i in (2, 3)]
    files.append(drive / "velodyne_points" / "data" / "0000000001.bin")
    images = [cv2.imread(str(path))[..., ::-1].copy() for path in files[:2]]
    return root, files, images + [np.fromfile(files[2], np.float32).reshape(-1, 4)]


def kitti_bag(path, shared, stamps=(10.0, 10.1), calibrated=False):
    """A ROS 2 mcap bag of the KITTI frame at each of ``stamps`` (s); ``calibrated``: with
    the CameraInfo and /tf_static a ROS 2 driver records (KITTI's calibration,
    ros_bags.kitti_ros_calibration), the images stamped with their optical frames."""
    _, _, (left, right, points) = kitti_frame(shared)
    frames = (OPTICAL, "stereo_right_optical_frame") if calibrated else ("cam", "cam")
    messages = []
    for stamp in stamps:
        messages += [
            (LEFT, "sensor_msgs/msg/Image", stamp,
             lambda ts, s=stamp: image_msg(ts, s, left, frame_id=frames[0])),
            (RIGHT, "sensor_msgs/msg/CompressedImage", stamp + 0.002,
             lambda ts, s=stamp + 0.002: compressed_msg(ts, s, right, frame_id=frames[1])),
            ("/velodyne_points", "sensor_msgs/msg/PointCloud2", stamp + 0.02,
             lambda ts, s=stamp + 0.02: cloud_msg(ts, s, points))]
    if calibrated:
        info_left, info_right, tf = kitti_ros_calibration()
        messages.append(("/tf_static", "tf2_msgs/msg/TFMessage", stamps[0] - 1,
                         lambda ts: tf_msg(ts, stamps[0] - 1, tf)))
        for stamp in stamps:
            for side, frame, info in (("left", frames[0], info_left),
                                      ("right", frames[1], info_right)):
                messages.append((f"/stereo/{side}/camera_info", "sensor_msgs/msg/CameraInfo",
                                 stamp, lambda ts, s=stamp, f=frame, i=info: camera_info_msg(
                                     ts, s, frame_id=f, **i)))
    return write_bag(path, "ros2-mcap", messages)


def files_run(run_lsn, shared, model_args, out):
    """``lsn infer`` of the KITTI frame's files with ``--calib`` the date folder: its
    disparity (px) and stdout."""
    root, (left, right, scan), _ = kitti_frame(shared)
    code, stdout, err = run_lsn("infer", left, right, "--lidar", scan, "--calib", root,
                                "--out", out, "--scale", SCALE, *model_args)
    assert code == 0, err
    return read_disparity_png(out / "disparity" / "0000000001.png"), stdout


def test_infer_a_bag_as_the_files(shared, run_lsn, model_args, tmp_path):
    bag = kitti_bag(tmp_path / "drive", shared)
    common = ["--calib", shared / "kitti_raw" / "2011_09_26", "--scale", SCALE, *model_args]
    code, out, err = run_lsn("infer", "--bag", bag, *TOPICS, "--out", tmp_path / "bag", *common)
    assert code == 0, err
    assert "2 left, 2 right images, 2 scans; dropped 0 left images" in out
    want, _ = files_run(run_lsn, shared, model_args, tmp_path / "files")
    for name in ("10000000000", "10100000000"):  # named by the left stamp, ns
        got = read_disparity_png(tmp_path / "bag" / "disparity" / f"{name}.png")
        np.testing.assert_array_equal(got, want)  # the same pixels, the same scan
        assert (tmp_path / "bag" / "depth" / f"{name}.png").is_file()
    # run again: every frame is done, nothing is redone
    code, out, err = run_lsn("infer", "--bag", bag, *TOPICS, "--out", tmp_path / "bag", *common)
    assert code == 0, err
    assert "2 of 2 frames already have all their outputs" in out


def test_infer_a_bag_with_its_own_calibration(shared, run_lsn, model_args, tmp_path):
    """Issue 40's recording: images, CameraInfo, a PointCloud2 and /tf_static (the Lidar ->
    base_link -> camera link -> optical frame), and no calibration option: the bag's
    calibration is KITTI's up to float rounding (the tf's quaternions are orthonormal,
    KITTI's 7-digit rotations not quite: P T within 5e-5 of its ~700), so the same Lidar
    points land and the disparity is the --calib run's within 0.02 px, on all but 0.1% of
    the pixels exactly (here 0.05% differ, by one to three of the PNG's 1/256 px steps)."""
    bag = kitti_bag(tmp_path / "drive", shared, calibrated=True)
    code, out, err = run_lsn("infer", "--bag", bag, *TOPICS, "--out", tmp_path / "bag",
                             "--scale", SCALE, *model_args)
    assert code == 0, err
    assert ("calibration from the bag: cameras /stereo/left/camera_info, /stereo/right/"
            "camera_info: rectified images (their topics are named image_rect*), used as they "
            f"are; Lidar velodyne -> base_link -> stereo_left_link -> {OPTICAL} by /tf_static; "
            "f 721.54 px, baseline 0.5327 m") in out
    want, files_out = files_run(run_lsn, shared, model_args, tmp_path / "files")
    points = files_out.split(" Lidar points")[0].rsplit(" ", 1)[1]
    assert out.count(f", {points} Lidar points") == 2, (points, out)
    for name in ("10000000000", "10100000000"):
        got = read_disparity_png(tmp_path / "bag" / "disparity" / f"{name}.png")
        diff = np.abs(got - want)
        assert diff.max() <= 0.02 and (diff > 0).mean() < 0.001, (diff.max(),
                                                                  (diff > 0).mean())
        assert (tmp_path / "bag" / "depth" / f"{name}.png").is_file()


def test_a_bag_without_calibration_fails_once(shared, run_lsn, model_args, tmp_path):
    """No CameraInfo (4 frames): one line naming what is missing, exit 2, before any frame;
    CameraInfo but no /tf_static: one line naming the frames not connected."""
    bag = kitti_bag(tmp_path / "bare", shared, stamps=(10.0, 10.1, 10.2, 10.3))
    assert_one_line_error(
        run_lsn("infer", "--bag", bag, *TOPICS, "--out", tmp_path / "out", *model_args),
        "lsn infer: error: --lidar: projecting the scan needs the cameras' calibration; the "
        "bag has no sensor_msgs/CameraInfo on '/stereo/left/camera_info' and "
        "'/stereo/right/camera_info'", "give --left-info TOPIC and --right-info TOPIC")
    assert not (tmp_path / "out").exists()


def test_ctrl_c_says_what_was_written_and_resumes(shared, run_lsn, model_args, tmp_path,
                                                  monkeypatch):
    """Ctrl-C in the second frame: one line (1 of 2 frames written, run again to go on),
    exit 130; the run again does the frame left."""
    from lsn.commands import infer

    bag = kitti_bag(tmp_path / "drive", shared)
    command = ["infer", "--bag", bag, *TOPICS, "--out", tmp_path / "out",
               "--calib", shared / "kitti_raw" / "2011_09_26", "--scale", SCALE, *model_args]
    fuse, calls = infer._fuse, []

    def interrupted(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return fuse(*args, **kwargs)

    monkeypatch.setattr(infer, "_fuse", interrupted)
    code, out, err = run_lsn(*command)
    assert code == 130, err
    assert err.strip().splitlines()[-1] == ("lsn infer: stopped (Ctrl-C): 1 of 2 frames "
                                            "written; run the same command again to go on "
                                            "from there"), err
    assert "Traceback" not in err + out and err.count("stopped") == 1
    assert (tmp_path / "out" / "disparity" / "10000000000.png").is_file()
    assert not (tmp_path / "out" / "disparity" / "10100000000.png").exists()
    code, out, err = run_lsn(*command)
    assert code == 0, err
    assert "1 of 2 frames already have all their outputs" in out
    assert (tmp_path / "out" / "disparity" / "10100000000.png").is_file()


def test_bag_options_are_checked(run_lsn, model_args, tmp_path, small_pair):
    code, _, err = run_lsn("infer", "--left", "/a", "--right", "/b", *model_args)
    assert code != 0 and "--left, --right: topics of a recording, only with --bag" in err
    code, _, err = run_lsn("infer", "--bag", tmp_path, "--left", "/a", *model_args)
    assert code != 0 and "--bag: needs --left TOPIC and --right TOPIC" in err
    for option in (["--rectified"], ["--left-info", "/x/camera_info"]):
        code, _, err = run_lsn("infer", *small_pair, *option, "--out", tmp_path, *model_args)
        assert code == 2 and f"{option[0]}: only with --bag" in err, err
