"""benchmarks/bench_accuracy.py runs end to end on two tiny synthetic scenes (its table, not
its timings)."""

from __future__ import annotations

from bench_loader import load_bench as load_script





def load_bench():
    return load_script("bench_accuracy")


def test_the_table_has_every_row_and_column_for_each_scene_and_the_mean(tmp_path):
    bench = load_bench()
    out = tmp_path / "accuracy.md"
    text = bench.main(["--synthetic", "2", "--size", "64", "160", "--threads", "1",
                       "--out", str(out)])
    assert out.read_text().startswith("Made by `python benchmarks/bench_accuracy.py --synthetic")
    assert text in out.read_text()
    header = text.splitlines()[0]
    for column in bench.COLUMNS + bench.LIDAR_COLUMNS:
        assert f" {column} |" in header
    rows = bench.CLASSICAL_ROWS + ("lsn stereo-only", "lsn network", "lsn.fuse")
    lines = text.splitlines()
    for scene in ("synthetic/0", "synthetic/1", "**mean of 2**"):
        found = [line.split(" | ")[1] for line in lines if line.startswith(f"| {scene} |")]
        assert tuple(found) == rows
    fuse_line = next(line for line in lines if line.startswith("| synthetic/0 | lsn.fuse |"))
    cells = [c.strip() for c in fuse_line.strip("|").split("|")]
    assert len(cells) == 2 + len(bench.COLUMNS) + len(bench.LIDAR_COLUMNS)
    assert all(0 <= float(c) <= 1 for c in cells[2:4])  # bad-2, bad-3 are shares
    assert "lsn.fuse / best classical row" in text and "at the Lidar's pixels" in text
