"""``lsn infer`` over several recordings (issue 40, item 5): ``--bag A B ...`` and ``--folder
D1 D2 ...`` into one folder name their frames ``RECORDING/NAME``, each bag opened once; a later
run adds recordings to such a folder; ``--shard I/N`` splits a run between processes, and
``--ray`` between a Ray cluster's workers, the outputs those of one run."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import cv2
import pytest
from shared_data import require_module

from conftest import assert_one_line_error, make_folder
from ros_bags import image_msg, write_bag

LEFT, RIGHT = "/stereo/left/image_raw", "/stereo/right/image_raw"
TOPICS = ["--left", LEFT, "--right", RIGHT]
STAMPS = (1.0, 1.1, 1.2)
KINDS = ("disparity", "color", "rect")  # no camera: no depth; the tiny model: no confidence


def stereo_bag(path, kind, small_pair, stamps=STAMPS):
    """A bag of ``kind`` (ros_bags.KINDS) holding ``small_pair`` at each of ``stamps`` (s),
    the right image 1 ms after the left, no Lidar and no CameraInfo."""
    left, right = (cv2.imread(str(p))[..., ::-1].copy() for p in small_pair)
    messages = []
    for stamp in stamps:
        messages += [(LEFT, "sensor_msgs/msg/Image", stamp,
                      lambda ts, s=stamp: image_msg(ts, s, left)),
                     (RIGHT, "sensor_msgs/msg/Image", stamp + 0.001,
                      lambda ts, s=stamp + 0.001: image_msg(ts, s, right))]
    return write_bag(path, kind, messages)


def outputs(out):
    """``{"KIND/RELATIVE NAME": bytes}`` of every frame output under ``out``."""
    return {str(p.relative_to(out)): p.read_bytes() for kind in KINDS
            for p in sorted((out / kind).rglob("*.png"))}


def names(stamps=STAMPS):
    return [str(round(s * 1e9)) for s in stamps]


@pytest.fixture
def bags(tmp_path, small_pair):
    """Two bags, an mcap one (``drive_a``, a ROS 2 folder) and a ROS 1 one (``drive_b.bag``),
    their frames at other stamps."""
    return (stereo_bag(tmp_path / "drive_a", "ros2-mcap", small_pair),
            stereo_bag(tmp_path / "drive_b.bag", "ros1", small_pair, (2.0, 2.1)))


def test_two_bags_into_one_folder(run_lsn, model_args, bags, tmp_path, monkeypatch):
    """Frames named BAG/STAMP, each the frame a one-bag run makes; each bag opened once for
    its pairing and all its frames' reads, whatever its frames."""
    from lsn.recordings import bag as bag_module

    opened = []
    rosbags = bag_module._rosbags

    def counted():
        reader = rosbags()

        def opening(paths):
            opened.append(paths[0].name)
            return reader(paths)
        return opening

    monkeypatch.setattr(bag_module, "_rosbags", counted)
    out = tmp_path / "out"
    code, text, err = run_lsn("infer", "--bag", *bags, *TOPICS, "--out", out, *model_args)
    assert code == 0, err
    # drive_a's 3 frames and drive_b's 2 are read from the bag opened to pair them (once a
    # frame before); lsn.recordings.calibration's CameraInfo and tf pass opens it once more
    assert opened.count("drive_a") == opened.count("drive_b.bag") <= 2, opened
    got = outputs(out)
    want = [f"{kind}/{bag}/{name}.png" for kind in KINDS
            for bag, stamps in (("drive_a", STAMPS), ("drive_b", (2.0, 2.1)))
            for name in names(stamps)]
    assert sorted(got) == sorted(want)
    assert "[5/5] drive_b/2100000000:" in text
    manifest = json.loads((out / "lsn-run.json").read_text())
    assert manifest["options"]["--bag"] == sorted(str(b.resolve()) for b in bags)
    single = tmp_path / "single"
    code, _, err = run_lsn("infer", "--bag", bags[1], *TOPICS, "--out", single, *model_args)
    assert code == 0, err
    for key, data in outputs(single).items():  # one bag: named by the stamp alone, as before
        kind, name = key.split("/")
        if kind == "disparity":
            assert got[f"{kind}/drive_b/{name}"] == data
    # again: all done, nothing redone
    code, text, err = run_lsn("infer", "--bag", *bags, *TOPICS, "--out", out, *model_args)
    assert code == 0 and "5 of 5 frames already have all their outputs" in text, err


