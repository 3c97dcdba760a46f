"""The calibration check over a recording (lsn.alignment.recording, issue 38) and
``lsn check-calibration`` (one frame, ``--folder``, ``--bag``), on real KITTI frames: several
frames together find a lateral offset that the frames one by one trade for a yaw, with an
interval around it; a Lidar a frame late is told from a wrong extrinsic, a folder with its own
scans is not; 4 deg of yaw is found from the command line."""

import json
import os
from dataclasses import replace

import cv2
import numpy as np
import pytest

from lsn.alignment import RecordedFrame, check_recording
from lsn.alignment.check import correction
from lsn.cli import main
from lsn.data.calibration import pinhole_calibration, read_calibration, write_calibration
from lsn.errors import InputError
from lsn.io import read_image, read_points
from shared_data import require_shared_data

DRIVE = ("kitti_raw_train", "2011_09_26", "2011_09_26_drive_0009_sync")


def drive():
    """(the drive's folder, its frames' names, the day's calibration)."""
    root = require_shared_data(DRIVE[0]).joinpath(*DRIVE)
    names = sorted(p.stem for p in (root / "image_02" / "data").glob("*.png"))
    return root, names, read_calibration(root.parent)


def moved(calibration, rotation=(0, 0, 0), translation=(0, 0, 0)):
    """``calibration`` with the correction (deg, m) added."""
    return replace(calibration, T_velo_to_cam=correction(rotation, translation)
                   @ calibration.T_velo_to_cam)


def lsn(capsys, *argv):
    """``lsn ARGV`` in-process: (exit code, stdout, stderr)."""
    capsys.readouterr()
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.slow
def test_several_frames_find_a_lateral_offset_that_one_frame_takes_for_a_yaw():
    root, names, calib = drive()
    wrong = moved(calib, translation=(0.10, 0, 0))
    frames = [RecordedFrame(*(read_image(root / side / "data" / f"{names[i]}.png")
                              for side in ("image_02", "image_03")),
                            read_points(root / "velodyne_points" / "data" / f"{names[i]}.bin"),
                            wrong, name=names[i]) for i in (2, 7, 12, 17, 22)]
    found = check_recording(frames, offsets=())
    assert found.verdict == "off", found
    assert found.translation_m[0] == pytest.approx(-0.10, abs=0.03)
    low, high = found.translation_interval_m[0]
    assert low <= -0.10 <= high < 0                     # sure of it, and of its size
    assert high - low < 0.15
    # the frames one by one: most miss the offset (a yaw takes its place)
    assert np.median(np.abs(found.per_frame[:, 3] + 0.10)) > 0.03
    assert found.per_frame.shape == (5, 6) and found.offsets[0].offset == 0
    assert "95% intervals: rotation about x" in str(found)


def stereo_folder(tmp, root, names):
    """A StereoFolder of frames 1-8 of the drive (links to the shared files) with the day's
    calibration as its calib.txt."""
    for folder in ("left", "right", "points"):
        (tmp / folder).mkdir(parents=True)
    for name in names[1:9]:
        os.symlink(root / "image_02" / "data" / f"{name}.png", tmp / "left" / f"{name}.png")
        os.symlink(root / "image_03" / "data" / f"{name}.png", tmp / "right" / f"{name}.png")
        os.symlink(root / "velodyne_points" / "data" / f"{name}.bin",
                   tmp / "points" / f"{name}.bin")
    write_calibration(tmp / "calib.txt", read_calibration(root.parent))
    return tmp


@pytest.mark.slow
def test_a_folder_with_its_own_scans_is_not_a_timing_error(tmp_path, capsys):
    root, names, _ = drive()
    folder = stereo_folder(tmp_path / "rec", root, names)
    code, out, err = lsn(capsys, "check-calibration", "--folder", folder, "--frames", 3,
                         "--json", tmp_path / "check.json")
    assert code == 0, err
    found = json.loads((tmp_path / "check.json").read_text())
    assert "checking 3 of 8 frames" in out and "over 3 frames" in out
    assert found["verdict"] in ("ok", "unsure") and found["timing"] == 0, out
    own, before, after = found["offsets"]
    assert (own["offset"], before["offset"], after["offset"]) == (0, -1, 1)
    assert own["score_corrected"] > max(before["score_corrected"], after["score_corrected"]) + 0.05
    assert before["seconds"] is None                    # a folder has no time stamps
    assert set(found["frames"]) <= set(names[1:9])
    assert np.asarray(found["T_velo_to_cam_corrected"]).shape == (4, 4)


