"""A tour of the mistakes a new user makes (issue 43): each, through the door a user uses (the
CLI or the public API), gets one clear line naming the argument, what was expected and what
came. A new door gets the same battery: add its rows here."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import lsn
from lsn.cli import main
from pairs import shifted_pair

LEFT, RIGHT, TRUTH = shifted_pair(3, 32, 64)


def _cli(capsys, tmp_path, *argv):
    """``lsn infer`` on a small pair written to ``tmp_path`` with ``argv``; (code, stderr).
    An argument may be a function of ``tmp_path`` that writes a file and gives its path (see
    :func:`_file`); a first argument :class:`Pair` replaces the pair (files in ``tmp_path``)."""
    from lsn.io import write_image

    paths = [tmp_path / "left.png", tmp_path / "right.png"]
    for path, image in zip(paths, (LEFT, RIGHT)):
        write_image(path, image)
    if argv and isinstance(argv[0], Pair):
        paths = [arg(tmp_path) if callable(arg) else tmp_path / arg for arg in argv[0]]
        argv = argv[1:]
    argv = [arg(tmp_path) if callable(arg) else arg for arg in argv]
    capsys.readouterr()
    code = main(["infer", *map(str, paths), "--out", str(tmp_path / "out"), *map(str, argv)])
    return code, capsys.readouterr().err


class Pair(tuple):
    """The two images ``_cli`` gives ``lsn infer`` instead of its pair: names of files in
    ``tmp_path`` (it writes left.png and right.png) or :func:`_file`'s."""


def _file(name, write):
    """An argument of ``_cli``: ``write(path)`` run on ``tmp_path / name``, which it gives."""
    def made(tmp_path):
        path = tmp_path / name
        write(path)
        return path
    return made


def _image(path, image):
    from lsn.io import write_image

    path.parent.mkdir(parents=True, exist_ok=True)
    write_image(path, image)


def _text(name, text):
    return _file(name, lambda path: path.write_text(text))


def _calibration(cx=32.0, cy=16.0):
    """A rig for the 32 x 64 pair: f 50 px, B 0.2 m, principal point (cx, cy) px, its Lidar in
    the camera's frame."""
    from lsn.data import Calibration

    return Calibration(P_left=[[50.0, 0, cx, 0], [0, 50.0, cy, 0], [0, 0, 1, 0]],
                       P_right=[[50.0, 0, cx, -10.0], [0, 50.0, cy, 0], [0, 0, 1, 0]])


def _calib_file(name, **centre):
    from lsn.data.calibration import write_calibration

    return _file(name, lambda path: write_calibration(path, _calibration(**centre)))


#: points 10 m ahead, spread over the 32 x 64 images of _calibration
SCAN = np.array([[x, y, 10.0, 0.5] for x in np.linspace(-5, 5, 11) for y in np.linspace(-2, 2, 5)],
                np.float32)


def _scan(name, layout="<f4", columns=4, points=SCAN):
    return _file(name, lambda path: np.ascontiguousarray(points[:, :columns], layout).tofile(path))


def _ros_info(missing):
    """A ROS CameraInfo YAML of the 32 x 64 rig without the field ``missing``."""
    fields = {"image_width": "64", "image_height": "32",
              "camera_matrix": "{rows: 3, cols: 3, data: [50, 0, 32, 0, 50, 16, 0, 0, 1]}",
              "distortion_coefficients": "{rows: 1, cols: 5, data: [0, 0, 0, 0, 0]}",
              "rectification_matrix": "{rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}",
              "projection_matrix": "{rows: 3, cols: 4, data: [50, 0, 32, -10, 0, 50, 16, 0, 0, 0, "
                                   "1, 0]}"}
    return _text("camera.yaml", "".join(f"{k}: {v}\n" for k, v in fields.items() if k != missing))


KALIBR_WITHOUT_INTRINSICS = _text("camchain.yaml", "cam0:\n  camera_model: pinhole\n"
                                  "  resolution: [64, 32]\ncam1:\n  camera_model: pinhole\n"
                                  "  resolution: [64, 32]\n")


