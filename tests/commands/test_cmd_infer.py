"""``lsn infer``: outputs on the shared KITTI frames, folder mode, every bad-input path."""

import numpy as np
import pytest
from conftest import SCALE, assert_one_line_error

from lsn.io import read_disparity_png, read_raw_image, write_disparity_png, write_image


def kitti_object(shared, frame="000001"):
    base = shared / "kitti_object" / "training"
    return {"left": base / "image_2" / f"{frame}.png", "right": base / "image_3" / f"{frame}.png",
            "bin": base / "velodyne" / f"{frame}.bin", "calib": base / "calib" / f"{frame}.txt"}


def check_png(path, shape):
    raw = read_raw_image(path)
    assert raw.dtype == np.uint16 and raw.shape == shape
    return raw


def test_infer_kitti_frame_with_velodyne_and_calibration(shared, run_lsn, model_args, tmp_path):
    f = kitti_object(shared)
    shape = read_raw_image(f["left"]).shape[:2]
    code, out, err = run_lsn("infer", f["left"], f["right"], "--lidar", f["bin"], "--calib",
                             f["calib"], "--out", tmp_path, "--scale", SCALE, *model_args)
    assert code == 0, err
    raw = check_png(tmp_path / "disparity" / "000001.png", shape)
    # dense; lsn.fuse takes a few of SGBM's valid 0 px disparities (far away, at the 1/8
    # scale of the test) that a KITTI PNG can only write as "no value": about 1 %
    assert (raw > 0).mean() > 0.98
    depth = check_png(tmp_path / "depth" / "000001.png", shape)
    assert (depth > 0).any()
    from lsn.viz import BAR_HEIGHT, TITLE_HEIGHT

    color = read_raw_image(tmp_path / "color" / "000001.png")
    # the map under a title, over a colour bar; the map is the disparity's colours
    assert color.dtype == np.uint8 and color.shape == (TITLE_HEIGHT + shape[0] + BAR_HEIGHT,
                                                       shape[1], 3)
    from lsn.io import read_disparity_png
    from lsn.viz import colorize_disparity

    d = read_disparity_png(tmp_path / "disparity" / "000001.png")
    body = color[TITLE_HEIGHT:TITLE_HEIGHT + shape[0]]
    assert np.abs(body.astype(int) - colorize_disparity(d, d.max()).astype(int)).max() <= 8
    points = int(out.split(" Lidar points")[0].rsplit(" ", 1)[1])
    assert 15000 < points < 25000           # the README's ~18-19k points in the image
    hidden = int(out.split(" hidden by nearer ones removed")[0].rsplit("(", 1)[1])
    assert 0.01 < hidden / (points + hidden) < 0.08  # seen through foreground objects


def test_infer_raw_frame_with_date_folder_calibration(shared, run_lsn, model_args, tmp_path):
    drive = shared / "kitti_raw" / "2011_09_26" / "2011_09_26_drive_sample_sync"
    left = drive / "image_02" / "data" / "0000000001.png"
    code, _, err = run_lsn("infer", left, drive / "image_03" / "data" / "0000000001.png",
                           "--lidar", drive / "velodyne_points" / "data" / "0000000001.bin",
                           "--calib", shared / "kitti_raw" / "2011_09_26", "--out", tmp_path,
                           "--scale", SCALE, "--clean-lidar", *model_args)
    assert code == 0, err
    check_png(tmp_path / "disparity" / "0000000001.png", read_raw_image(left).shape[:2])