@pytest.mark.slow
def test_a_lidar_a_frame_late_is_told_from_a_wrong_extrinsic(tmp_path, capsys):
    """Issue 38: a Lidar that lags the cameras looks like a rotation. A bag whose every scan
    is 0.2 s older than its images (two frames of the raw drive), stamped 20 ms after them:
    the scan after each pair's own explains the images better than any correction."""
    from ros_bags import cloud_msg, compressed_msg, write_bag

    root, names, _ = drive()
    messages = []
    for i in range(1, 6):
        stamp = 10.0 + 0.2 * i
        left, right = (cv2.imread(str(root / side / "data" / f"{names[i]}.png"))[..., ::-1]
                       .copy() for side in ("image_02", "image_03"))
        points = np.fromfile(root / "velodyne_points" / "data" / f"{names[i - 1]}.bin",
                             np.float32).reshape(-1, 4)
        messages += [
            ("/left", "sensor_msgs/msg/CompressedImage", stamp,
             lambda ts, s=stamp, x=left: compressed_msg(ts, s, x)),
            ("/right", "sensor_msgs/msg/CompressedImage", stamp,
             lambda ts, s=stamp, x=right: compressed_msg(ts, s, x)),
            ("/points", "sensor_msgs/msg/PointCloud2", stamp + 0.02,
             lambda ts, s=stamp + 0.02, x=points: cloud_msg(ts, s, x))]
    bag = write_bag(tmp_path / "late.bag", "ros1", messages)
    code, out, err = lsn(capsys, "check-calibration", "--bag", bag, "--left", "/left",
                         "--right", "/right", "--lidar", "/points", "--calib", root.parent,
                         "--frames", 3, "--json", tmp_path / "check.json")
    assert code == 0, err
    found = json.loads((tmp_path / "check.json").read_text())
    assert found["verdict"] == "timing" and found["timing"] == 1, out
    own, _, after = found["offsets"]
    assert after["seconds"] == pytest.approx(0.2)
    assert after["score"] > own["score_corrected"] + 0.05
    assert "the scan after their own (+0.200 s): the Lidar is out of step" in out


def test_the_command_finds_four_degrees_of_yaw(tmp_path, capsys):
    """Issue 38's measure: KITTI 000000 with 4 deg of yaw added. Before the change the
    command printed a correction of -2.00 deg, the search's bound, as the one to apply."""
    base = require_shared_data("kitti_object") / "kitti_object" / "training"
    wrong = moved(read_calibration(base / "calib" / "000000.txt"), rotation=(0, 4.0, 0))
    write_calibration(tmp_path / "calib.txt", wrong)
    code, out, err = lsn(capsys, "check-calibration", "--left", base / "image_2" / "000000.png",
                         "--right", base / "image_3" / "000000.png", "--lidar",
                         base / "velodyne" / "000000.bin", "--calib", tmp_path / "calib.txt",
                         "--json", tmp_path / "check.json")
    assert code == 0, err
    assert out.startswith("off: best correction rotation") and "apply it as" in out
    found = json.loads((tmp_path / "check.json").read_text())
    assert found["rotation_deg"][1] == pytest.approx(-4.0, abs=0.3)
    assert found["explained"] and found["at_bound"] == []


def test_bad_recordings_are_refused(tmp_path, capsys):
    calib = pinhole_calibration(700.0, 0.5, (320.0, 240.0))
    frame = RecordedFrame(np.zeros((48, 64, 3), np.uint8), np.zeros((48, 64, 3), np.uint8),
                          np.ones((10, 3)), calib)
    with pytest.raises(InputError, match="frames: expected at least 2 frames of a recording, "
                                         "got 1"):
        check_recording([frame])
    with pytest.raises(InputError, match=r"offsets: expected some of \(-1, 1\) \(frames\), got "
                                         r"\(2,\)"):
        check_recording([frame, frame], offsets=(2,))
    code, _, err = lsn(capsys, "check-calibration", "--folder", tmp_path, "--frames", 1)
    assert code == 2 and "--frames: expected at least 2 frames, got 1" in err
    code, _, err = lsn(capsys, "check-calibration", "--folder", tmp_path, "--left", "l.png")
    assert code == 2 and "--folder: give either a folder or --left" in err
    code, _, err = lsn(capsys, "check-calibration", "--left", "l.png", "--calib", "c.txt")
    assert code == 2 and "--right: needed for one frame" in err
    code, _, err = lsn(capsys, "check-calibration", "--left", "l.png", "--frames", 3)
    assert code == 2 and "--frames: only with --folder or --bag" in err
