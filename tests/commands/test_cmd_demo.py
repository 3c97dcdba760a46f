"""``lsn demo``: the main job end to end on the real pair at half size (and the README's full-size
headline), and what it shows:
the fusion beats the Lidar interpolated alone, stereo alone and every classical pipeline."""

from __future__ import annotations

import io
import json
from contextlib import redirect_stderr, redirect_stdout

import numpy as np
import pytest

from lsn.cli import main
from lsn.demo import demo_lidar, motorcycle, motorcycle_calibration
from lsn.io import read_disparity_png, read_image


def test_motorcycle_calibration_gives_the_documented_camera():
    calibration = motorcycle_calibration()
    assert calibration.focal == pytest.approx(994.978)
    assert calibration.baseline == pytest.approx(0.193001)
    assert calibration.doffs == pytest.approx(31.086)


def test_demo_lidar_is_sparse_noisy_and_reproducible():
    _, _, gt = motorcycle()
    calibration = motorcycle_calibration()
    lidar, wrong = demo_lidar(gt, calibration, seed=1)
    again, _ = demo_lidar(gt, calibration, seed=1)
    np.testing.assert_array_equal(lidar, again)
    points = lidar > 0
    assert 0.01 < points.mean() < 0.06                # a 64-line scan, a few % of the pixels
    share_wrong = wrong[points].mean()
    assert 0.05 < share_wrong < 0.3                   # realistic noise, not a clean scan
    known = points & (gt > 0)
    error = np.abs(lidar - gt)[known]
    assert np.median(error) < 0.5                     # most points are right


# The rows of lsn/demo.py that the claim of the demo compares.
FUSION, INTERPOLATION = "fusion (lsn.fuse)", "Lidar interpolation"


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """``lsn demo --fast --steps 0`` once for the module: the real motorcycle pair at half its
    size (250 x 370) with the default pipeline (no adaptation, as ``lsn demo`` runs), about
    10 s on 2 cores. Returns (exit code, stdout, stderr, output folder)."""
    out = tmp_path_factory.mktemp("demo")
    stdout, stderr = io.StringIO(), io.StringIO()
    with redirect_stdout(stdout), redirect_stderr(stderr):
        code = main(["demo", "--fast", "--steps", "0", "--out", str(out), "--threads", "1",
                     "--no-progress"])
    return code, stdout.getvalue(), stderr.getvalue(), out


@pytest.fixture(scope="module")
def bad3(demo):
    code, _, stderr, out = demo
    assert code == 0, stderr
    rows = json.loads((out / "metrics.json").read_text())["rows"]
    return {name: row["bad3"] for name, row in rows.items()}


def test_fast_demo_prints_the_table_and_writes_its_pictures(demo):
    code, stdout, stderr, out = demo
    assert code == 0, stderr
    for row in ("input Lidar", "Lidar interpolation", "SGBM + Lidar fill", "stereo only",
                "fusion"):
        assert row in stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["rows"]) == {
        "input Lidar", "Lidar interpolation", "SGBM", "SGBM, left-right checked",
        "SGBM + Lidar fill", "census SGM", "census SGM guided + Lidar fill",
        "census SGM guided, holes filled", "stereo only (lsn)",
        "fusion network", "fusion (lsn.fuse)", "fusion at the Lidar's pixels"}
    lidar, on_lidar = metrics["rows"]["input Lidar"], metrics["rows"]["fusion at the Lidar's pixels"]
    assert on_lidar["density"] == pytest.approx(lidar["density"])  # the same pixels judged
    height, width = metrics["notes"]["size"]
    assert (height, width) == (250, 370)  # the real pair at half its size
    assert metrics["rows"]["fusion (lsn.fuse)"]["density"] == 1.0
    assert 0 < metrics["rows"]["input Lidar"]["density"] < 0.1
    disparity = read_disparity_png(out / "fusion_disparity_16bit.png")
    assert disparity.shape == (height, width)
    for name in ("disparity_fusion", "error_fusion", "disparity_truth", "lidar_cleaned"):
        assert read_image(out / f"{name}.png").ndim == 3


def test_fusion_beats_lidar_interpolation_on_bad3(bad3):
    """The image fills in what the Lidar alone cannot: nearest-neighbour interpolation of
    the scan is off by > 3 px on about 30% of the pixels, the fusion on about 7%."""
    assert bad3[FUSION] < 0.5 * bad3[INTERPOLATION], bad3


def test_fusion_beats_every_other_dense_row_on_bad3(bad3):
    """The demo's claim: the fusion beats stereo alone, the Lidar alone and every classical
    pipeline, the census SGM guided by the same Lidar included (half size, seed 0: fusion
    0.0570, the guided census SGM with its holes filled 0.0578, census SGM 0.0596, stereo
    only 0.0604)."""
    dense = [row for row in bad3 if row not in (FUSION, "input Lidar",
                                                 "fusion at the Lidar's pixels")]
    assert len(dense) == 9
    assert all(bad3[FUSION] < bad3[row] for row in dense), bad3


def test_fast_and_default_demo_options(run_lsn, monkeypatch, tmp_path):
    """``--fast`` is the quick run its help promises (half size, 2 steps adapting at scale 1); without
    it the demo runs the full pair with the defaults of lsn.fuse. (run_demo is replaced:
    only the options are checked here.)"""
    import lsn.demo

    class Stop(Exception):
        pass

    seen = []

    def run_demo(out_dir, **options):
        seen.append(options)
        raise Stop

    monkeypatch.setattr(lsn.demo, "run_demo", run_demo)
    for argv in (["--fast"], []):
        with pytest.raises(Stop):
            run_lsn("demo", *argv, "--out", tmp_path, "--no-progress")
    fast, default = seen
    assert (fast["size"], fast["steps"], fast["adapt_scale"]) == (0.5, 2, 1.0)
    assert (default["size"], default["steps"], default["adapt_scale"]) == (
        1.0, lsn.demo.ADAPT_STEPS, lsn.demo.ADAPT_SCALE)


def test_demo_bad_options_exit_2(run_lsn, tmp_path):
    code, _, stderr = run_lsn("demo", "--steps", "-1", "--out", str(tmp_path))
    assert code == 2 and "--steps" in stderr and len(stderr.strip().splitlines()) == 1
    code, _, stderr = run_lsn("demo", "--adapt-scale", "2", "--out", str(tmp_path))
    assert code == 2 and "--adapt-scale" in stderr


@pytest.mark.slow
def test_the_readme_headline_at_full_size(tmp_path):
    """The README's headline, as ``lsn demo`` prints it (full size, seed 0, no adaptation):
    the fusion beats every other dense row on bad-3 and on EPE, and on the Lidar's own
    pixels it has less than half the input Lidar's bad-3. About a minute on 2 cores."""
    from lsn.demo import run_demo

    rows = run_demo(tmp_path, progress=False).rows
    dense = [row for row in rows if row not in (FUSION, "input Lidar",
                                                 "fusion at the Lidar's pixels")]
    for metric in ("bad3", "epe"):
        assert all(rows[FUSION][metric] < rows[row][metric] for row in dense), (metric, rows)
    assert rows["fusion at the Lidar's pixels"]["bad3"] < 0.5 * rows["input Lidar"]["bad3"]
