"""benchmarks/bench_accuracy.py runs end to end on two tiny synthetic scenes (its tables and
verdicts, not its timings), and resumes from its JSON."""

from __future__ import annotations

import json
import re

import pytest

from bench_loader import load_bench as load_script


def load_bench():
    return load_script("bench_accuracy")


def test_the_summary_has_every_row_with_intervals_and_verdicts(tmp_path):
    bench = load_bench()
    out, kept = tmp_path / "accuracy.md", tmp_path / "accuracy.json"
    args = ["--synthetic", "2", "--size", "64", "160", "--threads", "1", "--draws", "200",
            "--per-scene", "--json", str(kept), "--out", str(out)]
    text = bench.main(args)
    assert out.read_text().startswith("Made by `python benchmarks/bench_accuracy.py --synthetic")
    assert text in out.read_text()
    rows = bench.CLASSICAL_ROWS + bench.LSN_ROWS + tuple(bench.COMPLETION_ROWS)
    lines = text.splitlines()
    summary = [line for line in lines if line.startswith("| ") and line.count(" | ") == 7
               and not line.startswith(("| row", "| scene", "| synthetic", "| ---"))]
    assert tuple(line.split(" | ")[0][2:] for line in summary) == rows
    records = json.loads(kept.read_text())
    assert [r["version"] for r in records] == ["synthetic/0@64", "synthetic/1@64"]
    for line in summary:  # all bad-3: the mean of the two scenes, inside its interval
        row = line.split(" | ")[0][2:]
        mean, low, high = map(float, re.match(r"([\d.]+) \[([\d.]+), ([\d.]+)\]",
                                               line.split(" | ")[2]).groups())
        values = [r["rows"][row]["all"]["bad3"] for r in records]
        assert abs(mean - sum(values) / 2) < 1e-4 and low <= mean <= high
        assert low >= min(values) - 1e-4 and high <= max(values) + 1e-4
        assert line.split(" | ")[1] == "n/a"  # no non-occluded ground truth here
    fuse = next(line for line in lines if line.startswith("- lsn.fuse / best classical row")
                and "all bad3" in line)
    ratio, low, high = map(float, re.search(r": ([\d.]+)x \[([\d.]+), ([\d.]+)\]", fuse).groups())
    verdict = ("beats it" if high < 1 else "loses to it" if low > 1
               else "not told apart from it")
    assert fuse.endswith(verdict) and low <= ratio <= high
    assert "at the Lidar's pixels, lsn.fuse / raw Lidar" in text
    for record in records:  # the oracle takes the nearer of the two estimates: never worse
        rows_ = record["rows"]
        assert rows_[bench.ORACLE]["all"]["bad3"] <= rows_["lsn network"]["all"]["bad3"]
        assert rows_[bench.ORACLE]["all"]["epe"] <= rows_["lsn network"]["all"]["epe"] + 1e-9
    for row in rows:  # the per-scene lines
        assert sum(line.startswith(f"| synthetic/0@64 | {row} |") for line in lines) == 1
    # resumed: nothing is run again, the same table comes out
    bench.run_scene = None  # would fail if called
    assert bench.main(args + ["--resume"]) == text


def test_before_and_after_pairs_the_same_scenes_and_seeds():
    bench = load_bench()

    def record(scene, seed, bad3, noc=True):
        figures = {"bad3": bad3, "bad2": bad3, "d1": bad3, "epe": 1.0, "abs_rel": 0.1}
        return {"scene": scene, "version": f"{scene}@64", "seed": seed,
                "rows": {"lsn.fuse": {"all": figures, "noc": figures if noc else None,
                                      "seconds": 1.0}}}

    before = [record("a", 0, 0.2), record("a", 1, 0.4), record("b", 0, 0.1, noc=False),
              record("gone", 0, 0.9)]  # a scene the later run did not judge is left out
    after = [record("a", 0, 0.1), record("a", 1, 0.2), record("b", 0, 0.05, noc=False)]
    lines = bench.before_after_table(before, after, draws=200).splitlines()
    cells = lines[2].split(" | ")
    assert cells[0] == "| lsn.fuse"
    # noc: scene a only, 0.3 -> 0.15; all: (0.3 + 0.1) / 2 -> (0.15 + 0.05) / 2
    assert cells[1:4] == ["0.3000", "0.1500", "0.50 [0.50, 0.50]x"]
    assert cells[4:7] == ["0.2000", "0.1000", "0.50 [0.50, 0.50]x |"]


