"""The compiled census SGM (lsn.classical.census_sgm_numba) against the torch code it
compiles (lsn.classical.census_sgm), which is tested against brute-force references in
test_census_sgm.py: the same int16 costs and aggregates, the same float32 maps, bit for bit;
and the backend a CensusSGM chooses."""

from __future__ import annotations

import multiprocessing
import queue
import sys

import numpy as np
import pytest
import torch

import lsn
from lsn.classical import census_sgm
from lsn.classical.census_sgm import (INT16_MAX, CensusSGM, aggregate, census_cost, cost_units,
                                      guide, right_view, winner)
from lsn.errors import InputError
from shared_data import needs_shared_data

numba_sgm = pytest.importorskip("lsn.classical.census_sgm_numba", reason="numba not importable")


def torch_winners(total: np.ndarray) -> list[np.ndarray]:
    """The torch code's (disparity, confidence) of the left and the right view of S."""
    h, w, count = total.shape
    padded = torch.full((h, w + count, count), INT16_MAX, dtype=torch.int16)
    padded[:, :w] = torch.from_numpy(total)
    maps = []
    for view in (padded[:, :w], right_view(padded, w)):
        maps += [m.numpy() for m in winner(view, torch.empty(h, w, count, dtype=torch.int16))]
    return maps


def sparse_lidar(rng: np.random.Generator, shape: tuple[int, int], top: float) -> np.ndarray:
    """Disparities in (0, top] px at about one pixel in eight, 0 elsewhere."""
    hits = rng.random(shape) < 0.125
    return np.where(hits, rng.uniform(0.1, top, shape), 0.0).astype(np.float32)


