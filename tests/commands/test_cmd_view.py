"""``lsn view``: an ``lsn infer`` output folder logged to a Rerun recording (``--save``), read
back with rerun's own reader; the Lidar points lsn.fuse kept and dropped, as ``lsn infer``
writes them (``lidar/``) and as they are gathered to be logged (without rerun); the refusals
(no rerun-sdk, not an output folder, --frames)."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from conftest import assert_one_line_error, make_folder

from lsn.commands.outputs import read_lidar_points
from lsn.commands.view import frame_names, read_depth, read_frames
from lsn.io import write_depth_mm_png, write_depth_png, write_depth_tiff, write_disparity_png
from lsn.viewer import ENTITIES, ViewFrame, lidar_logs
from lsn.viewer.rerun_log import DROPPED_COLOR, KEPT_COLOR

CAMERA = ["--focal", "100", "--baseline", "0.1"]


def read_rrd(path):
    """``{entity path: {timeline: [values]}}`` of the recording in ``path``, with rerun
    (timestamps as ns)."""
    from rerun.chunk import RrdReader

    found: dict[str, dict[str, list]] = {}
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        times = found.setdefault(chunk.entity_path, {})
        for timeline in chunk.timeline_names:
            values = batch.column(timeline).to_numpy(zero_copy_only=False)  # or datetime64
            times.setdefault(timeline, []).extend(values.astype(np.int64).tolist())
    return found


@pytest.fixture
def rerun_sdk():
    """Skip without rerun-sdk (the ``view`` extra: not installed in CI, a 187 MB wheel) or
    with one too old for :func:`read_rrd`."""
    return pytest.importorskip("rerun.chunk", reason="rerun-sdk (its reader: rerun.chunk): "
                               "pip install 'lsn[view]'")


@pytest.fixture
def out(tmp_path, small_pair, model_args, run_lsn, measured):
    """An ``lsn infer --folder`` output of three frames, with its point clouds and
    confidence (the tiny model's, given within ``measured``)."""
    root = make_folder(tmp_path / "pairs", small_pair, ["a", "b", "c"])
    out = tmp_path / "out"
    code, _, err = run_lsn("infer", "--folder", root, "--out", out, "--pointcloud", *CAMERA,
                           *model_args)
    assert code == 0, err
    return out


@pytest.fixture
def lidar_out(tmp_path, small_pair, model_args, run_lsn, monkeypatch):
    """An ``lsn infer`` output of the small pair (its frame ``left``) with a Lidar disparity
    PNG, half its points at the pair's 4 px and half 10 px off, and lsn.fuse's FuseResult
    of it."""
    from lsn.commands import infer

    lidar = np.zeros((48, 64), np.float32)
    lidar[::5, ::5] = 4.0
    lidar[2::5, 2::5] = 14.0
    write_disparity_png(tmp_path / "lidar.png", lidar)
    fuse, results = infer._fuse, []

    def kept(*args, **kwargs):
        results.append(fuse(*args, **kwargs))
        return results[-1]

    monkeypatch.setattr(infer, "_fuse", kept)
    out = tmp_path / "lidar_out"
    code, _, err = run_lsn("infer", *small_pair, "--lidar", tmp_path / "lidar.png", *CAMERA,
                           "--out", out, *model_args)
    assert code == 0, err
    return out, results[0]


def test_infer_writes_the_lidar_points_kept_and_dropped(lidar_out):
    """lidar/NAME.npz: lsn.fuse's Lidar in the left view and what its Verify test kept,
    exactly, each point's pixel (u, v) in row-major order and its 3D point (the small pair's
    camera, principal point at the image centre)."""
    out, result = lidar_out
    stored = read_lidar_points(out / "lidar" / "left.npz")
    rows, cols = np.nonzero(result.lidar_left > 0)
    assert len(rows) == 2 * 10 * 13 and set(result.lidar_left[rows, cols]) == {4.0, 14.0}
    assert {k: v.dtype for k, v in stored.items()} == {
        "pixels": np.int32, "disparity": np.float32, "kept": bool, "points": np.float32}
    np.testing.assert_array_equal(stored["pixels"], np.stack([cols, rows], axis=1))
    np.testing.assert_array_equal(stored["disparity"], result.lidar_left[rows, cols])
    np.testing.assert_array_equal(stored["kept"], result.kept_left[rows, cols])
    assert 0 < stored["kept"].sum() < len(rows)               # some kept, some dropped
    z = 100.0 * 0.1 / stored["disparity"]
    np.testing.assert_allclose(stored["points"], np.stack(
        [(cols - 31.5) * z / 100.0, (rows - 23.5) * z / 100.0, z], axis=1), rtol=1e-6)


def test_the_lidar_points_are_gathered_green_kept_red_dropped(lidar_out):
    """What lsn view logs of a frame's Lidar (no rerun needed): the kept points green and
    the dropped red, at their pixels' centres in the image and at their 3D points."""
    out, _ = lidar_out
    stored = read_lidar_points(out / "lidar" / "left.npz")
    kept = stored["kept"]
    (frame,) = read_frames(out, [("left", None)], {})
    logs = lidar_logs(frame)
    assert set(logs) == {"lidar_kept_image", "lidar_dropped_image", "lidar_kept",
                         "lidar_dropped"} <= set(ENTITIES)
    for name, chosen, color in (("kept", kept, KEPT_COLOR), ("dropped", ~kept, DROPPED_COLOR)):
        pixels, colors = logs[f"lidar_{name}_image"]
        np.testing.assert_array_equal(pixels, stored["pixels"][chosen] + 0.5)
        points, colors_3d = logs[f"lidar_{name}"]
        np.testing.assert_array_equal(points, stored["points"][chosen])
        for c in (colors, colors_3d):
            assert c.dtype == np.uint8 and (c == color).all() and len(c) == chosen.sum()


def test_lidar_points_without_a_depth_are_only_in_the_image():
    """A point without a depth (NaN) is left out in 3D; without points (no camera) only the
    image's sets; an empty set is there, empty; no Lidar: nothing."""
    lidar = {"pixels": np.array([[1, 2], [3, 4]], np.int32), "kept": np.array([True, True]),
             "disparity": np.array([4.0, 0.5], np.float32),
             "points": np.array([[0.0, 0.1, 2.5], [np.nan, np.nan, np.nan]], np.float32)}
    logs = lidar_logs(ViewFrame("a", 0, lidar=lidar))
    np.testing.assert_array_equal(logs["lidar_kept"][0], lidar["points"][:1])
    np.testing.assert_array_equal(logs["lidar_kept_image"][0], [[1.5, 2.5], [3.5, 4.5]])
    assert logs["lidar_dropped"][0].shape == (0, 3)
    assert logs["lidar_dropped_image"][0].shape == (0, 2)
    del lidar["points"]
    assert set(lidar_logs(ViewFrame("a", 0, lidar=lidar))) == {"lidar_kept_image",
                                                               "lidar_dropped_image"}
    assert lidar_logs(ViewFrame("a", 0)) == {}


def test_view_logs_the_lidar_points(rerun_sdk, lidar_out, tmp_path, run_lsn):
    out, _ = lidar_out
    code, text, err = run_lsn("view", out, "--save", tmp_path / "lidar.rrd")
    assert code == 0, err
    assert "lidar" in text
    logged = read_rrd(tmp_path / "lidar.rrd")
    for part in ("lidar_kept_image", "lidar_dropped_image", "lidar_kept", "lidar_dropped"):
        assert logged["/" + ENTITIES[part]]["frame"] == [0], part


def test_view_saves_every_frame_on_the_frame_timeline(rerun_sdk, out, tmp_path, run_lsn):
    rrd = tmp_path / "view.rrd"
    code, text, err = run_lsn("view", out, "--save", rrd)
    assert code == 0, err
    assert f"lsn view: 3 frames of {str(out)!r}" in text and repr(str(rrd)) in text
    logged = read_rrd(rrd)
    for part in ("pinhole", "rgb", "depth", "confidence", "points", "disparity_color"):
        entity = "/" + ENTITIES[part]
        assert entity in logged, (part, sorted(logged))
        assert sorted(set(logged[entity]["frame"])) == [0, 1, 2], part
    assert "stamp" not in logged["/" + ENTITIES["depth"]]      # files carry no time

    code, text, err = run_lsn("view", out, "--save", rrd, "--frames", "2")
    assert code == 0, err
    assert sorted(set(read_rrd(rrd)["/" + ENTITIES["points"]]["frame"])) == [0, 1]


def test_a_recordings_folder_is_on_the_stamp_timeline(rerun_sdk, out, tmp_path, run_lsn):
    """A folder of ``lsn infer --bag`` (its manifest names the bag), frames named by stamp:
    ordered and timed by their stamps."""
    stamps = {"a": 3_000_000_000, "b": 1_000_000_000, "c": 2_000_000_000}
    for path in list(out.glob("*/*.*")):
        path.rename(path.with_name(f"{stamps[path.stem]}{path.suffix}"))
    manifest = json.loads((out / "lsn-run.json").read_text())
    manifest["options"]["--bag"] = str(tmp_path / "run.mcap")
    (out / "lsn-run.json").write_text(json.dumps(manifest))
    code, text, err = run_lsn("view", out, "--save", tmp_path / "view.rrd")
    assert code == 0, err
    assert "on the stamp and frame timeline" in text
    points = read_rrd(tmp_path / "view.rrd")["/" + ENTITIES["points"]]
    assert points["stamp"] == sorted(stamps.values()) and points["frame"] == [0, 1, 2]


def test_a_recordings_frames_are_timed_by_their_stamp(tmp_path):
    for name in ("200", "100", "bag2/150", "notes"):
        path = tmp_path / "disparity" / f"{name}.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"")
    assert frame_names(tmp_path, recording=True) == [("100", 100), ("bag2/150", 150),
                                                     ("200", 200)]
    assert [n for n, _ in frame_names(tmp_path, recording=False)] == ["100", "200",
                                                                      "bag2/150", "notes"]


def test_stamped_frames_are_logged_at_their_time_a_recording_each(rerun_sdk, tmp_path):
    from lsn.viewer import ViewFrame, log_frames

    stamps = [1_700_000_000_123_456_789, 1_700_000_000_223_456_789]
    frames = [ViewFrame(f"{recording}/{s}", i, recording, s,
                        depth=np.full((4, 6), 2.5, np.float32),
                        K=np.array([[5.0, 0, 3], [0, 5, 2], [0, 0, 1]]), size=(6, 4))
              for i, (recording, s) in enumerate([("drive 1", stamps[0]), ("drive 1", stamps[1]),
                                                  ("drive2", stamps[0])])]
    assert log_frames(frames, tmp_path / "v.rrd") == 3
    logged = read_rrd(tmp_path / "v.rrd")
    depth = logged["/drive\\ 1/" + ENTITIES["depth"]]              # a recording each
    assert depth["stamp"] == stamps and depth["frame"] == [0, 1]
    assert logged["/drive2/" + ENTITIES["depth"]]["stamp"] == stamps[:1]


def test_view_without_rerun_says_how_to_install_it(out, run_lsn, monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)               # import rerun fails
    assert_one_line_error(run_lsn("view", out), "rerun-sdk", "pip install 'lsn[view]'")


def test_view_refusals_name_the_argument(tmp_path, run_lsn, monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", np)                 # rerun "installed"
    assert_one_line_error(run_lsn("view", tmp_path / "nowhere"), "OUT", "nowhere",
                          "no such folder")
    assert_one_line_error(run_lsn("view", tmp_path), "OUT", "no frame of lsn infer")
    assert_one_line_error(run_lsn("view", tmp_path, "--frames", "0"), "--frames", "got 0")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="DISPLAY is X11's and Wayland's")
def test_view_without_a_display_names_save(tmp_path, run_lsn, monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", np)                 # rerun "installed"
    for variable in ("DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(variable, raising=False)
    (tmp_path / "disparity").mkdir()
    (tmp_path / "disparity" / "a.png").write_bytes(b"")
    assert_one_line_error(run_lsn("view", tmp_path), "--save", "no display")


@pytest.mark.parametrize("depth_format, write, suffix, step", [
    ("kitti", write_depth_png, ".png", 1 / 256), ("mm16", write_depth_mm_png, ".png", 1e-3),
    ("m32", write_depth_tiff, ".tiff", 1e-6)])
def test_depth_is_read_in_metres_whatever_its_format(tmp_path, depth_format, write, suffix,
                                                     step):
    depth = np.array([[0.0, 1.2345], [12.5, 40.0]], np.float32)
    write(tmp_path / f"d{suffix}", depth)
    read = np.nan_to_num(read_depth(tmp_path / f"d{suffix}", depth_format))
    assert read.dtype == np.float32 and np.abs(read - depth).max() <= step / 2 + 1e-6