def test_a_later_run_adds_a_bag(run_lsn, model_args, bags, tmp_path, small_pair):
    """A folder of several bags takes another, alone, into its own subfolder (the manifest
    then lists the three); a folder of one bag refuses a second one; two bags of one name
    are refused; a stale temporary in a bag's subfolder is removed."""
    out = tmp_path / "out"
    code, _, err = run_lsn("infer", "--bag", *bags, *TOPICS, "--out", out, *model_args)
    assert code == 0, err
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    stale = out / "disparity" / "drive_a" / f".x.png.{int(dead.stdout)}.0.tmp"
    stale.write_bytes(b"half")
    third = stereo_bag(tmp_path / "drive_c", "ros2-mcap", small_pair, (3.0,))
    code, text, err = run_lsn("infer", "--bag", third, *TOPICS, "--out", out, *model_args)
    assert code == 0, err
    assert not stale.exists()
    assert (out / "disparity" / "drive_c" / "3000000000.png").is_file()
    recorded = json.loads((out / "lsn-run.json").read_text())["options"]["--bag"]
    assert recorded == sorted(str(b.resolve()) for b in (*bags, third))
    # a folder of one bag: its frames are named by stamp alone, another bag is refused
    flat = tmp_path / "flat"
    code, _, err = run_lsn("infer", "--bag", bags[0], *TOPICS, "--out", flat, *model_args)
    assert code == 0, err
    assert_one_line_error(
        run_lsn("infer", "--bag", bags[1], *TOPICS, "--out", flat, *model_args),
        f"lsn infer: error: --out {str(flat)!r}: its frames were made otherwise",
        f"--bag {bags[0].resolve()} (this run: {bags[1].resolve()}): the frames of one "
        "recording are named without it")
    os.makedirs(tmp_path / "other")
    twin = stereo_bag(tmp_path / "other" / "drive_b.bag", "ros1", small_pair, (4.0,))
    assert_one_line_error(
        run_lsn("infer", "--bag", bags[1], twin, *TOPICS, "--out", tmp_path / "twins",
                *model_args),
        "lsn infer: error: --bag: the recordings", "have one name, 'drive_b'")


def test_shards_make_the_run(run_lsn, model_args, bags, tmp_path):
    """--shard 0/2 and 1/2 into one folder: the outputs of one run, each frame once."""
    whole, split = tmp_path / "whole", tmp_path / "split"
    code, _, err = run_lsn("infer", "--bag", *bags, *TOPICS, "--out", whole, *model_args)
    assert code == 0, err
    made = []
    for shard in ("1/2", "0/2"):
        code, text, err = run_lsn("infer", "--bag", *bags, *TOPICS, "--out", split,
                                  "--shard", shard, *model_args)
        assert code == 0, err
        assert f"--shard {shard}: frames" in text
        made.append(text.count(" frames/s -> "))
    assert made == [2, 3] and "already have" not in text  # the shards share no frame
    assert outputs(split) == outputs(whole)


def test_several_folders(run_lsn, model_args, small_pair, tmp_path):
    one = make_folder(tmp_path / "rig1", small_pair, ["a", "b"])
    two = make_folder(tmp_path / "rig2", small_pair, ["a"])
    out = tmp_path / "out"
    code, _, err = run_lsn("infer", "--folder", two, one, "--out", out, "--shard", "0/1",
                           *model_args)
    assert code == 0, err
    assert sorted(p for p in outputs(out) if p.startswith("disparity/")) == [
        "disparity/rig1/a.png", "disparity/rig1/b.png", "disparity/rig2/a.png"]


def test_shard_is_checked(run_lsn, model_args, small_pair, bags, tmp_path):
    for bad in ("2/2", "1", "a/3", "1/0"):
        assert_one_line_error(
            run_lsn("infer", "--bag", *bags, *TOPICS, "--shard", bad, "--out", tmp_path / "o",
                    *model_args),
            "lsn infer: error: --shard: expected I/N, two whole numbers with 0 <= I < N",
            f"got {bad!r}")
    assert_one_line_error(
        run_lsn("infer", *small_pair, "--shard", "0/2", "--out", tmp_path / "o", *model_args),
        "lsn infer: error: --shard 0/2: of the frames of --folder or --bag, not of one pair")
    assert_one_line_error(
        run_lsn("infer", "--bag", *bags, *TOPICS, "--shard", "0/2", "--out", tmp_path / "o",
                "--out-bag", tmp_path / "o.mcap", *model_args),
        "lsn infer: error: --out-bag: not with --shard")


def test_ray_on_a_local_two_worker_cluster(run_lsn, model_args, bags, tmp_path):
    """Two bags through --ray on a local cluster of 2 CPUs (two tasks): the outputs of a
    one-process run; a frame lost is made again by the next --ray run."""
    ray = require_module("ray", "ray")  # the ray extra (CI installs it: fails there without)
    whole, spread = tmp_path / "whole", tmp_path / "ray"
    code, _, err = run_lsn("infer", "--bag", *bags, *TOPICS, "--out", whole, *model_args)
    assert code == 0, err
    ray.init(num_cpus=2, include_dashboard=False)
    try:
        for lost in ("color/drive_b/2000000000.png", None):
            code, text, err = run_lsn("infer", "--bag", *bags, *TOPICS, "--out", spread,
                                      *model_args, "--ray")
            assert code == 0, err
            assert "--ray: 5 frames as 2 tasks (--shard I/2), each on one CPU" in text
            assert "the 2 tasks' exit codes: 0 0" in text
            assert outputs(spread) == outputs(whole)
            if lost:
                (spread / lost).unlink()
    finally:
        ray.shutdown()
    assert_one_line_error(
        run_lsn("infer", "--bag", *bags, *TOPICS, "--shard", "0/2", "--ray", "--out", spread,
                *model_args), "lsn infer: error: --shard 0/2: not with --ray")