def test_infer_with_a_lidar_disparity_png(measured, shared, run_lsn, model_args, tmp_path):
    f = kitti_object(shared)
    height, width = read_raw_image(f["left"]).shape[:2]
    lidar = np.zeros((height, width), np.float32)
    lidar[::7, ::9] = 30.0
    write_disparity_png(tmp_path / "lidar.png", lidar)
    code, out, err = run_lsn("infer", f["left"], f["right"], "--lidar", tmp_path / "lidar.png",
                             "--out", tmp_path / "out", "--scale", SCALE, "--bf16", *model_args)
    assert code == 0, err
    assert f"{int((lidar > 0).sum())} Lidar points" in out
    check_png(tmp_path / "out" / "disparity" / "000001.png", (height, width))
    assert not (tmp_path / "out" / "depth").exists()      # no calibration, no depth
    # with focal and baseline the depth is written and agrees with the disparity
    code, _, err = run_lsn("infer", f["left"], f["right"], "--lidar", tmp_path / "lidar.png",
                           "--focal", "721.5", "--baseline", "0.54", "--out", tmp_path / "out2",
                           "--scale", SCALE, *model_args)
    assert code == 0, err
    d = read_disparity_png(tmp_path / "out2" / "disparity" / "000001.png")
    z = read_raw_image(tmp_path / "out2" / "depth" / "000001.png").astype(np.float64) / 256
    ok = (d > 2) & (z > 0)
    assert ok.mean() > 0.5
    assert np.allclose(z[ok], 721.5 * 0.54 / d[ok], rtol=0.02, atol=0.01)
    # beside it the depth's sigma: Z^2 sigma_d / (f B), sigma_d from the confidence
    from lsn.io import read_confidence_png
    from lsn.merging.calibration import disparity_sigma

    sigma = read_raw_image(tmp_path / "out2" / "depth_sigma" / "000001.png") / 256.0
    c = read_confidence_png(tmp_path / "out2" / "confidence" / "000001.png")
    want = z * z * disparity_sigma(c) / (721.5 * 0.54)
    fits = ok & (want < 200)
    assert np.allclose(sigma[fits], want[fits], rtol=0.03, atol=0.01)


def test_infer_folder(run_lsn, model_args, small_pair, tmp_path):
    root = tmp_path / "rig"
    for name in ("a", "b"):
        for side, path in zip(("left", "right"), small_pair):
            (root / side).mkdir(parents=True, exist_ok=True)
            (root / side / f"{name}.png").write_bytes(path.read_bytes())
    lidar = np.zeros((48, 64), np.float32)
    lidar[::5, ::5] = 4.0
    write_disparity_png(root / "lidar_left" / "a.png", lidar)
    code, out, err = run_lsn("infer", "--folder", root, "--out", tmp_path / "out", *model_args)
    assert code == 0, err
    assert f"[1/2] a: 48 x 64 (H x W), {int((lidar > 0).sum())} Lidar points" in out
    assert "[2/2] b: 48 x 64 (H x W), 0 Lidar points" in out  # no lidar_left/b.png: stereo only
    for name in ("a", "b"):
        check_png(tmp_path / "out" / "disparity" / f"{name}.png", (48, 64))


def test_help_has_examples(run_lsn):
    with pytest.raises(SystemExit) as info:
        run_lsn("infer", "--help")
    assert info.value.code == 0


# -- bad input: exit code 2 and one line -----------------------------------------------------------
def test_missing_files(run_lsn, model_args, small_pair, tmp_path):
    left, right = small_pair
    missing = tmp_path / "nope.png"
    assert_one_line_error(run_lsn("infer", missing, right, *model_args), "LEFT", "nope.png",
                          "does not exist")
    assert_one_line_error(run_lsn("infer", left, missing, *model_args), "RIGHT", "nope.png")
    assert_one_line_error(run_lsn("infer", left, right, "--lidar", tmp_path / "scan.bin",
                                  *model_args), "--lidar", "scan.bin", "does not exist")
    assert_one_line_error(run_lsn("infer", left, right, "--calib", tmp_path / "calib.txt",
                                  *model_args), "--calib", "calib.txt", "does not exist")
    assert_one_line_error(run_lsn("infer", left, right, "--checkpoint", tmp_path / "x.pt"),
                          "--checkpoint", "x.pt", "does not exist")
    assert_one_line_error(run_lsn("infer", "--folder", tmp_path / "none", *model_args),
                          "--folder")
    assert_one_line_error(run_lsn("infer", left, *model_args), "LEFT and RIGHT")


def test_unreadable_image(run_lsn, model_args, small_pair, tmp_path):
    garbage = tmp_path / "garbage.png"
    garbage.write_bytes(b"\x89PNG\r\n\x1a\n" + b"this is not a png" * 10)
    assert_one_line_error(run_lsn("infer", small_pair[0], garbage, *model_args),
                          "RIGHT", "garbage.png", "cannot read")
    text = tmp_path / "text.png"
    text.write_text("hello")
    assert_one_line_error(run_lsn("infer", text, small_pair[1], *model_args), "LEFT", "text.png")


