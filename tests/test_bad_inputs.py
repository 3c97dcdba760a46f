"""Inputs a user gets wrong, and the one clear line lsn gives for each: a truncated Velodyne
file, a Lidar map in another unit, a swapped pair, a point cloud given as a map, a binary
calibration file, a file that is not an image (the library, and ``lsn infer``)."""

from __future__ import annotations

import json
import time
import warnings

import numpy as np
import pytest
import torch

import lsn
from lsn.cli import main
from lsn.data import pinhole_calibration, read_calibration, write_calibration
from lsn.errors import InputError, InputWarning
from lsn.io import read_image, read_points, write_image
from lsn.pipeline.inputs import as_image, prepare_pair
from lsn.pipeline.pair_check import pair_votes, swapped_pair_message
from model_tiny import tiny_model, tiny_spec
from pairs import shifted_pair
from shared_data import needs_shared_data, require_shared_data


def _quiet(*args, **kwargs):
    """prepare_pair with every warning an error: it must give none."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return prepare_pair(*args, **kwargs)


# -- 1. a truncated Velodyne .bin --------------------------------------------------------------
def test_a_velodyne_file_cut_mid_point_is_refused(tmp_path):
    path = tmp_path / "scan.bin"
    path.write_bytes(bytes(1_000_001))  # 62,500 points and one byte
    with pytest.raises(InputError, match=r"1,000,001 bytes, not a multiple of 16 \(62,500 "
                                         r"points and 1 byte\(s\) over\).*probably truncated"):
        read_points(path)
    path.write_bytes(bytes(1_000_000))
    assert read_points(path).shape == (62_500, 4)


# -- 2. a Lidar map below 1 px -----------------------------------------------------------------
def test_a_lidar_map_below_one_pixel_is_warned_at_the_callers_line():
    left, right, _ = shifted_pair(4, height=64, width=128)
    lidar = np.zeros((64, 128), np.float32)
    lidar[::8, ::8] = 4.0 / 256  # a disparity PNG saved without the x 256, read with / 256
    lidar[0, 0] = 0.6
    with pytest.warns(InputWarning, match=r"lidar_left: expected disparities in pixels, got only "
                                          r"values below 1 px \(max 0.6 px over 128 points\).*"
                                          r"saved without the x 256") as record:
        lsn.predict(tiny_model(), left, right, lidar)
    assert record[0].filename == __file__  # the user's line, not lsn's
    lidar[lidar > 0] = 4.0
    _quiet(left, right, lidar)
    _quiet(left, right, np.zeros((64, 128), np.float32))  # an empty scan: nothing to say


# -- 3. a swapped pair -------------------------------------------------------------------------
def _real_pairs():
    root = require_shared_data("middlebury2003", "kitti2015")
    return {"cones": (root / "middlebury2003/cones/im2.png", root / "middlebury2003/cones/im6.png"),
            "kitti": (root / "kitti2015/training/image_2/000046_10.png",
                      root / "kitti2015/training/image_3/000046_10.png")}


@needs_shared_data("middlebury2003", "kitti2015")
@pytest.mark.parametrize("name", ["cones", "kitti"])
def test_a_swapped_real_pair_is_warned_and_the_right_way_round_is_not(name):
    left, right = (read_image(p) for p in _real_pairs()[name])
    _quiet(left, right)
    with pytest.warns(InputWarning, match=r"left, right: the pair looks swapped .*\(negative "
                                          r"disparities\) on \d+% .*exchange left and right"):
        prepare_pair(right, left)
    good, bad = pair_votes(as_image(left), as_image(right)), pair_votes(as_image(right),
                                                                        as_image(left))
    assert good.positive > 0.6 * good.textured and good.negative < 0.1 * good.textured
    assert bad.negative > 0.6 * bad.textured and bad.positive < 0.1 * bad.textured


@needs_shared_data("kitti2015")
def test_the_swap_check_is_cheap_on_a_kitti_pair():
    left, right = (as_image(read_image(p)) for p in _real_pairs()["kitti"])
    assert left.shape == (1, 3, 375, 1242)
    times = []
    for _ in range(3):
        start = time.perf_counter()
        swapped_pair_message(right, left)
        times.append(time.perf_counter() - start)
    assert min(times) < 0.25  # about 0.015 s on one core; a loose bound for a loaded machine


def test_no_false_warning_on_flat_noisy_nearly_identical_or_far_pairs():
    """No swap warning where nothing can tell (a flat pair, noise, a texture 1 px apart, a
    shift beyond the range); the same textured pixels twice are refused outright (issue 43:
    the same image given twice)."""
    rng = np.random.default_rng(0)
    flat = np.full((375, 600, 3), 128, np.uint8)
    noise = [rng.normal(128, 2, (375, 600, 3)).clip(0, 255).astype(np.uint8) for _ in range(2)]
    texture = (rng.random((375, 600, 3)) * 255).astype(np.uint8)
    left, right, _ = shifted_pair(130, height=128, width=400)  # beyond the searched range
    for pair in ((flat, flat), (flat, flat + 3), tuple(noise), (texture, np.roll(texture, 1, 1)),
                 (left, right)):
        _quiet(*pair)
    with pytest.raises(InputError, match="right: expected the right camera's image, got the "
                                         "same pixels as left"):
        prepare_pair(texture, texture.copy())
    left, right, _ = shifted_pair(12, height=128, width=400)
    _quiet(left, right)
    with pytest.warns(InputWarning, match="swapped"):
        prepare_pair(right, left)
    assert pair_votes(as_image(left[:12]), as_image(right[:12])) is None  # too small to tell


# -- 4. a point cloud as lidar_left ------------------------------------------------------------
@pytest.mark.parametrize("columns", [3, 4])
def test_a_point_cloud_given_as_a_map_says_to_pass_the_calibration(columns):
    left, right, _ = shifted_pair(4, height=64, width=128)
    points = np.random.default_rng(0).normal(0, 10, (5000, columns)).astype(np.float32)
    with pytest.raises(InputError, match=rf"lidar_left: expected a disparity map of left's size, "
                                         rf"64 x 128 \(H x W\), got shape \(5000, {columns}\), "
                                         rf"which looks like a point cloud \(N x {columns}.*"
                                         r"calibration=.*lsn.data.lidar_to_disparity"):
        lsn.fuse(left, right, points, model="lidarstereonet", pretrained=False, progress=False)
    with pytest.raises(InputError, match="lidar_right: .* looks like a point cloud"):
        prepare_pair(left, right, np.zeros((64, 128)), torch.from_numpy(points))


# -- 5. a calibration file that is not text ----------------------------------------------------
def test_a_binary_calibration_file_is_named_and_the_formats_listed(tmp_path):
    path = tmp_path / "calib.txt"
    path.write_bytes(b"\x93\x01\x02" + bytes(range(256)))
    with pytest.raises(InputError, match=r"calibration file '.*calib.txt': not a text calibration "
                                         r"file \(byte 0x93 at offset 0 of its 259 bytes is not "
                                         r"text\); lsn reads .*KITTI object.*KITTI raw"):
        read_calibration(path)
    path.write_bytes(b"P2: 1 2 3\x00\x00\x00")  # UTF-8, yet binary
    with pytest.raises(InputError, match=r"not a text calibration file \(byte 0x00 at offset 9"):
        read_calibration(path)


# -- 6. a file that is not an image ------------------------------------------------------------
def test_an_unreadable_image_is_named_with_the_formats_read(tmp_path):
    text = tmp_path / "left.png"
    text.write_text("not an image")
    with pytest.raises(InputError, match=r"'.*left.png': not a readable image: its 12 bytes are "
                                         r"in no image format lsn reads; lsn reads PNG.*JPEG"):
        read_image(text)
    good = tmp_path / "good.png"
    write_image(good, np.random.default_rng(0).integers(0, 256, (40, 50, 3), np.uint8))
    cut = tmp_path / "cut.png"
    cut.write_bytes(good.read_bytes()[:-200])
    with pytest.raises(InputError, match=r"'.*cut.png': not a readable image: a damaged or "
                                         r"truncated PNG file of [\d,]+ bytes .*lsn reads PNG"):
        read_image(cut)


# -- lsn infer: exit code 2 and the one line ---------------------------------------------------
@pytest.fixture
def files(tmp_path):
    left, right, _ = shifted_pair(4, height=48, width=64)
    paths = {"left": tmp_path / "left.png", "right": tmp_path / "right.png",
             "calib": tmp_path / "calib.txt", "bin": tmp_path / "scan.bin",
             "binary": tmp_path / "binary.txt", "junk": tmp_path / "junk.png"}
    write_image(paths["left"], left)
    write_image(paths["right"], right)
    write_calibration(paths["calib"], pinhole_calibration(50.0, 0.5, (32.0, 24.0)))
    paths["bin"].write_bytes(bytes(16 * 10 + 7))
    paths["binary"].write_bytes(b"\xff\xfe" + bytes(40))
    paths["junk"].write_text("junk")
    return paths


@pytest.mark.parametrize("case, fragments", [
    ("image", ["LEFT: cannot read '", "junk.png': not a readable image", "lsn reads PNG"]),
    ("calib", ["--calib: calibration file '", "not a text calibration file"]),
    ("bin", ["--lidar: '", "167 bytes, not a multiple of 16", "probably truncated"]),
])
def test_lsn_infer_gives_one_line_and_exit_code_2(files, tmp_path, capsys, case, fragments):
    left = files["junk"] if case == "image" else files["left"]
    argv = ["infer", left, files["right"], "--out", tmp_path / "out",
            "--threads", "1"]
    if case == "calib":
        argv += ["--lidar", files["bin"], "--calib", files["binary"]]
    elif case == "bin":
        argv += ["--lidar", files["bin"], "--calib", files["calib"]]
    capsys.readouterr()
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    assert lines[0].startswith("lsn infer: error: "), err
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def test_lsn_infer_warns_of_a_swapped_pair_in_one_line(tmp_path, capsys):
    left, right, _ = shifted_pair(8, height=128, width=256)
    for name, image in (("left", left), ("right", right)):
        write_image(tmp_path / f"{name}.png", image)
    (tmp_path / "tiny.json").write_text(json.dumps(tiny_spec()))
    common = ["--out", tmp_path / "out", "--model", tmp_path / "tiny.json", "--checkpoint",
              "none", "--classical", "none", "--threads", "1", "--overwrite"]
    capsys.readouterr()
    code = main([str(a) for a in ["infer", tmp_path / "right.png", tmp_path / "left.png",
                                  *common]])
    err = capsys.readouterr().err
    warned = [line for line in err.splitlines() if "swapped" in line]
    assert code == 0 and len(warned) == 1, err
    assert warned[0].startswith("lsn infer: warning: left, right: the pair looks swapped"), err
    code = main([str(a) for a in ["infer", tmp_path / "left.png", tmp_path / "right.png",
                                  *common]])
    assert code == 0 and "swapped" not in capsys.readouterr().err


def test_lsn_fuse_warns_once_at_the_callers_line_and_not_of_its_resized_lidar():
    """lsn.fuse checks the pair once: its own call of lsn.predict on the checked, resized
    pair adds no warning (at scale 0.5 a 1.5 px point is 0.75 px there)."""
    tiny = {"image_encoder": {"type": "psm", "channels": 8, "width": 4, "blocks": [1, 1, 1, 1],
                              "pool_sizes": [8, 4, 2, 1]},
            "lidar_encoder": {"type": "sparse_conv", "channels": 4},
            "matching": {"type": "hourglass", "max_disparity": 16, "channels": 4,
                         "hourglasses": 1}}
    kw = dict(model=tiny, pretrained=False, progress=False, classical=None)
    left, right, _ = shifted_pair(8, height=128, width=256)
    lidar = np.zeros((128, 256), np.float32)
    lidar[::8, ::8] = 1.5
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        lsn.fuse(right, left, lidar, scale=0.5, **kw)
    said = [w for w in caught if issubclass(w.category, InputWarning)]
    assert len(said) == 1 and "looks swapped" in str(said[0].message), [str(w.message)
                                                                         for w in said]
    assert said[0].filename == __file__