def test_the_papers_table_1_side_by_side():
    bench = load_bench()

    def figures(d1, cars):
        out = {"all": {k: d1 for k in ("bad2", "bad3", "d1", "epe", "abs_rel", "d1_2", "d1_5",
                                       "delta1")},
               "noc": None, "cars": {"d1": cars}, "elsewhere": {"d1": d1 / 2}, "seconds": 1.0}
        return out

    records = []
    for i, (drive, fuse, best) in enumerate([("a", 0.02, 0.04), ("a", 0.03, 0.05),
                                             ("b", 0.01, 0.02)]):
        rows = {row: figures(best * (2 if row != "SGBM" else 1), 0.1)
                for row in bench.CLASSICAL_ROWS}
        rows["lsn.fuse"] = figures(fuse, 0.05)
        lidar = {"abs_rel": 0.05, "d1_2": 0.06, "d1": 0.045, "d1_5": 0.04, "delta1": 0.96}
        rows["lsn.fuse"]["lidar"] = {"lidar": lidar, "fuse": lidar, "density": 0.07}
        records.append({"scene": f"kitti2015_scans/{i}", "version": f"kitti2015_scans/{i}@scan",
                        "seed": None, "rows": rows, "group": f"kitti2015_scans/{drive}"})
    records.append({**records[0], "version": "kitti2015_scans/0@scan16"})  # not in Table 1
    text = bench.paper_table(records, draws=200)
    assert text.startswith("3 frames of 2 drives") and "best classical row (SGBM)" in text
    line = next(x for x in text.splitlines() if x.startswith("| lsn.fuse |"))
    cells = line.split(" | ")
    assert cells[3].startswith("0.0200 [")  # > 3 px: the mean of the three frames
    assert cells[7] == "0.0500"  # D1 on cars
    # the ratio to the best classical row, SGBM here: mean 0.02 against 0.0367
    assert cells[9].startswith(f"{0.02 / (0.11 / 3):.2f} [")  # means over frames
    assert "| input Lidar, at its own pixels | 0.0500 | 0.0600 | 0.0450 |" in text
    assert "| LidarStereoNet, stereo + Lidar | 0.0350 | 0.0287 | 0.0198 |" in text
    assert bench.paper_table(records[:0] + [{**records[0], "group": None}]) == ""


def summary_lines(text: str) -> dict[str, list[str]]:
    """The summary table's lines by row: their cells."""
    return {line.split(" | ")[0][2:]: line.split(" | ") for line in text.splitlines()
            if line.startswith("| ") and line.count(" | ") == 7
            and not line.startswith(("| row", "| scene", "| ---"))}


def test_rows_runs_only_the_named_rows_and_adds_them_to_a_kept_run(tmp_path):
    bench = load_bench()
    kept = tmp_path / "accuracy.json"
    base = ["--synthetic", "2", "--size", "64", "160", "--threads", "1", "--draws", "100",
            "--json", str(kept)]
    first = bench.main(base + ["--rows", "nearest fill", "SGBM"])
    records = json.loads(kept.read_text())
    assert [list(r["rows"]) for r in records] == [["nearest fill", "SGBM"]] * 2
    calls = []
    run_scene = bench.run_scene

    def spy(scene, adapt, shared=None, progress=False, only=None):
        calls.append(only)
        return run_scene(scene, adapt, shared, progress, only)

    bench.run_scene = spy
    second = bench.main(base + ["--rows", "IP-Basic", "nearest fill", "--resume"])
    assert calls == [["IP-Basic"], ["IP-Basic"]]  # only what each record lacks
    after = json.loads(kept.read_text())
    assert [list(r["rows"]) for r in after] == [["nearest fill", "SGBM", "IP-Basic"]] * 2
    assert [r["rows"]["SGBM"] for r in after] == [r["rows"]["SGBM"] for r in records]
    old, new = summary_lines(first), summary_lines(second)
    assert list(new) == ["nearest fill", "SGBM", "IP-Basic"]  # the added row at the end
    for row in old:  # the kept rows' means and intervals as they were
        assert new[row][1:6] == old[row][1:6]
    calls.clear()
    assert bench.main(base + ["--rows", "IP", "--resume"]) == second  # nothing left to run
    assert calls == []
    with pytest.raises(SystemExit):
        bench.main(base + ["--rows", "no such row"])


def test_row_names_select_a_whole_name_or_the_rows_that_start_so():
    bench = load_bench()
    assert bench.select_rows(["SGBM"]) == ["SGBM"]  # a whole name: not every SGBM row
    assert bench.select_rows(["S2D", "SINet"]) == [bench.S2D_ROW, bench.SINET_ROW]
    assert bench.select_rows(["VPP + census"]) == [
        r for r in bench.CLASSICAL_ROWS if r.startswith("VPP + census")]
    assert bench.select_rows(["lsn.fuse +"], adapt=4) == ["lsn.fuse + 4 steps"]
    with pytest.raises(ValueError, match="'SGMB' names no row; rows: nearest fill; IP-Basic"):
        bench.select_rows(["SGMB"])


def test_the_completion_rows_alone_give_a_table_without_ratios(tmp_path):
    bench = load_bench()
    text = bench.main(["--synthetic", "1", "--size", "64", "160", "--threads", "1", "--draws",
                       "50", "--rows", "S2D", "SINet"])
    lines = summary_lines(text)
    assert list(lines) == [bench.S2D_ROW, bench.SINET_ROW]
    for cells in lines.values():
        assert re.match(r"[\d.]+ \[", cells[2]) and cells[6] == "n/a"  # no classical row run