def textured_pair(rng: np.random.Generator, h: int, w: int, shift: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """A random texture seen shifted by ``shift`` px, with noise (so the match is not exact)
    and a band of one grey (ties)."""
    base = rng.integers(0, 255, (h, w + shift)).astype(np.float32)
    left = base[:, :w] + rng.normal(0, 8, (h, w))
    right = base[:, shift:shift + w] + rng.normal(0, 8, (h, w))
    left[:, w // 3:w // 2] = right[:, w // 3:w // 2] = 100
    return tuple(np.clip(x, 0, 255).astype(np.uint8) for x in (left, right))


def assert_same_views(got: list, want: list) -> None:
    for side, a, b in zip(("left", "right"), got, want):
        for name in ("disparity", "confidence", "valid"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name),
                                          err_msg=f"{side} view, {name}")


def torch_aggregate(grey: list[np.ndarray], count: int, unit: int, window: tuple[int, int],
                    p1: int, p2: int, paths: int, lidar: np.ndarray | None = None,
                    notch: tuple[float, float] = (0.0, 1.0)) -> np.ndarray:
    """The torch code's S: its census cost, the guidance of ``lidar`` (``notch``: height in
    int16 steps, width px) added, aggregated."""
    cost = census_cost(*(torch.from_numpy(g) for g in grey), count, unit, window)
    if lidar is not None:
        guide(cost, torch.from_numpy(lidar), *notch)
    return aggregate(cost, p1, p2, paths).numpy()


def hints_of(lidar: np.ndarray, count: int, notch: tuple[float, float]) -> list[np.ndarray]:
    return [x.numpy() for x in census_sgm.guidance(torch.from_numpy(lidar), count, *notch)]


@pytest.mark.parametrize("paths", [4, 8])
@pytest.mark.parametrize("h, w, count, window", [
    (1, 2, 2, (1, 3)),     # one row, two columns: every path starts at a border
    (5, 1, 3, (3, 1)),     # one column
    (2, 3, 2, (1, 3)),     # 2 bits: costs of three levels, S with many ties
    (7, 17, 5, (3, 5)),    # 14 bits; a width that leaves a block of lines partial
    (9, 40, 16, (7, 9)),   # 62 bits, the most an odd window holds
    (16, 33, 24, (5, 5)),  # the count beyond the reach of the first columns
    (4, 13, 13, (9, 7)),   # every disparity up to the width
])
def test_the_matched_aggregate_and_winners_are_the_torch_ones(paths, h, w, count, window):
    """S of the costs each path makes as it goes, against the torch code's aggregate of its
    cost volume: few grey levels (equal is not darker: ties) against random ones, penalties
    that change the minimum and ones that tie, units of one and of five steps a bit, with
    and without the Lidar's guidance (a narrow and a wide notch); then both views'
    winners of that S, and the left view's call (the right view's disparity, no
    confidence)."""
    rng = np.random.default_rng(paths * h * w * count)
    grey = [rng.integers(0, 4, (h, w)).astype(np.float32),
            (rng.random((h, w)) * 255).astype(np.float32)]
    bits = window[0] * window[1] - 1
    lidar = sparse_lidar(rng, (h, w), count)
    for unit, (p1, p2), notch in ((bits, (1, 2), (3.0, 0.7)), (5 * bits, (7, 25), (40.0, 2.0))):
        for guided in (None, lidar):
            hints = None if guided is None else hints_of(guided, count, notch)
            total, disparity, confidence = numba_sgm.match(*grey, count, unit, window, p1, p2,
                                                           paths, hints)
            np.testing.assert_array_equal(
                total, torch_aggregate(grey, count, unit, window, p1, p2, paths, guided, notch))
            want = torch_winners(total)
            for got, ref, what in zip((disparity[0], confidence[0], disparity[1],
                                       confidence[1]), want,
                                      ("left disparity", "left confidence", "right disparity",
                                       "right confidence")):
                np.testing.assert_array_equal(got, ref, err_msg=what)
            # the left view's call: the right view's disparity alone (for the check)
            _, left_only, its_confidence = numba_sgm.match(*grey, count, unit, window, p1, p2,
                                                           paths, hints, both=False)
            np.testing.assert_array_equal(left_only, disparity)
            np.testing.assert_array_equal(its_confidence[0], confidence[0])
            assert not its_confidence[1].any()
    if count > 3 and w > 1:
        assert np.isfinite(disparity[0]).any() and (confidence[0] > 0).any()


def test_match_refuses_what_it_cannot_take():
    grey = [np.zeros((4, 6), np.float32)] * 2
    with pytest.raises(InputError, match="paths: expected 4 or 8, got 6"):
        numba_sgm.match(*grey, 4, 8, (1, 3), 1, 2, 6)
    with pytest.raises(InputError, match="count: expected 2 <= count < 2\\^15 disparities, "
                                         "got 1"):
        numba_sgm.match(*grey, 1, 8, (1, 3), 1, 2, 4)
    rows, cols = np.array([1]), np.array([2])
    with pytest.raises(InputError, match=r"hints: expected rows, cols \(P,\) and an extra "
                                         r"cost \(P, 4\) int16, got shapes \(1,\), \(1,\), "
                                         r"\(1, 5\) \(int16\)"):
        numba_sgm.match(*grey, 4, 8, (1, 3), 1, 2, 4, (rows, cols, np.zeros((1, 5), np.int16)))


@pytest.mark.parametrize("h, w, max_disparity, options", [
    (12, 31, 7, {"paths": 4}),
    (13, 45, 12.5, {"paths": 8, "census_height": 3, "census_width": 5}),
    (20, 67, 16, {"paths": 4, "guidance_k": 2.0, "guidance_c": 0.7, "speckle_window": 6}),
    (9, 23, 9, {"paths": 8, "lr_check": False, "speckle_window": 0}),
])
@pytest.mark.parametrize("guided", [False, True])
def test_the_matcher_gives_the_torch_result(h, w, max_disparity, options, guided):
    rng = np.random.default_rng(w)
    left, right = textured_pair(rng, h, w, shift=4)
    lidar = sparse_lidar(rng, (h, w), max_disparity) if guided else None
    compiled = CensusSGM(backend="numba", **options)
    reference = CensusSGM(backend="torch", **options)
    got = compiled.pair(left, right, max_disparity, lidar)
    assert_same_views(got, reference.pair(left, right, max_disparity, lidar))
    assert_same_views([compiled(left, right, max_disparity, lidar)], got[:1])
    assert got[0].valid.any()


@needs_shared_data("kitti_object")
def test_a_kitti_frame_gives_the_torch_result():
    """KITTI object 000000 at a third of its size with its scan: the aggregate of the
    guided cost, then the matcher's both views, the same."""
    import cv2

    from lsn.data import read_calibration, sample_data_dir
    from lsn.io import read_image, read_points, to_uint8
    from lsn.pipeline.inputs import lidar_maps_from_points

    frame = sample_data_dir() / "kitti_object" / "training"
    full = [to_uint8(read_image(frame / side / "000000.png"), side)
            for side in ("image_2", "image_3")]
    lidar, _ = lidar_maps_from_points(read_points(frame / "velodyne" / "000000.bin"),
                                      read_calibration(frame / "calib" / "000000.txt"),
                                      full[0].shape[:2])
    left, right = (cv2.resize(x, (414, 125), interpolation=cv2.INTER_AREA) for x in full)
    lidar = np.ascontiguousarray(lidar[0, 0].numpy()[1::3, 1::3][:125, :414] / 3)
    assert (lidar > 0).sum() > 1000

    spec = CensusSGM().spec
    count, window = 65, (spec.census_height, spec.census_width)
    unit = cost_units(window[0] * window[1] - 1, spec.paths, spec.guidance_k, spec.p2)
    grey = [census_sgm._grey(x) for x in (left, right)]
    penalties = round(spec.p1 * unit), round(spec.p2 * unit)
    notch = (spec.guidance_k * unit, spec.guidance_c)
    total = numba_sgm.match(*grey, count, unit, window, *penalties, spec.paths,
                            hints_of(lidar, count, notch))[0]
    np.testing.assert_array_equal(total, torch_aggregate(grey, count, unit, window, *penalties,
                                                         spec.paths, lidar, notch))

    got = CensusSGM(backend="numba").pair(left, right, 64, lidar)
    assert_same_views(got, CensusSGM(backend="torch").pair(left, right, 64, lidar))
    assert got[0].valid.mean() > 0.5 and got[1].valid.mean() > 0.5


def _match_in_child(out: multiprocessing.Queue, left: np.ndarray, right: np.ndarray) -> None:
    torch.set_num_threads(2)  # a fork's own setting: the serial kernels all the same
    out.put(CensusSGM(paths=8)(left, right, 12).disparity)


@pytest.mark.skipif(numba_sgm.numba.config.NUMBA_NUM_THREADS < 2, reason="one numba thread")
def test_parallel_and_forked_runs_give_the_serial_result():
    """Two threads run the parallel kernels; a process forked after them runs the serial
    ones (GNU OpenMP would terminate it) and gets the same maps."""
    rng = np.random.default_rng(7)
    left, right = textured_pair(rng, 23, 61, shift=3)
    lidar = sparse_lidar(rng, left.shape, 12)
    serial = CensusSGM(paths=8).pair(left, right, 12, lidar)
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        assert_same_views(CensusSGM(paths=8).pair(left, right, 12, lidar), serial)
        context = multiprocessing.get_context("fork")
        out = context.Queue()
        child = context.Process(target=_match_in_child, args=(out, left, right))
        child.start()
        forked = None
        for _ in range(240):  # until it answers or ends (GNU OpenMP ends it at once)
            try:
                forked = out.get(timeout=0.5)
                break
            except queue.Empty:
                if not child.is_alive() and out.empty():
                    break
        child.join(timeout=10)
        assert forked is not None, f"the forked matcher gave nothing (exit code {child.exitcode})"
    finally:
        torch.set_num_threads(threads)
    np.testing.assert_array_equal(forked, CensusSGM(paths=8)(left, right, 12).disparity)


def test_the_backend_is_numba_on_a_cpu_where_it_is_importable(monkeypatch):
    assert CensusSGM().backend == "numba" and CensusSGM(device="cpu").backend == "numba"
    assert CensusSGM(backend="numba").device == torch.device("cpu")
    assert CensusSGM(backend="torch").backend == "torch"
    assert CensusSGM(device="cuda").backend == "torch"  # resolved without a GPU: no call
    with pytest.raises(lsn.SpecError, match="backend: expected 'torch' or 'auto' on device "
                                            r"'cuda' \(numba compiles for the CPU\), got 'numba'"):
        CensusSGM(device="cuda", backend="numba")
    with pytest.raises(lsn.SpecError, match="backend"):
        lsn.CLASSICAL.build({"type": "census-sgm", "backend": "cython"})
    assert lsn.CLASSICAL.build({"type": "census-sgm", "backend": "torch"}).backend == "torch"

    left, right = textured_pair(np.random.default_rng(3), 16, 40, shift=5)
    compiled = CensusSGM().pair(left, right, 10)
    # numba not importable: the torch code, the same maps; asking for numba is an error
    monkeypatch.setitem(sys.modules, "numba", None)
    census_sgm._compiled.cache_clear()
    try:
        assert census_sgm._compiled() is None
        assert CensusSGM().backend == "torch"
        assert_same_views(CensusSGM().pair(left, right, 10), compiled)
        with pytest.raises(InputError, match="backend: expected 'torch' or 'auto' where numba "
                                             r"is not importable \(pip install numba\)"):
            CensusSGM(backend="numba")
    finally:
        census_sgm._compiled.cache_clear()


def test_the_backend_is_no_part_of_what_the_spec_records():
    """The backends compute the same maps: what lsn.fuse's confidence records are keyed by
    is the same for each; the spec keeps a backend it was given (a spec file round-trips it);
    the repr names it."""
    from lsn.pipeline.confidence_domain import component

    assert CensusSGM(backend="torch").spec.model_dump()["backend"] == "torch"
    assert (component(lsn.CLASSICAL, {"type": "census-sgm", "backend": "torch"})
            == component(lsn.CLASSICAL, "census-sgm"))
    assert "backend='torch'" in repr(CensusSGM(backend="torch"))


def test_the_guidance_is_the_notch_of_its_formula():
    """:func:`guide` clamps the exponent (exp's slow path): the same int16 steps as the
    formula ``round(k (1 - exp(-(d - h)^2 / 2 c^2)))`` in float32, for hints near and far
    from every disparity, narrow and wide notches, whole and fractional heights."""
    rng = np.random.default_rng(11)
    lidar = torch.from_numpy(sparse_lidar(rng, (30, 40), 300.0))
    rows, cols = torch.nonzero(lidar > 0, as_tuple=True)
    d = torch.arange(96, dtype=torch.float32)
    for height, width in ((248.0, 1.0), (173.6, 0.05), (100.3, 7.5), (31.0, 40.0)):
        cost = torch.zeros(30, 40, 96, dtype=torch.int16)
        guide(cost, lidar, height, width)
        hint = lidar[rows, cols][:, None]
        want = (height * (1 - torch.exp(-(d - hint) ** 2 / (2 * width ** 2)))).round()
        assert torch.equal(cost[rows, cols], want.to(torch.int16)), (height, width)
        assert int(cost.sum()) == int(want.sum())  # nothing added off the points
