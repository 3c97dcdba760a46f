"""``lsn infer``'s ROS-native outputs and its run manifest (issue 40, items 2 and 4):
``--depth-format kitti|mm16|m32``, ``rect/``, ``camera_info.yaml``, ``--out-bag OUT.mcap``
read back with rosbags, and ``lsn-run.json`` refusing to mix frames made otherwise."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import TINY, assert_one_line_error, make_folder, tiny_net
from shared_data import require_module

from lsn.data.calibration import pinhole_calibration, write_calibration
from lsn.io import (MM_PNG_MAX, read_confidence_png, read_depth_png, read_disparity_png,
                    read_image, read_raw_image, to_uint8)
from lsn.pointcloud import read_ply

F, B = 100.0, 0.1  # the small pair's camera: 4 px of disparity is 2.5 m
CAMERA = ["--focal", F, "--baseline", B]


def read_bag(path: Path) -> dict[str, list]:
    """``{topic: [(msgtype, bag time ns, message)]}`` of a bag, read with rosbags."""
    from rosbags.highlevel import AnyReader

    found: dict[str, list] = {}
    with AnyReader([path]) as reader:
        for connection, time, raw in reader.messages():
            found.setdefault(connection.topic, []).append(
                (connection.msgtype, time, reader.deserialize(raw, connection.msgtype)))
    return found


def image_array(msg) -> np.ndarray:
    """A 32FC1 or rgb8 sensor_msgs/Image as (H, W) float32 or (H, W, 3) uint8."""
    dtype, channels = (np.dtype("<f4"), 1) if msg.encoding == "32FC1" else (np.dtype("u1"), 3)
    assert msg.step == msg.width * channels * dtype.itemsize and not msg.is_bigendian
    array = np.frombuffer(np.asarray(msg.data, np.uint8).tobytes(), dtype)
    return array.reshape((msg.height, msg.width, channels)[:3 if channels == 3 else 2])


def cloud_array(msg) -> np.ndarray:
    """A PointCloud2 of float32 fields as a structured array (rgb as uint32 bits)."""
    names = [f.name for f in msg.fields]
    assert all(f.datatype == 7 and f.offset == 4 * i for i, f in enumerate(msg.fields))
    dtype = np.dtype([(n, "<u4" if n == "rgb" else "<f4") for n in names])
    assert msg.point_step == dtype.itemsize and msg.height == 1 and msg.is_dense
    return np.frombuffer(np.asarray(msg.data, np.uint8).tobytes(), dtype)


# -- --depth-format, rect/, camera_info.yaml ---------------------------------------------------
def test_depth_formats_agree_with_the_disparity(measured, run_lsn, model_args, small_pair,
                                                tmp_path):
    """kitti (m x 256), mm16 (16UC1 mm) and m32 (32FC1 TIFF, NaN = no value) hold the same
    depth, f B / D of the written disparity, each within its quantisation; depth_sigma/ is
    written alike; rect/ is the left image and camera_info.yaml its camera."""
    depth = {}
    for form in ("kitti", "mm16", "m32"):
        out = tmp_path / form
        code, text, err = run_lsn("infer", *small_pair, *CAMERA, "--depth-format", form,
                                  "--out", out, *model_args)
        assert code == 0, err
        suffix = ".tiff" if form == "m32" else ".png"
        assert f"depth/left{suffix}" in text and (out / "depth_sigma" / f"left{suffix}").is_file()
        raw = read_raw_image(out / "depth" / f"left{suffix}")
        assert raw.dtype == (np.float32 if form == "m32" else np.uint16), form
        depth[form] = raw
    d = read_disparity_png(tmp_path / "kitti" / "disparity" / "left.png")
    valid = d > 0
    assert valid.mean() > 0.9
    kitti = read_depth_png(tmp_path / "kitti" / "depth" / "left.png")
    mm = depth["mm16"].astype(np.float64) / 1000
    m32 = depth["m32"].astype(np.float64)
    assert np.isnan(m32[~valid]).all() and (mm[~valid] == 0).all()
    np.testing.assert_allclose(m32[valid], F * B / d[valid], rtol=1e-3)  # d: 1/256 px steps
    assert np.abs(kitti[valid] - m32[valid]).max() <= 0.5 / 256 + 1e-6
    assert np.abs(mm[valid] - m32[valid]).max() <= 0.5e-3 + 1e-6
    sigma_kitti = read_depth_png(tmp_path / "kitti" / "depth_sigma" / "left.png")
    sigma_m32 = read_raw_image(tmp_path / "m32" / "depth_sigma" / "left.tiff")
    assert np.abs(sigma_kitti[valid] - sigma_m32[valid]).max() <= 0.5 / 256 + 1e-6

    rect = read_raw_image(tmp_path / "kitti" / "rect" / "left.png")
    assert np.array_equal(rect, to_uint8(read_image(small_pair[0])))
    yaml = require_module("yaml", "rig")
    info = yaml.safe_load((tmp_path / "kitti" / "camera_info.yaml").read_text())
    assert (info["image_width"], info["image_height"]) == (64, 48)
    assert info["camera_matrix"]["data"] == [F, 0, 31.5, 0, F, 23.5, 0, 0, 1]  # the centre
    assert info["projection_matrix"]["data"] == [F, 0, 31.5, 0, 0, F, 23.5, 0, 0, 0, 1, 0]
    assert info["distortion_model"] == "plumb_bob"
    assert info["distortion_coefficients"]["data"] == [0.0] * 5
    assert info["rectification_matrix"]["data"] == [1, 0, 0, 0, 1, 0, 0, 0, 1]
    assert not (tmp_path / "nocam").exists()
    code, _, err = run_lsn("infer", *small_pair, "--out", tmp_path / "nocam", *model_args)
    assert code == 0, err
    assert not (tmp_path / "nocam" / "camera_info.yaml").exists()   # no camera, no depth
    assert (tmp_path / "nocam" / "rect" / "left.png").is_file()


def test_mm16_saturates_at_65_m_and_counts(run_lsn, model_args, small_pair, tmp_path):
    """f B = 400: about 100 m, beyond a 16UC1 PNG's 65.535 m and within a KITTI PNG's
    255.996 m: mm16 writes 0 there and counts those pixels on the frame's and the last line."""
    camera = ["--focal", "1000", "--baseline", "0.4"]
    code, text, err = run_lsn("infer", *small_pair, *camera, "--depth-format", "mm16",
                              "--out", tmp_path / "mm", *model_args)
    assert code == 0, err
    d = read_disparity_png(tmp_path / "mm" / "disparity" / "left.png")
    mm = read_raw_image(tmp_path / "mm" / "depth" / "left.png")
    deep = int(((d > 0) & (mm == 0)).sum())
    assert deep > 0.5 * d.size and (mm[mm > 0] / 1000 <= MM_PNG_MAX).all()
    assert f", {deep} px beyond 65.535 m written as 0 in depth/" in text
    assert (f"warning: {deep} pixels in 1 of 1 frames had a depth beyond 65.535 m, the most "
            "a 16UC1 depth PNG (mm in 16 bits) holds") in err
    code, text, err = run_lsn("infer", *small_pair, *camera, "--out", tmp_path / "kitti",
                              *model_args)
    assert code == 0 and "beyond" not in text + err          # a KITTI PNG holds 100 m