# mistake -> (the CLI's arguments to lsn infer, fragments of its one line on stderr)
CLI_MISTAKES = {
    "a device this machine lacks (mps)": (["--device", "mps"], ["--device", "'mps'",
                                                                 "cannot use it"]),
    "the meta device": (["--device", "meta"], ["--device", "'meta'", "holds data"]),
    "a device name torch does not know": (["--device", "gpu9"], ["--device", "'gpu9'"]),
    "a ROS CameraInfo without rectification_matrix": (
        ["--rig", _ros_info("rectification_matrix"), "--rig-right", _ros_info(
            "rectification_matrix")], ["rig: '", "camera.yaml' lacks rectification_matrix",
                                       "expected a ROS CameraInfo"]),
    "a ROS CameraInfo without image_width": (
        ["--rig", _ros_info("image_width"), "--rig-right", _ros_info("image_width")],
        ["camera.yaml' lacks image_width"]),
    "a Kalibr camchain without intrinsics": (
        ["--rig", KALIBR_WITHOUT_INTRINSICS], ["camchain.yaml' cam0 lacks intrinsics",
                                               "expected a Kalibr camchain camera"]),
    "a calibration of images twice the size": (
        ["--lidar", _scan("scan.bin"), "--calib", _calib_file("calib.txt", cx=61.0, cy=31.0)],
        ["calibration: made for images of about 62 x 122 (H x W)", "(61.0, 31.0) px",
         "got images of 32 x 64 (H x W)"]),
    "a principal point outside the image": (
        ["--lidar", _scan("scan.bin"), "--calib", _calib_file("calib.txt", cx=-3.0)],
        ["calibration: made for other images", "(-3.0, 16.0) px is outside these",
         "got images of 32 x 64 (H x W)"]),
    "a scan saved as float64": (
        ["--lidar", _scan("scan.bin", "<f8"), "--calib", _calib_file("calib.txt")],
        ["scan.bin': expected KITTI Velodyne float32 rows of 4", "float64 rows of 4"]),
    "a scan saved as x, y, z float32 rows": (
        ["--lidar", _scan("scan.bin", columns=3, points=SCAN[:52]), "--calib",
         _calib_file("calib.txt")], ["with a negative reflectance", "float32 rows of 3"]),
    "--color-max 0": (["--color-max", 0], ["--color-max: expected a positive finite disparity "
                                           "(px), got 0.0"]),
    "a folder as the left image": (
        [Pair([_file("shots", lambda path: path.mkdir()), "right.png"])],
        ["LEFT", "shots' is a folder, expected a file"]),
    "the same image as left and right": (
        [Pair(["left.png", "left.png"])],
        ["right: expected the right camera's image, got the same pixels as left"]),
    "an --out whose colour preview is the left image": (
        [Pair([_file("out/color/left.png", lambda path: _image(path, LEFT)), "right.png"])],
        ["--out", "expected a folder where no output is an input",
         "color/left.png is LEFT '", "writing it would destroy it"]),
    "an --out whose disparity is the input Lidar PNG": (
        ["--lidar", _file("out/disparity/left.png", lambda path: __import__("lsn.io").io
                          .write_disparity_png(path, TRUTH)), "--focal", 50, "--baseline", 0.2],
        ["got one whose disparity/left.png is --lidar '"]),
}


@pytest.mark.parametrize("mistake", list(CLI_MISTAKES))
def test_a_cli_mistake_gets_one_line_and_exit_2(mistake, capsys, tmp_path):
    argv, fragments = CLI_MISTAKES[mistake]
    code, err = _cli(capsys, tmp_path, *argv)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def test_more_threads_than_cores_are_capped_with_a_warning(capsys, tmp_path):
    import os

    cores = len(os.sched_getaffinity(0))
    before = torch.get_num_threads()
    try:
        code, err = _cli(capsys, tmp_path, "--threads", 1000, "--classical", "none",
                         "--max-disparity", 16)
        assert code == 0, err
        assert f"--threads 1000: this machine gives {cores} cores; using {cores}" in err
        assert torch.get_num_threads() == cores
    finally:
        torch.set_num_threads(before)