def test_size_mismatch(run_lsn, model_args, small_pair, tmp_path):
    left, _ = small_pair
    write_image(tmp_path / "small.png", np.zeros((40, 64, 3), np.uint8))
    assert_one_line_error(run_lsn("infer", left, tmp_path / "small.png", *model_args),
                          "RIGHT", "expected the size of the left image 48 x 64 (H x W)", "40 x 64")
    write_disparity_png(tmp_path / "lidar.png", np.zeros((48, 60), np.float32))
    assert_one_line_error(run_lsn("infer", left, small_pair[1], "--lidar",
                                  tmp_path / "lidar.png", *model_args),
                          "--lidar", "48 x 64", "48 x 60")
    write_image(tmp_path / "colour.png", np.zeros((48, 64, 3), np.uint8))
    assert_one_line_error(run_lsn("infer", left, small_pair[1], "--lidar",
                                  tmp_path / "colour.png", *model_args),
                          "--lidar", "16-bit")


def test_calibration_without_the_needed_matrices(shared, run_lsn, model_args, tmp_path):
    f = kitti_object(shared)
    lines = f["calib"].read_text().splitlines()
    no_p3 = tmp_path / "no_p3.txt"
    no_p3.write_text("\n".join(line for line in lines if not line.startswith("P3")))
    assert_one_line_error(run_lsn("infer", f["left"], f["right"], "--lidar", f["bin"],
                                  "--calib", no_p3, *model_args), "--calib", "'P3'")
    no_velo = tmp_path / "no_velo.txt"
    no_velo.write_text("\n".join(line for line in lines if not line.startswith("Tr_velo")))
    assert_one_line_error(run_lsn("infer", f["left"], f["right"], "--lidar", f["bin"],
                                  "--calib", no_velo, *model_args),
                          "--calib", "no Lidar-to-camera transform")
    unknown = tmp_path / "unknown.txt"
    unknown.write_text("K: 1 2 3\n")
    assert_one_line_error(run_lsn("infer", f["left"], f["right"], "--calib", unknown,
                                  *model_args), "--calib", "unknown format")
    assert_one_line_error(run_lsn("infer", f["left"], f["right"], "--lidar", f["bin"],
                                  *model_args), "--lidar", "needs a calibration")


def test_corrupt_checkpoint(run_lsn, tiny, small_pair, tmp_path):
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(tiny["checkpoint"].read_bytes()[:2000])   # cut short
    assert_one_line_error(run_lsn("infer", *small_pair, "--checkpoint", corrupt,
                                  "--out", tmp_path), "checkpoint", "corrupt.pt", "corrupt")
    text = tmp_path / "text.pt"
    text.write_text("weights")
    assert_one_line_error(run_lsn("infer", *small_pair, "--checkpoint", text,
                                  "--out", tmp_path), "text.pt", "corrupt")


def test_checkpoint_of_another_architecture(run_lsn, tiny, small_pair, tmp_path):
    assert_one_line_error(run_lsn("infer", *small_pair, "--model", tiny["spec"],
                                  "--checkpoint", tiny["other"], "--out", tmp_path),
                          "other.pt", "are of another architecture", "lidar_encoder")
    assert not (tmp_path / "disparity").exists()


def test_bad_options(run_lsn, model_args, small_pair):
    assert_one_line_error(run_lsn("infer", *small_pair, "--scale", "1.5", *model_args),
                          "--scale")
    assert_one_line_error(run_lsn("infer", *small_pair, "--focal", "700", *model_args),
                          "--focal, --baseline")
    assert_one_line_error(run_lsn("infer", *small_pair, "--max-disparity", "wide", *model_args),
                          "--max-disparity", "'auto', 'model' or a positive number")
    assert_one_line_error(run_lsn("infer", *small_pair, "--max-disparity", "-5", *model_args),
                          "--max-disparity")


# -- confidence, --min-confidence, --classical --------------------------------------------------
def confidence_of(out, name="left"):
    raw = check_png(out / "confidence" / f"{name}.png", (48, 64))
    return raw