def test_a_camera_per_frame_gets_its_own_camera_info(run_lsn, model_args, small_pair,
                                                     tmp_path):
    root = make_folder(tmp_path / "rig", small_pair, ["a", "b", "c"])
    (root / "calib").mkdir()
    for name, focal in (("a", 100.0), ("b", 120.0), ("c", 100.0)):
        write_calibration(root / "calib" / f"{name}.txt",
                          pinhole_calibration(focal, 0.1, (30.0, 20.0)))
    out = tmp_path / "out"
    code, _, err = run_lsn("infer", "--folder", root, "--out", out, *model_args)
    assert code == 0, err
    assert "data: [100.0, 0.0, 30.0," in (out / "camera_info.yaml").read_text()
    assert sorted(p.name for p in (out / "camera_info").iterdir()) == ["b.yaml"]
    assert "data: [120.0, 0.0, 30.0," in (out / "camera_info" / "b.yaml").read_text()


# -- --out-bag ---------------------------------------------------------------------------------
@pytest.mark.parametrize("confidence", [True, False])
def test_out_bag_of_a_folder_reads_back(confidence, run_lsn, model_args, small_pair, tmp_path,
                                        request):
    """Each frame's image, CameraInfo, depth, disparity, confidence and points, stamped by
    the frame's index at 10 Hz, equal to the files beside them within their quantisation;
    where lsn.fuse withholds the confidence (the tiny model's) no confidence topic nor
    field, said."""
    require_module("rosbags", "ros")
    if confidence:
        request.getfixturevalue("measured")
    root = make_folder(tmp_path / "rig", small_pair, ["a", "b", "c"])
    doffs = 2.0  # Middlebury's principal-point offset: ROS's disparity is D + doffs
    write_calibration(root / "calib.txt", pinhole_calibration(F, B, (30.0, 20.0), doffs=doffs))
    out, bag = tmp_path / "out", tmp_path / "out" / "fused.mcap"
    code, text, err = run_lsn("infer", "--folder", root, "--out", out, "--out-bag", bag,
                              "--pointcloud", *model_args)
    assert code == 0, err
    assert f"lsn infer: {str(bag)!r}: 3 frames on /lsn/camera_info" in text
    assert "stamped with each frame's index at 10 Hz" in text
    assert ("no confidence topic nor the points' confidence field" in text) is not confidence
    assert not list(tmp_path.glob("out/.*"))                 # the temporary bag folder is gone
    topics = read_bag(bag)
    want = {"/lsn/image_rect": "sensor_msgs/msg/Image",
            "/lsn/camera_info": "sensor_msgs/msg/CameraInfo",
            "/lsn/depth": "sensor_msgs/msg/Image",
            "/lsn/disparity": "stereo_msgs/msg/DisparityImage",
            "/lsn/points": "sensor_msgs/msg/PointCloud2"}
    if confidence:
        want["/lsn/confidence"] = "sensor_msgs/msg/Image"
    assert {t: {m[0] for m in ms} for t, ms in topics.items()} == {t: {m} for t, m in
                                                                   want.items()}
    for topic, messages in topics.items():
        assert [m[1] for m in messages] == [0, 100_000_000, 200_000_000], topic
        for (_, time, msg), name in zip(messages, "abc"):
            assert msg.header.frame_id == "lsn_left_rect"
            assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == time
    for i, name in enumerate("abc"):
        disparity = read_disparity_png(out / "disparity" / f"{name}.png")
        valid = disparity > 0
        depth = image_array(topics["/lsn/depth"][i][2])
        png = read_depth_png(out / "depth" / f"{name}.png")
        assert np.isnan(depth[~valid]).all() and not np.isnan(depth[valid]).any()
        assert np.abs(depth[valid] - png[valid]).max() <= 0.5 / 256 + 1e-5
        message = topics["/lsn/disparity"][i][2]
        shifted = image_array(message.image)
        assert (shifted[~valid] == -1).all() and message.min_disparity == 0
        assert np.abs(shifted[valid] - doffs - disparity[valid]).max() <= 0.5 / 256 + 1e-5
        assert np.allclose(F * B / shifted[valid], depth[valid], rtol=1e-5)  # Z = f t / d
        assert (message.f, message.t) == (np.float32(F), np.float32(B))
        assert np.array_equal(image_array(topics["/lsn/image_rect"][i][2]),
                              read_raw_image(out / "rect" / f"{name}.png"))
        info = topics["/lsn/camera_info"][i][2]
        assert (info.width, info.height, info.distortion_model) == (64, 48, "plumb_bob")
        np.testing.assert_array_equal(info.k, [F, 0, 30, 0, F, 20, 0, 0, 1])
        np.testing.assert_array_equal(info.p, [F, 0, 30, 0, 0, F, 20, 0, 0, 0, 1, 0])
        np.testing.assert_array_equal(info.r, np.eye(3).ravel())
        assert not np.any(info.d)
        cloud = cloud_array(topics["/lsn/points"][i][2])
        ply = read_ply(out / "pointcloud" / f"{name}.ply")
        xyz = np.column_stack([cloud["x"], cloud["y"], cloud["z"]])
        np.testing.assert_array_equal(xyz, ply["points"])          # the PLY's points
        rgb = np.column_stack([(cloud["rgb"] >> s) & 255 for s in (16, 8, 0)])
        np.testing.assert_array_equal(rgb, ply["colors"])
        assert ("confidence" in cloud.dtype.names) is confidence
        if confidence:
            np.testing.assert_array_equal(cloud["confidence"], ply["confidence"])
            c = image_array(topics["/lsn/confidence"][i][2])
            assert np.abs(c - read_confidence_png(out / "confidence" / f"{name}.png")).max() \
                <= 0.5 / 65535 + 1e-6


