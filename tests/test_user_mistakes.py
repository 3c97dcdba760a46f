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
    """``lsn infer`` on a small pair written to ``tmp_path`` with ``argv``; (code, stderr)."""
    from lsn.io import write_image

    paths = [tmp_path / "left.png", tmp_path / "right.png"]
    for path, image in zip(paths, (LEFT, RIGHT)):
        write_image(path, image)
    capsys.readouterr()
    code = main(["infer", *map(str, paths), "--out", str(tmp_path / "out"), *map(str, argv)])
    return code, capsys.readouterr().err


# mistake -> (the CLI's arguments to lsn infer, fragments of its one line on stderr)
CLI_MISTAKES = {
    "a device this machine lacks (mps)": (["--device", "mps"], ["--device", "'mps'",
                                                                 "cannot use it"]),
    "the meta device": (["--device", "meta"], ["--device", "'meta'", "holds data"]),
    "a device name torch does not know": (["--device", "gpu9"], ["--device", "'gpu9'"]),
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