def test_confidence_png_and_min_confidence(measured, run_lsn, model_args, small_pair, tmp_path):
    args = ("infer", *small_pair, "--focal", "100", "--baseline", "0.1", *model_args)
    code, out, err = run_lsn(*args, "--out", tmp_path / "all", "--min-confidence", "0")
    assert code == 0, err
    assert "confidence/left.png" in out
    conf = confidence_of(tmp_path / "all")           # uint16, the input's size
    assert conf.max() > 0 and conf.min() < 65535
    dense = read_raw_image(tmp_path / "all" / "disparity" / "left.png")
    assert (dense > 0).mean() > 0.98                  # --min-confidence 0 keeps everything

    code, _, err = run_lsn(*args, "--out", tmp_path / "none", "--min-confidence", "1.0")
    assert code == 0, err
    assert np.array_equal(confidence_of(tmp_path / "none"), conf)   # written whole
    disparity = read_raw_image(tmp_path / "none" / "disparity" / "left.png")
    depth = read_raw_image(tmp_path / "none" / "depth" / "left.png")
    from lsn.viz import TITLE_HEIGHT

    color = read_raw_image(tmp_path / "none" / "color" / "left.png")
    color = color[TITLE_HEIGHT:TITLE_HEIGHT + conf.shape[0]]   # the map, under its title
    below = conf < 65535                               # confidence under 1
    assert (disparity[below] == 0).all() and (depth[below] == 0).all()
    assert (color[below] == 0).all()                   # black in the preview
    assert (disparity == 0).mean() > 0.99

    threshold = float(np.median(conf)) / 65535
    code, _, err = run_lsn(*args, "--out", tmp_path / "half", "--min-confidence",
                           f"{threshold:.6f}")
    assert code == 0, err
    half = read_raw_image(tmp_path / "half" / "disparity" / "left.png")
    c = conf / 65535
    low, high = c < threshold - 1e-4, c > threshold + 1e-4
    assert low.any() and high.any()
    assert (half[low] == 0).all()
    assert np.array_equal(half[high], dense[high])     # the rest as without a threshold


def test_classical_none_is_the_network_alone(run_lsn, model_args, small_pair, tmp_path):
    for classical in ("none", "sgbm", "census-sgm"):
        code, _, err = run_lsn("infer", *small_pair, "--classical", classical,
                               "--out", tmp_path / classical, *model_args)
        assert code == 0, err
    none, sgbm, census = (read_raw_image(tmp_path / c / "disparity" / "left.png")
                          for c in ("none", "sgbm", "census-sgm"))
    assert (none > 0).mean() > 0.98
    assert not np.array_equal(none, sgbm) and not np.array_equal(none, census)
    assert not np.array_equal(sgbm, census)


def test_pointcloud_with_focal_and_baseline(measured, run_lsn, model_args, small_pair, tmp_path):
    from lsn.pointcloud import camera_points_to_disparity, read_ply

    f, b = 100.0, 0.1
    for principal in (None, (30.0, 20.0)):
        out = tmp_path / str(principal)
        extra = () if principal is None else ("--principal", *principal)
        code, text, err = run_lsn("infer", *small_pair, "--focal", f, "--baseline", b,
                                  "--pointcloud", "--max-depth", "4", *extra, "--out", out,
                                  *model_args)
        assert code == 0, err
        assert "pointcloud/left.ply" in text
        cloud = read_ply(out / "pointcloud" / "left.ply")
        assert cloud["points"].dtype == np.float32 and cloud["confidence"].dtype == np.float32
        assert len(cloud["points"]) > 0 and (cloud["points"][:, 2] <= 4).all()
        cx, cy = (31.5, 23.5) if principal is None else principal   # default: the centre
        back = camera_points_to_disparity(cloud["points"], f, b, cx, cy, (48, 64))
        written = read_disparity_png(out / "disparity" / "left.png")
        there = back > 0
        assert there.sum() == len(cloud["points"])    # one point a pixel, on its own pixel
        assert np.abs(back[there] - written[there]).max() <= 1 / 512 + 1e-4
        assert (written[~there & (written > 0)] <= f * b / 4 + 1 / 256).all()  # beyond 4 m


def test_bad_output_options(run_lsn, model_args, small_pair):
    assert_one_line_error(run_lsn("infer", *small_pair, "--min-confidence", "2", *model_args),
                          "--min-confidence", "[0, 1]", "2")
    assert_one_line_error(run_lsn("infer", *small_pair, "--min-confidence", "-0.1",
                                  *model_args), "--min-confidence")
    assert_one_line_error(run_lsn("infer", *small_pair, "--pointcloud", *model_args),
                          "--pointcloud", "focal length and baseline", "--calib")
    assert_one_line_error(run_lsn("infer", *small_pair, "--pointcloud", "--focal", "100",
                                  "--baseline", "0.1", "--max-depth", "0", *model_args),
                          "--max-depth")
    assert_one_line_error(run_lsn("infer", *small_pair, "--principal", "1", "2", *model_args),
                          "--principal", "--focal")
    with pytest.raises(SystemExit) as info:              # argparse's choices
        run_lsn("infer", *small_pair, "--classical", "bm", *model_args)
    assert info.value.code == 2