# mistake -> (a call of the public API, the error's type, fragments of its message)
API_MISTAKES = {
    "lsn.fuse with the same image twice": (
        lambda: lsn.fuse(LEFT, LEFT.copy(), progress=False), ValueError,
        ["right: expected the right camera's image, got the same pixels as left"]),
    "lsn.predict called like lsn.fuse (the pair first)": (
        lambda: lsn.predict(LEFT, RIGHT, TRUTH), TypeError,
        ["model: expected the network as predict's first argument", "uint8 array",
         "lsn.fuse(left, right, lidar)"]),
    "lsn.fuse on a device this machine lacks": (
        lambda: lsn.fuse(LEFT, RIGHT, device="mps", progress=False), ValueError,
        ["device: 'mps' asked for", "cannot use it"]),
    "lsn.check_calibration with something that is no calibration": (
        lambda: lsn.check_calibration(LEFT, RIGHT, np.zeros((10, 3), np.float32), 42),
        TypeError, ["calibration: expected an lsn.data.Calibration or a calibration file",
                    "got int"]),
    "lsn.fuse with a calibration of images twice the size": (
        lambda: lsn.fuse(LEFT, RIGHT, SCAN, calibration=_calibration(cx=61.0, cy=31.0),
                         progress=False), ValueError,
        ["calibration: made for images of about 62 x 122 (H x W)", "got images of 32 x 64"]),
    "lsn.check_calibration with a point at inf": (
        lambda: lsn.check_calibration(LEFT, RIGHT, np.vstack([SCAN, [np.inf, 0, 10, 0.5]]),
                                      _calibration()), ValueError,
        ["points: expected finite coordinates, got 1 points with nan or inf"]),
    "lsn.check_calibration with the same image as left and right": (
        lambda: lsn.check_calibration(LEFT, LEFT, SCAN, _calibration()), ValueError,
        ["right: expected the right camera's image, got the same pixels as left"]),
    "lsn.check_calibration with 55 points in view": (
        lambda: lsn.check_calibration(LEFT, RIGHT, SCAN, _calibration()), ValueError,
        ["points: expected at least 5000 of the scan's points in the left image for a "
         "verdict, got 55 (of 55)"]),
    "lsn.check_calibration with a calibration of images twice the size": (
        lambda: lsn.check_calibration(LEFT, RIGHT, SCAN, _calibration(cx=61.0, cy=31.0)),
        ValueError, ["calibration: made for images of about 62 x 122 (H x W)"]),
}


@pytest.mark.parametrize("mistake", list(API_MISTAKES))
def test_an_api_mistake_gets_a_clear_error(mistake):
    call, kind, fragments = API_MISTAKES[mistake]
    with pytest.raises(kind) as caught:
        call()
    for fragment in fragments:
        assert fragment in str(caught.value), str(caught.value)


def test_check_calibration_takes_a_calibration_file_as_lsn_fuse_does(tmp_path):
    """One rule for both doors: a path where a Calibration goes (issue 43, item 4)."""
    from lsn.data import read_calibration
    from shared_data import require_shared_data

    root = require_shared_data("kitti_object") / "kitti_object" / "training"
    from lsn.io import read_image, read_points, to_uint8

    left, right = (to_uint8(read_image(root / s / "000000.png"), s) for s in ("image_2",
                                                                            "image_3"))
    points = read_points(root / "velodyne" / "000000.bin")
    path = root / "calib" / "000000.txt"
    by_path = lsn.check_calibration(left, right, points, path)
    by_object = lsn.check_calibration(left, right, points, read_calibration(path))
    assert by_path.verdict == by_object.verdict and by_path.score == by_object.score


# warning -> (lsn infer's arguments, the one line it prints for it); the run goes on
CLI_WARNINGS = {
    "a Lidar beyond --max-disparity": (
        ["--lidar", _file("lidar.png", lambda path: __import__("lsn.io").io.write_disparity_png(
            path, np.pad(np.full((4, 4), 40.0, np.float32), ((10, 18), (40, 20))))),
         "--max-disparity", 16],
        "max_disparity: the input needs disparities up to"),
    "a scan none of whose points is in view": (
        ["--lidar", _scan("behind.bin", points=SCAN * [1, 1, -1, 1]), "--calib",
         _calib_file("calib.txt"), "--max-disparity", 16],
        "lidar_left: none of the 55 points projects into the 32 x 64 (H x W) images"),
}


@pytest.mark.parametrize("warning", list(CLI_WARNINGS))
def test_a_cli_warning_is_one_line_of_lsns(warning, capsys, tmp_path):
    """Printed as lsn's other warnings (issue 43, item 14): no Python warning with its
    category and source line."""
    argv, line = CLI_WARNINGS[warning]
    code, err = _cli(capsys, tmp_path, "--classical", "none", *argv)
    assert code == 0, err
    assert f"lsn infer: warning: {line}" in err, err
    assert "Warning:" not in err and "warn" not in err.replace("lsn infer: warning:", ""), err


