"""``lsn infer --folder``: a stopped run goes on where it stopped (a SIGKILL included), an
unreadable frame is reported and skipped, stale temporaries are removed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from conftest import make_folder

from lsn.files import remove_stale_temporaries
from lsn.io import read_disparity_png

KINDS = ("disparity", "color", "rect")  # no confidence: lsn.fuse withholds the tiny model's


def outputs(out: Path) -> dict[str, bytes]:
    return {f"{p.parent.name}/{p.name}": p.read_bytes() for p in sorted(out.glob("*/*"))}


def test_a_second_run_skips_the_frames_that_are_done(run_lsn, model_args, small_pair, tmp_path):
    root = make_folder(tmp_path / "rig", small_pair, ["a", "b", "c"])
    out = tmp_path / "out"
    code, first, err = run_lsn("infer", "--folder", root, "--out", out, *model_args)
    assert code == 0, err
    assert "[3/3] c: 48 x 64 (H x W)" in first and "frames/s" in first
    before = outputs(out)
    assert len(before) == 3 * len(KINDS)
    (out / "color" / "b.png").unlink()  # b is incomplete now
    code, second, err = run_lsn("infer", "--folder", root, "--out", out, *model_args)
    assert code == 0, err
    assert "2 of 3 frames already have all their outputs" in second
    assert "[1/1] b: 48 x 64 (H x W)" in second and " a: " not in second
    assert outputs(out) == before
    code, third, _ = run_lsn("infer", "--folder", root, "--out", out, "--overwrite", *model_args)
    assert code == 0 and "[3/3] c" in third


def test_an_unreadable_frame_is_reported_and_skipped(run_lsn, model_args, small_pair, tmp_path):
    root = make_folder(tmp_path / "rig", small_pair, ["a", "b", "c"])
    (root / "right" / "a.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"broken" * 20)
    (root / "left" / "c.png").write_text("not an image")
    out = tmp_path / "out"
    code, text, err = run_lsn("infer", "--folder", root, "--out", out, *model_args)
    assert code == 1
    assert "[2/3] b: 48 x 64 (H x W)" in text
    lines = [line for line in err.strip().splitlines() if "withholds the confidence" not in line]
    assert lines[0].startswith("lsn infer: skipped: frame 'a': right: cannot read")
    assert lines[1].startswith("lsn infer: skipped: frame 'c': left: cannot read")
    assert lines[2] == "lsn infer: 2 of 3 frames skipped for bad input: 'a', 'c'"
    assert sorted(p.name for p in (out / "disparity").iterdir()) == ["b.png"]


def test_stale_temporaries_of_dead_processes_are_removed(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    pid = int(dead.stdout)
    stale = tmp_path / f".a.png.{pid}.0.tmp"
    mine = tmp_path / f".b.png.{os.getpid()}.0.tmp"
    other = tmp_path / ".notes.tmp"
    for path in (stale, mine, other):
        path.write_bytes(b"half")
    assert remove_stale_temporaries(tmp_path) == [stale]
    assert not stale.exists() and mine.exists() and other.exists()
    assert remove_stale_temporaries(tmp_path / "none") == []


def test_killed_with_sigkill_then_resumed(model_args, small_pair, tmp_path):
    """A run killed halfway leaves only whole files; run again, it does the rest, and the
    outputs are those of a run that was never stopped."""
    names = [f"f{i:02d}" for i in range(30)]
    root = make_folder(tmp_path / "rig", small_pair, names)
    out = tmp_path / "out"
    command = [sys.executable, "-m", "lsn", "infer", "--folder", str(root), "--out", str(out),
               *map(str, model_args)]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and process.poll() is None:
        if len(list((out / "disparity").glob("*.png"))) >= 2:  # written last: frames whole
            break
        time.sleep(0.01)
    assert process.poll() is None, process.stderr.read().decode()
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    written = sorted((out / "disparity").glob("*.png"))
    assert 2 <= len(written) < len(names)
    for path in written:  # every file there is whole
        assert read_disparity_png(path).shape == (48, 64)
    resumed = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert "frames already have all their outputs" in resumed.stdout
    assert not list(out.glob("*/.*.tmp"))
    full = tmp_path / "full"
    again = subprocess.run(command[:-len(model_args) - 2] + ["--out", str(full),
                                                             *map(str, model_args)],
                           capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    got, want = outputs(out), outputs(full)
    assert sorted(got) == sorted(want) and len(want) == len(names) * len(KINDS)
    for key in want:
        if key.startswith("disparity/"):
            np.testing.assert_array_equal(read_disparity_png(out / key),
                                          read_disparity_png(full / key))
