"""benchmarks/bench_fuse.py's stages of one lsn.fuse call, on a tiny synthetic pair with a
tiny network (the names and the sums, not the timings)."""

from __future__ import annotations

from bench_loader import load_bench as load_script


import numpy as np
import pytest

import lsn
from tests.test_fusion import TINY  # a network small enough for 2 CPU cores




def load_bench():
    return load_script("bench_fuse")


@pytest.fixture(scope="module")
def pair():
    rng = np.random.default_rng(0)
    left = rng.integers(0, 256, (48, 96, 3), dtype=np.uint8)
    right = np.roll(left, -4, axis=1)
    lidar = np.zeros((48, 96), np.float32)
    lidar[::5, ::3] = 4.0
    return left, right, lidar


def check(seconds, bench):
    assert list(seconds) == [*bench.STAGES, "other", "whole call (profiled)"]
    assert all(s >= 0 for s in seconds.values()), seconds
    whole = seconds.pop("whole call (profiled)")
    assert sum(seconds.values()) == pytest.approx(whole)  # "other" is the rest
    assert sum(s for stage, s in seconds.items() if stage != "other") <= whole
    for stage in ("inputs", "range", "Lidar check", "classical matcher", "network", "merge",
                  "confidence"):
        assert seconds[stage] > 0, stage


def test_the_stages_of_a_call_given_a_network_sum_to_at_most_the_whole(pair):
    bench = load_bench()
    net = lsn.create_model(TINY).eval()
    seconds = bench.stages(*pair, model=net, progress=False, return_details=True)
    check(seconds, bench)
    assert seconds["model"] == 0  # lsn.fuse built no network


def test_a_network_built_inside_is_the_model_stage(pair):
    bench = load_bench()
    seconds = bench.stages(*pair, model=TINY, pretrained=False, progress=False)
    check(seconds, bench)
    assert seconds["model"] > 0


def test_the_rows_with_freed_memory_kept_give_each_pairs_ratio(pair, monkeypatch):
    """The last rows time SGBM and lsn.fuse alone, then in turn: the ratio cell is the median
    of each pair's ratio with the least and the most (not the ratio of the medians)."""
    bench = load_bench()
    net = lsn.create_model(TINY).eval()
    monkeypatch.setattr(lsn, "keep_freed_memory", lambda: True)  # a process-wide setting
    called = []

    def turns(calls, repeats):
        called.append((sorted(calls), repeats))
        for call in calls.values():
            call()
        return {"sgbm": [1.0, 2.0, 4.0], "fuse": [10.0, 10.0, 10.0]}  # ratios 10, 5, 2.5

    monkeypatch.setattr(bench, "alternating", turns)
    rows = bench.kept_memory_rows(("tiny", "a tiny pair", *pair, 16), 16, net, 2)
    assert called == [(["fuse", "sgbm"], 2)] and len(rows) == 3
    cells = [c.strip() for c in rows[2].split("|")[1:-1]]
    assert "called in turn 2 times" in cells[0]
    assert cells[2:4] == ["10.000; 2.000", "5.0 [2.5, 10.0]"]
    monkeypatch.setattr(lsn, "keep_freed_memory", lambda: False)
    assert "could not be set" in bench.kept_memory_rows(
        ("tiny", "a tiny pair", *pair, 16), 16, net, 2)[1]