def _kitti_frame(halved=False):
    """KITTI object frame 000000: (left, right, scan, calibration file), the images halved
    (621 px wide) where asked."""
    import cv2

    from lsn.io import read_image, read_points, to_uint8
    from shared_data import require_shared_data

    root = require_shared_data("kitti_object") / "kitti_object" / "training"
    images = [to_uint8(read_image(root / s / "000000.png"), s) for s in ("image_2", "image_3")]
    if halved:
        images = [cv2.resize(x, (x.shape[1] // 2, x.shape[0] // 2), interpolation=cv2.INTER_AREA)
                  for x in images]
    return (*images, read_points(root / "velodyne" / "000000.bin"),
            root / "calib" / "000000.txt")


@pytest.mark.parametrize("door", ["fuse", "check_calibration"])
def test_halved_kitti_images_with_the_full_calibration_are_refused(door):
    """Issue 43, item 8: depths twice too far before, without a word on the calibration."""
    left, right, points, calib = _kitti_frame(halved=True)
    call = {"fuse": lambda: lsn.fuse(left, right, points, calibration=calib, progress=False),
            "check_calibration": lambda: lsn.check_calibration(left, right, points, calib)}
    with pytest.raises(ValueError) as caught:
        call[door]()
    message = str(caught.value)
    assert "calibration: made for images of about 346 x 1219 (H x W)" in message, message
    assert "got images of 187 x 621 (H x W)" in message, message


def test_check_calibration_warns_of_a_swapped_pair_as_lsn_fuse_does():
    """Issue 43, item 6: the verdict "off" and a made-up correction came without a word."""
    from lsn.errors import InputWarning
    from lsn.pipeline.pair_check import swapped_pair_message
    from lsn.pipeline.inputs import as_image

    left, right, points, calib = _kitti_frame()
    with pytest.warns(InputWarning) as caught:
        lsn.check_calibration(right, left, points, calib)
    said = swapped_pair_message(as_image(right), as_image(left))
    assert said is not None and said in [str(w.message) for w in caught]


def test_the_eval_examples_name_arguments_their_datasets_take(tmp_path):
    """Issue 43, item 14: ``--arg split=trainingQ`` for middlebury failed as its --help shows it."""
    import shlex

    from lsn.cli import _parser
    from lsn.commands.eval import EXAMPLE, parse_dataset_args

    parsed = []
    for line in EXAMPLE.splitlines():
        args = _parser().parse_args(shlex.split(line, comments=True)[1:])
        parsed.append(parse_dataset_args(args.dataset, None if args.root is None
                                         else str(tmp_path), args.arg))
    assert len(parsed) == len(EXAMPLE.splitlines()) >= 2
    assert any("scenes" in str(found) for found in parsed)  # the middlebury line's argument


def _main(capsys, *argv):
    """``lsn ARGV...`` in-process: (exit code, stdout, stderr)."""
    capsys.readouterr()
    code = main([str(arg) for arg in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_check_calibration_says_a_swapped_pair_as_lsns_other_warnings(capsys, tmp_path):
    """The swapped-pair warning of ``lsn check-calibration`` was a raw Python warning with its
    category and source line."""
    from lsn.data import Calibration
    from lsn.data.calibration import write_calibration
    from lsn.io import write_image

    left, right, _ = shifted_pair(8, 64, 192)
    write_image(tmp_path / "left.png", right)  # exchanged
    write_image(tmp_path / "right.png", left)
    write_calibration(tmp_path / "calib.txt", Calibration(
        P_left=[[50.0, 0, 96, 0], [0, 50.0, 32, 0], [0, 0, 1, 0]],
        P_right=[[50.0, 0, 96, -10.0], [0, 50.0, 32, 0], [0, 0, 1, 0]]))
    z = 50.0 * 0.2 / 8  # m: the pair's 8 px
    u, v = np.random.default_rng(0).uniform((0, 0), (192, 64), (6000, 2)).T
    np.stack([(u - 96) * z / 50, (v - 32) * z / 50, np.full_like(u, z), np.full_like(u, 0.5)],
             1).astype(np.float32).tofile(tmp_path / "scan.bin")
    code, _, err = _main(capsys, "check-calibration", "--left", tmp_path / "left.png",
                         "--right", tmp_path / "right.png", "--lidar", tmp_path / "scan.bin",
                         "--calib", tmp_path / "calib.txt")
    assert code == 0, err
    assert ("lsn check-calibration: warning: left, right: the pair looks swapped (left and "
            "right exchanged)") in err, err
    assert "Warning:" not in err and len(err.strip().splitlines()) == 1, err


def _kitti2015(root, names=("000046_10", "000047_10")):
    """A KITTI 2015 folder of the 32 x 64 pair under ``names``, with ground truth and the
    calibration of :func:`_calibration`."""
    from lsn.io import write_disparity_png

    base = root / "training"
    for name in names:
        _image(base / "image_2" / f"{name}.png", LEFT)
        _image(base / "image_3" / f"{name}.png", RIGHT)
        (base / "disp_occ_0").mkdir(exist_ok=True)
        write_disparity_png(base / "disp_occ_0" / f"{name}.png", TRUTH)
        (base / "calib_cam_to_cam").mkdir(exist_ok=True)
        (base / "calib_cam_to_cam" / f"{name[:6]}.txt").write_text(
            "R_rect_00: 1 0 0 0 1 0 0 0 1\nP_rect_02: 50 0 32 0 0 50 16 0 0 0 1 0\n"
            "P_rect_03: 50 0 32 -10 0 50 16 0 0 0 1 0\n")
    return root


@pytest.mark.parametrize("ids", ["ids=46", 'ids="46"', "ids=000046_10", "ids=[46]"])
def test_one_id_where_a_dataset_takes_a_list_is_a_list_of_it(ids, capsys, tmp_path):
    """Issue 43, item 3: ``--arg ids=46`` was a TypeError, ``ids="46"`` read digit by digit
    ("no frames found")."""
    import json

    code, _, err = _main(capsys, "eval", "kitti2015", _kitti2015(tmp_path / "k15"), "--arg",
                         ids, "--classical", "none", "--no-progress", "--json",
                         tmp_path / "found.json")
    assert code == 0, err
    found = json.loads((tmp_path / "found.json").read_text())
    assert [image["name"] for image in found["per_image"]] == ["000046_10"]


# mistake -> (lsn eval's arguments, fragments of its one line on stderr); a function of
# tmp_path gives a folder it makes there
EVAL_MISTAKES = {
    "one camera id where the pair's two go": (
        ["kitti2015", _kitti2015, "--arg", "cameras=2"],
        ["--arg 'cameras': expected a list of 2 (int, int) for dataset 'kitti2015' (its "
         "default: [2, 3]), got 2"]),
    "a list of one camera id": (
        ["kitti_raw", lambda tmp_path: tmp_path, "--arg", "cameras=[2]"],
        ["--arg 'cameras': expected a list of 2 (int, int) for dataset 'kitti_raw'",
         "got [2]"]),
    "one number as the synthetic scenes' size": (
        ["synthetic", "--arg", "size=64"],
        ["--arg 'size': expected a list of 2 (int, int) for dataset 'synthetic' (its "
         "default: [256, 512]), got 64"]),
}


@pytest.mark.parametrize("mistake", list(EVAL_MISTAKES))
def test_an_eval_mistake_gets_one_line_and_exit_2(mistake, capsys, tmp_path):
    argv, fragments = EVAL_MISTAKES[mistake]
    argv = [arg(tmp_path) if callable(arg) else arg for arg in argv]
    code, _, err = _main(capsys, "eval", *argv, "--classical", "none", "--no-progress")
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def _folder(root, left=("000000", "000002"), right=("000000", "000002"), scans=()):
    """A folder in lsn.data.StereoFolder's layout: the 32 x 64 pair as left/NAME.png and
    right/NAME.png for the names given, SCAN as points/NAME.bin, the calibration of
    :func:`_calibration`."""
    from lsn.data.calibration import write_calibration

    for side, names, image in (("left", left, LEFT), ("right", right, RIGHT)):
        for name in names:
            _image(root / side / f"{name}.png", image)
    for name in scans:
        (root / "points").mkdir(parents=True, exist_ok=True)
        SCAN.tofile(root / "points" / f"{name}.bin")
    write_calibration(root / "calib.txt", _calibration())
    return root


FAST = ("--classical", "none", "--max-disparity", 16)


def test_a_folder_says_what_its_frames_leave_out(capsys, tmp_path):
    """Issue 43, item 10: a left image without its right one was dropped without a word, a
    scan named as no image left its frame stereo-only."""
    root = _folder(tmp_path / "rig", left=("000000", "000001", "000002", "000007"),
                   right=("000000", "000002", "000009"), scans=("000000", "scan_0002"))
    code, out, err = _main(capsys, "infer", "--folder", root, "--out", tmp_path / "out", *FAST)
    assert code == 0, err
    said = [line for line in err.splitlines() if "--folder" in line]
    assert len(said) == 1, err
    for fragment in (f"lsn infer: warning: --folder {str(root)!r}: 2 frames",
                     "2 left images without a right one (dropped): 000001, 000007",
                     "1 right images without a left one (dropped): 000009",
                     "1 frames without a file in points/ (stereo only): 000002",
                     "1 files in points/ that are no frame's Lidar", "scan_0002.bin"):
        assert fragment in said[0], said[0]
    assert "000000: 32 x 64 (H x W), 55 Lidar points" in out, out


def test_a_folder_none_of_whose_scans_is_a_frames_is_refused(capsys, tmp_path):
    """Issue 43, item 10: it ran stereo-only with exit 0."""
    root = _folder(tmp_path / "rig", scans=("scan_0000", "scan_0002"))
    code, _, err = _main(capsys, "infer", "--folder", root, "--out", tmp_path / "out", *FAST)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    assert (f"--folder: {str(root)!r} has 2 files in points/ (e.g. 'scan_0000.bin') but none "
            "is a frame's Lidar: expected points/NAME.bin (or .npy, .txt") in lines[0], lines[0]
    assert "NAME a pair's name (e.g. '000000')" in lines[0], lines[0]


def test_a_kitti_drive_with_text_scans_uses_them(capsys, tmp_path):
    """Issue 43, item 10: a KITTI raw drive whose scans are .txt ran stereo-only, exit 0."""
    date = tmp_path / "2011_09_26"
    drive = date / "2011_09_26_drive_0001_sync"
    _image(drive / "image_02" / "data" / "0000000000.png", LEFT)
    _image(drive / "image_03" / "data" / "0000000000.png", RIGHT)
    (drive / "velodyne_points" / "data").mkdir(parents=True)
    np.savetxt(drive / "velodyne_points" / "data" / "0000000000.txt", SCAN)
    (date / "calib_cam_to_cam.txt").write_text(
        "R_rect_00: 1 0 0 0 1 0 0 0 1\nP_rect_02: 50 0 32 0 0 50 16 0 0 0 1 0\n"
        "P_rect_03: 50 0 32 -10 0 50 16 0 0 0 1 0\n")
    (date / "calib_velo_to_cam.txt").write_text("R: 1 0 0 0 1 0 0 0 1\nT: 0 0 0\n")
    code, out, err = _main(capsys, "infer", "--folder", drive, "--out", tmp_path / "out", *FAST)
    assert code == 0, err
    assert "0000000000: 32 x 64 (H x W), 55 Lidar points" in out, out


def test_a_folder_run_into_itself_leaves_its_inputs_as_they_were(capsys, tmp_path):
    """Issue 43, item 11: ``--out`` the input folder writes beside the inputs, never over
    them."""
    root = _folder(tmp_path / "rig", scans=("000000", "000002"))
    before = {path: path.read_bytes() for path in root.rglob("*") if path.is_file()}
    code, _, err = _main(capsys, "infer", "--folder", root, "--out", root, *FAST)
    assert code == 0, err
    assert {path: path.read_bytes() for path in before} == before
    assert (root / "disparity" / "000000.png").is_file()


def test_a_pair_rerun_removes_what_it_does_not_write_again(capsys, tmp_path):
    """Issue 43, item 12: a rerun without --calib left the earlier run's depth/ and
    depth_sigma/ beside the new disparity."""
    from lsn.data.calibration import write_calibration
    from lsn.io import write_image

    write_image(tmp_path / "left.png", LEFT)
    write_image(tmp_path / "right.png", RIGHT)
    write_calibration(tmp_path / "calib.txt", _calibration())
    pair = (tmp_path / "left.png", tmp_path / "right.png", "--out", tmp_path / "out",
            "--max-disparity", 16)
    code, _, err = _main(capsys, "infer", *pair, "--calib", tmp_path / "calib.txt")
    assert code == 0, err
    earlier = {kind for kind in ("depth", "depth_sigma")
               if (tmp_path / "out" / kind / "left.png").is_file()}
    assert "depth" in earlier
    code, out, err = _main(capsys, "infer", *pair)
    assert code == 0, err
    assert not any((tmp_path / "out" / kind / "left.png").exists() for kind in earlier)
    assert (tmp_path / "out" / "disparity" / "left.png").is_file()
    assert (f"lsn infer: left: removed {', '.join(f'{kind}/left.png' for kind in sorted(earlier))}"
            ": an earlier run's, which this run does not write") in out, out