def test_infer_folder_reads_a_kitti_raw_drive_as_it_is(shared, run_lsn, model_args, tmp_path):
    """A drive folder with image_02/data, image_03/data, velodyne_points/data and the date
    folder's calibration above it: no symlinks needed (issue 31)."""
    drive = shared / "kitti_raw" / "2011_09_26" / "2011_09_26_drive_sample_sync"
    code, out, err = run_lsn("infer", "--folder", drive, "--out", tmp_path, "--scale", SCALE,
                             *model_args)
    assert code == 0, err
    names = sorted(p.stem for p in (drive / "image_02" / "data").glob("*.png"))
    assert names and sorted(p.stem for p in (tmp_path / "disparity").glob("*.png")) == names
    assert sorted(p.stem for p in (tmp_path / "depth").glob("*.png")) == names  # calibrated
    assert " Lidar points" in out  # each frame's scan, projected with the date folder's calib
    code, _, err = run_lsn("infer", "--folder", drive, "--cameras", "2", "1", "--out", tmp_path,
                           *model_args)
    assert code != 0 and "has image_02/ but no image_01/data" in err


def test_infer_warns_of_a_lidar_that_stereo_contradicts(shared, run_lsn, model_args, tmp_path):
    """A scan rotated by 5 deg of yaw: far more points off stereo than a calibrated rig's
    (0.40 against 0.08 here)."""
    from lsn.alignment.check import correction
    from lsn.data.calibration import read_calibration, write_calibration
    from dataclasses import replace

    f = kitti_object(shared)
    calib = read_calibration(f["calib"])
    write_calibration(tmp_path / "off.txt", replace(
        calib, T_velo_to_cam=correction([0, 5, 0], [0, 0, 0]) @ calib.T_velo_to_cam))
    # at full size: the check's 3 px are of the scale the pipeline runs at
    args = ["infer", f["left"], f["right"], "--lidar", f["bin"], "--scale", "1", *model_args]
    code, _, err = run_lsn(*args, "--calib", f["calib"], "--out", tmp_path / "a")
    assert code == 0, err
    assert "lsn check-calibration tells" not in err
    code, _, err = run_lsn(*args, "--calib", tmp_path / "off.txt", "--out", tmp_path / "b")
    assert code == 0, err
    assert "of the Lidar's points are more than 3 px off what stereo alone finds" in err


def test_a_users_own_weights_get_no_confidence_and_min_confidence_is_refused(
        run_lsn, model_args, small_pair, tmp_path):
    """The tiny checkpoint is not a network whose confidence was measured (issue 38): no
    confidence/ (said once, before the first frame), and --min-confidence is refused rather
    than silently keeping every pixel; the frame is still whole for a resume."""
    code, out, err = run_lsn("infer", *small_pair, "--out", tmp_path / "a", *model_args)
    assert code == 0, err
    assert err.count("withholds the confidence") == 1 and "network weights sha256" in err
    assert (tmp_path / "a" / "disparity" / "left.png").is_file()
    assert not (tmp_path / "a" / "confidence").exists()
    assert_one_line_error(run_lsn("infer", *small_pair, "--out", tmp_path / "b",
                                  "--min-confidence", "0.3", *model_args),
                          "--min-confidence 0.3", "withholds the confidence")
    assert not (tmp_path / "b" / "disparity").exists()


def test_a_scans_too_near_returns_are_told_once(shared, run_lsn, model_args, tmp_path):
    """The warning lsn.fuse gives for returns nearer than min_depth (it projects the scan
    into both views) is said once in the run's output, though the reader thread projects
    the left view too (to count its points)."""
    f = kitti_object(shared)
    scan = np.fromfile(f["bin"], np.float32).reshape(-1, 4)
    near = np.array([[0.55 + 0.01 * i, 0.0, -0.1, 0.5] for i in range(5)], np.float32)
    (tmp_path / "scan.bin").write_bytes(np.concatenate([scan, near]).tobytes())
    code, out, err = run_lsn("infer", f["left"], f["right"], "--lidar", tmp_path / "scan.bin",
                             "--calib", f["calib"], "--out", tmp_path / "out", "--scale",
                             SCALE, *model_args)
    assert code == 0, err
    said = out + err
    assert said.count("nearer than min_depth=0.5 m") == 1, said
    assert "5 nearer than min_depth" in said