RECORDING = ["--left", "/cam/left/image_rect", "--right", "/cam/right/image_rect"]


def small_recording(path: Path, small_pair, stamps) -> Path:
    """A ROS 2 mcap bag of the small pair at each of ``stamps`` (int ns) on RECORDING's
    image topics (frame_id ``cam``, tests/ros_bags.header's)."""
    from ros_bags import image_msg, write_bag

    left, right = (to_uint8(read_image(p)) for p in small_pair)
    messages = []
    for stamp in stamps:
        messages += [(RECORDING[1], "sensor_msgs/msg/Image", stamp,
                      lambda ts, s=stamp: image_msg(ts, s, left)),
                     (RECORDING[3], "sensor_msgs/msg/Image", stamp,
                      lambda ts, s=stamp: image_msg(ts, s, right))]
    return write_bag(path, "ros2-mcap", messages)


def raw_bag(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    """``{topic: [(bag time ns, serialised message)]}`` of a bag, in time order."""
    from rosbags.highlevel import AnyReader

    found: dict[str, list] = {}
    with AnyReader([path]) as reader:
        for connection, time, raw in reader.messages():
            found.setdefault(connection.topic, []).append((time, bytes(raw)))
    return found


def test_out_bag_of_a_bag_carries_its_headers(run_lsn, model_args, small_pair, tmp_path):
    """A recording's frames are stamped with their left image's header stamp (exact ns) and
    frame_id; --overwrite makes every frame again into a new bag; a new --out-bag for a
    folder whose frames are done makes them again (the file has none of them)."""
    require_module("rosbags", "ros")
    stamps = [1_700_000_000_123_456_789, 1_700_000_000_223_456_789]
    recording = small_recording(tmp_path / "drive", small_pair, stamps)
    out, bag = tmp_path / "out", tmp_path / "fused.mcap"
    args = ["infer", "--bag", recording, *RECORDING, *CAMERA, "--out", out, *model_args]
    code, text, err = run_lsn(*args, "--out-bag", bag)
    assert code == 0, err
    assert "stamped with each frame's left image header" in text
    topics = read_bag(bag)
    for topic, found in topics.items():
        assert [m[1] for m in found] == stamps, topic
        for (_, time, msg) in found:
            assert msg.header.frame_id == "cam"                  # tests/ros_bags.header's
            assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == time
    depth = image_array(topics["/lsn/depth"][0][2])
    png = read_depth_png(out / "depth" / f"{stamps[0]}.png")
    there = png > 0
    assert there.mean() > 0.9 and np.abs(depth[there] - png[there]).max() <= 0.5 / 256 + 1e-5

    code, text, err = run_lsn(*args, "--out-bag", bag, "--overwrite")
    assert code == 0, err
    assert "[2/2]" in text and [m[1] for m in read_bag(bag)["/lsn/depth"]] == stamps
    (out / "disparity" / f"{stamps[1]}.png").unlink()
    again = tmp_path / "again.mcap"
    code, text, err = run_lsn(*args, "--out-bag", again)
    assert code == 0, err
    assert f"--out-bag: 1 of the 1 frames done before are not in {str(again)!r}: made " \
        "again" in text and "[2/2]" in text
    assert [m[1] for m in read_bag(again)["/lsn/depth"]] == stamps


def test_a_resumed_run_carries_its_earlier_bags_frames(run_lsn, model_args, small_pair,
                                                       tmp_path, monkeypatch):
    """Ctrl-C in the second of three frames leaves a bag of the first; the run again makes
    only the two others (lsn.fuse twice) and its bag holds every frame once, each message
    byte for byte a fresh whole run's."""
    require_module("rosbags", "ros")
    from lsn.commands import infer

    stamps = [1_700_000_000_000_000_000 + i * 100_000_000 for i in range(3)]
    recording = small_recording(tmp_path / "drive", small_pair, stamps)
    fuse, calls, stop = infer._fuse, [], {2}

    def counted(*args, **kwargs):
        calls.append(1)
        if len(calls) in stop:
            raise KeyboardInterrupt
        return fuse(*args, **kwargs)

    def run(out, bag):
        calls.clear()
        return run_lsn("infer", "--bag", recording, *RECORDING, *CAMERA, "--out", out,
                       "--out-bag", bag, *model_args)

    monkeypatch.setattr(infer, "_fuse", counted)
    out, bag = tmp_path / "out", tmp_path / "out" / "fused.mcap"
    code, _, err = run(out, bag)
    assert code == 130, err
    assert "a rerun adds the others" in err
    assert [time for time, _ in raw_bag(bag)["/lsn/depth"]] == stamps[:1]
    stop.clear()
    code, text, err = run(out, bag)
    assert code == 0, err
    assert len(calls) == 2 and "1 of 3 frames already have all their outputs" in text
    assert f"lsn infer: {str(bag)!r}: 3 frames on" in text
    code, _, err = run(tmp_path / "fresh", tmp_path / "fresh.mcap")
    assert code == 0 and len(calls) == 3, err
    resumed, fresh = raw_bag(bag), raw_bag(tmp_path / "fresh.mcap")
    assert sorted(resumed) == sorted(fresh) and len(resumed) == 5  # no confidence: withheld
    for topic, messages in resumed.items():
        assert [time for time, _ in messages] == stamps, topic      # each frame once
        assert messages == fresh[topic], topic
    assert not list(tmp_path.glob("out/.*"))                 # the temporary bag folder is gone


def lsn_bag(path: Path, stamp: int, image: np.ndarray) -> Path:
    """A bag of lsn.recordings.writer of one frame at ``stamp`` ns with ``image``."""
    from lsn.recordings.writer import BagWriter, RectifiedCamera

    height, width = image.shape[:2]
    writer = BagWriter(path, "cam")
    writer.write_frame(stamp, RectifiedCamera(width, height, ((F, 0, 30), (0, F, 20), (0, 0, 1))),
                       image=image, depth=np.ones((height, width)),
                       disparity=np.full((height, width), F * B), focal=F, baseline=B,
                       doffs=0.0, confidence=None, points=np.zeros((0, 3)),
                       colors=np.zeros((0, 3), np.uint8), point_confidence=None)
    writer.close()
    return path


def test_an_out_bag_of_another_run_is_refused(run_lsn, model_args, small_pair, tmp_path):
    """--out-bag on a file that is not this run's earlier bag (not a bag; a frame at a
    stamp the run has not; another image at a frame's stamp) is refused before any frame,
    in one line, the file left as it was."""
    require_module("rosbags", "ros")
    stamp = 1_700_000_000_000_000_000
    recording = small_recording(tmp_path / "drive", small_pair, [stamp])
    args = ["infer", "--bag", recording, *RECORDING, *CAMERA, "--out", tmp_path / "out",
            *model_args]
    code, _, err = run_lsn(*args)
    assert code == 0, err
    rect = read_raw_image(tmp_path / "out" / "rect" / f"{stamp}.png")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a bag")
    for path, fragments in [
            (junk, ["is not a ROS 2 bag"]),
            (lsn_bag(tmp_path / "other.mcap", stamp + 1, rect),
             ["is not this run's earlier bag", f"1 frames at stamp {stamp + 1} ns, this run "
              "makes 0"]),
            (lsn_bag(tmp_path / "image.mcap", stamp, rect[::-1].copy()),
             ["is not this run's earlier bag", f"is not frame '{stamp}''s rect/{stamp}.png"])]:
        before = path.read_bytes()
        assert_one_line_error(run_lsn(*args, "--out-bag", path), "--out-bag", str(path),
                              *fragments, "--overwrite replaces it")
        assert path.read_bytes() == before


def test_out_bag_options_are_checked(run_lsn, model_args, small_pair, tmp_path):
    assert_one_line_error(run_lsn("infer", *small_pair, *CAMERA, "--out-bag",
                                  tmp_path / "a.bag", *model_args),
                          "--out-bag", "ending in .mcap", "a.bag")
    assert_one_line_error(run_lsn("infer", *small_pair, "--out-bag", tmp_path / "a.mcap",
                                  *model_args), "--out-bag", "focal length and baseline")
    (tmp_path / "old.mcap").write_bytes(b"")
    assert_one_line_error(run_lsn("infer", *small_pair, *CAMERA, "--out-bag",
                                  tmp_path / "old.mcap", *model_args),
                          "--out-bag", "old.mcap", "exists", "--overwrite")
    with pytest.raises(SystemExit) as info:                 # argparse's choices
        run_lsn("infer", *small_pair, "--depth-format", "mm", *model_args)
    assert info.value.code == 2


# -- the run manifest, lsn-run.json -------------------------------------------------------------
def test_a_rerun_with_other_options_is_refused(run_lsn, model_args, small_pair, tmp_path):
    """The issue's case: a folder made with the defaults, run again with --classical sgbm
    and --min-confidence 0.5, refused in one line naming both (not every frame skipped as
    done); the same options resume; --overwrite makes everything again and records it."""
    root = make_folder(tmp_path / "rig", small_pair, ["a", "b", "c"])
    out = tmp_path / "out"
    args = ["infer", "--folder", root, "--out", out, *model_args]
    code, _, err = run_lsn(*args)
    assert code == 0, err
    manifest = json.loads((out / "lsn-run.json").read_text())
    from lsn import __version__

    assert manifest["lsn"] == __version__ and len(manifest["network_sha256"]) == 64
    options = manifest["options"]
    assert options["--classical"] == "census-sgm" and options["--folder"] == str(root)
    assert options["--checkpoint"] == str(Path(model_args[3]).resolve())
    assert not {"--out", "--threads", "--device", "--overwrite", "--out-bag"} & set(options)
    assert_one_line_error(run_lsn(*args, "--classical", "sgbm", "--min-confidence", "0.5"),
                          f"--out {str(out)!r}: its frames were made otherwise (lsn-run.json)",
                          "--classical census-sgm (this run: sgbm)",
                          "--min-confidence 0.0 (this run: 0.5)", "--overwrite")
    (out / "color" / "b.png").unlink()
    code, text, err = run_lsn(*args)                         # the same options: resumed
    assert code == 0, err
    assert "2 of 3 frames already have all their outputs" in text and "[1/1] b" in text
    code, text, err = run_lsn(*args, "--classical", "sgbm", "--overwrite")
    assert code == 0 and "[3/3] c" in text, err
    assert json.loads((out / "lsn-run.json").read_text())["options"]["--classical"] == "sgbm"
    code, text, err = run_lsn(*args, "--classical", "sgbm")
    assert code == 0 and "3 of 3 frames already have all their outputs" in text, err
    # another folder's frames would be named alike: refused too
    other = make_folder(tmp_path / "other", small_pair, ["a"])
    assert_one_line_error(run_lsn("infer", "--folder", other, "--out", out, "--classical",
                                  "sgbm", *model_args), "--folder", "(this run: ")


def test_other_weights_are_refused_at_the_first_frame(run_lsn, model_args, small_pair, tmp_path,
                                                      tiny):
    """The same --checkpoint path with other weights in it: refused by the weights' sha256
    before the frame is written."""
    from lsn.build import model_spec
    from lsn.checkpoint import save_checkpoint

    root = make_folder(tmp_path / "rig", small_pair, ["a", "b"])
    weights = tmp_path / "weights.pt"
    weights.write_bytes(tiny["checkpoint"].read_bytes())
    args = ["infer", "--folder", root, "--out", tmp_path / "out", "--model", tiny["spec"],
            "--checkpoint", weights, "--threads", "1"]
    code, _, err = run_lsn(*args)
    assert code == 0, err
    (tmp_path / "out" / "disparity" / "b.png").unlink()
    save_checkpoint(weights, model=tiny_net(TINY, seed=1), spec=model_spec(TINY))
    code, _, err = run_lsn(*args)
    assert code == 2
    line = err.strip().splitlines()[-1]
    assert "its frames were made otherwise" in line and "network weights sha256" in line
    assert not (tmp_path / "out" / "disparity" / "b.png").exists()


def test_outputs_without_a_manifest_are_refused(run_lsn, model_args, small_pair, tmp_path):
    out = tmp_path / "out"
    code, _, err = run_lsn("infer", *small_pair, "--out", out, *model_args)
    assert code == 0, err
    (out / "lsn-run.json").unlink()                      # as lsn wrote folders before
    assert_one_line_error(run_lsn("infer", *small_pair, "--out", out, *model_args),
                          "holds outputs but no lsn-run.json", "--overwrite")
    (out / "lsn-run.json").write_text("{not json")
    assert_one_line_error(run_lsn("infer", *small_pair, "--out", out, *model_args),
                          "is not an lsn run manifest", "--overwrite")
    code, _, err = run_lsn("infer", *small_pair, "--out", out, "--overwrite", *model_args)
    assert code == 0, err
    assert json.loads((out / "lsn-run.json").read_text())["options"]["--scale"] == 1.0
    # a single pair's own files are not options: another pair joins the folder
    code, _, err = run_lsn("infer", small_pair[1], small_pair[0], "--out", out, *model_args)
    assert code == 0, err
    assert (out / "disparity" / "right.png").is_file()


def test_stale_bag_folders_of_dead_processes_are_removed(tmp_path):
    """A killed run's temporary bag folder (``.NAME.PID.N.bag-tmp``) goes; a running
    process's and what is not one stay."""
    import os
    import subprocess
    import sys

    from lsn.recordings.writer import remove_stale_bags

    dead = int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                              capture_output=True, text=True, check=True).stdout)
    names = [f".fused.mcap.{dead}.0.bag-tmp", f".fused.mcap.{os.getpid()}.0.bag-tmp",
             ".fused.mcap.notes.bag-tmp"]
    for name in names:
        (tmp_path / name).mkdir()
    assert remove_stale_bags(tmp_path / "fused.mcap") == [tmp_path / names[0]]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names[1:])
