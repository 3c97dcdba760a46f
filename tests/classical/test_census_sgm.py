"""Census + SGM (lsn.classical.census_sgm) against brute-force references on tiny inputs."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import lsn
from lsn.classical.census_sgm import (INT16_MAX, CensusSGM, aggregate, census, census_cost,
                                      census_sgm, cost_units, guide, right_view, winner)
from lsn.errors import InputError, InputTypeError


def brute_census(grey: np.ndarray, height: int, width: int) -> np.ndarray:
    """(H, bits, W) +-1, pixel by pixel: +1 where the neighbour (border repeated) is darker."""
    h, w = grey.shape
    out = []
    for y in range(h):
        row = []
        for x in range(w):
            signs = []
            for dy in range(-(height // 2), height // 2 + 1):
                for dx in range(-(width // 2), width // 2 + 1):
                    if dy == 0 and dx == 0:
                        continue
                    n = grey[min(max(y + dy, 0), h - 1), min(max(x + dx, 0), w - 1)]
                    signs.append(1.0 if n < grey[y, x] else -1.0)
            row.append(signs)
        out.append(np.array(row).T)
    return np.stack(out)


def brute_sgm(cost: np.ndarray, p1: int, p2: int, paths: int) -> np.ndarray:
    """Hirschmüller's recurrence pixel by pixel, disparity by disparity, path by path."""
    h, w, n = cost.shape
    directions = [(0, 1), (0, -1), (1, 0), (-1, 0)]
    if paths == 8:
        directions += [(1, 1), (1, -1), (-1, 1), (-1, -1)]
    total = np.zeros((h, w, n), np.int64)
    for dy, dx in directions:
        path = np.zeros((h, w, n), np.int64)
        for y in (range(h) if dy >= 0 else range(h - 1, -1, -1)):
            for x in (range(w) if dx >= 0 else range(w - 1, -1, -1)):
                py, px = y - dy, x - dx
                if not (0 <= py < h and 0 <= px < w):  # the path starts here
                    path[y, x] = cost[y, x]
                    continue
                prev = path[py, px]
                least = prev.min()
                for d in range(n):
                    options = [prev[d], least + p2]
                    options += [prev[d - 1] + p1] if d > 0 else []
                    options += [prev[d + 1] + p1] if d < n - 1 else []
                    path[y, x, d] = cost[y, x, d] + min(options) - least
        total += path
    return total


def textured_pair(shift: int = 5, size=(24, 64)) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    base = (rng.random((size[0], size[1] + shift)) * 255).astype(np.uint8)
    return base[:, :size[1]].copy(), base[:, shift:shift + size[1]].copy()  # left x = right x - shift


def test_census_matches_a_per_pixel_reference():
    rng = np.random.default_rng(1)
    grey = rng.integers(0, 6, (6, 8)).astype(np.float32)  # ties: equal is not darker
    got = census(torch.from_numpy(grey), 3, 5).numpy()
    assert got.shape == (6, 14, 8)
    np.testing.assert_array_equal(got, brute_census(grey, 3, 5))
    # with margins: zero columns either side, the same censuses between them
    wide = census(torch.from_numpy(grey), 3, 5, margins=(3, 2)).numpy()
    assert wide.shape == (6, 14, 13)
    np.testing.assert_array_equal(wide[..., 3:11], got)
    assert not wide[..., :3].any() and not wide[..., 11:].any()


def test_cost_is_the_hamming_distance_of_the_censuses():
    rng = np.random.default_rng(2)
    left, right = (rng.integers(0, 255, (5, 70)).astype(np.float32) for _ in range(2))
    bits, count = 8, 9
    unit = 3 * bits
    cost = census_cost(torch.from_numpy(left), torch.from_numpy(right), count, unit,
                       (3, 3)).numpy()  # 70 columns: two GEMM blocks, one partial
    ref_a, ref_b = brute_census(left, 3, 3), brute_census(right, 3, 3)
    for y in range(5):
        for x in range(70):
            for d in range(count):
                want = unit if x - d < 0 else 3 * int((ref_a[y, :, x] != ref_b[y, :, x - d]).sum())
                assert cost[y, x, d] == want, (y, x, d)


@pytest.mark.parametrize("paths", [4, 8])
def test_aggregation_matches_brute_force_sgm(paths):
    """Every path, both penalties: random costs where P1 and P2 both change the minimum."""
    rng = np.random.default_rng(paths)
    cost = rng.integers(0, 60, (6, 7, 5)).astype(np.int16)
    got = aggregate(torch.from_numpy(cost), 7, 25, paths).numpy()
    np.testing.assert_array_equal(got, brute_sgm(cost, 7, 25, paths))


def test_aggregation_writes_into_a_view_of_a_larger_volume():
    rng = np.random.default_rng(3)
    cost = torch.from_numpy(rng.integers(0, 60, (4, 6, 5)).astype(np.int16))
    padded = torch.full((4, 11, 5), INT16_MAX, dtype=torch.int16)
    aggregate(cost, 5, 20, 4, out=padded[:, :6])
    assert torch.equal(padded[:, :6], aggregate(cost, 5, 20, 4))
    assert bool((padded[:, 6:] == INT16_MAX).all())


def test_each_penalty_acts_one_row():
    """One row of two pixels: the second pixel's cost is flat, so its aggregate is the first
    pixel's cost plus P1 one disparity away, P2 further (left-to-right path), and the same
    reversed on the way back."""
    cost = torch.tensor([[[0, 50, 50, 50], [9, 9, 9, 9]]], dtype=torch.int16)
    total = aggregate(cost, 3, 20, 4)
    # pixel 1, left to right: 9 + min(prev[d], prev[d+-1] + 3, 0 + 20) - 0
    # columns path 2 (right to left): 9 at pixel 1; vertical paths start at every pixel (C)
    want = 9 + torch.tensor([0, 3, 20, 20]) + 9 + 2 * 9
    assert total[0, 1].tolist() == want.tolist()


def test_right_view_reads_the_left_volume_along_the_match():
    rng = np.random.default_rng(4)
    total = torch.from_numpy(rng.integers(0, 1000, (3, 8, 4)).astype(np.int16))
    padded = torch.full((3, 12, 4), INT16_MAX, dtype=torch.int16)
    padded[:, :8] = total
    view = right_view(padded, 8)
    for x in range(8):
        for d in range(4):
            want = total[:, x + d, d] if x + d < 8 else torch.full((3,), INT16_MAX)
            assert torch.equal(view[:, x, d], want.to(torch.int16))


def test_winner_refines_by_a_parabola_and_rates_the_second_minimum():
    # costs 10, 4, 6 around disparity 2 of 6: parabola offset (10 - 6) / (2 (10 - 8 + 6))
    total = torch.tensor([[[40, 10, 4, 6, 30, 20]]], dtype=torch.int16)
    disparity, confidence = winner(total, torch.empty_like(total))
    assert winner(total)[0].item() == disparity.item() and winner(total)[1] is None
    assert disparity.item() == pytest.approx(2 + 4 / 16)
    # the best cost more than 1 px away is 20 (disparity 5): 1 - 4 / 20
    assert confidence.item() == pytest.approx(0.8)
    alike = torch.tensor([[[7, 30, 30, 7]]], dtype=torch.int16)  # two equal minima
    assert winner(alike, alike.clone())[1].item() == 0.0


def test_finds_the_shift_of_a_textured_pair_and_both_views_agree():
    left, right = textured_pair(shift=5)
    out_left, out_right = CensusSGM(speckle_window=0).pair(left, right, 16)
    inner = out_left.valid[:, 8:-8]
    assert inner.mean() > 0.95
    assert np.abs(out_left.disparity[:, 8:-8][inner] - 5).max() < 0.5
    assert np.abs(out_right.disparity[:, 8:-8][out_right.valid[:, 8:-8]] - 5).max() < 0.5
    assert out_left.confidence[out_left.valid].min() > 0
    assert (out_left.confidence[~out_left.valid] == 0).all()


def test_the_left_right_check_removes_the_occluded_band():
    """A square 12 px nearer than the background: left of it the left image sees background
    that the right image does not (an occlusion 12 - 4 = 8 px wide). The check removes
    that band, and keeps the visible background and the square."""
    rng = np.random.default_rng(5)
    h, w = 40, 96
    background = (rng.random((h, w + 32)) * 255).astype(np.uint8)
    square = (rng.random((16, 20)) * 255).astype(np.uint8)
    left = background[:, :w].copy()
    right = background[:, 4:4 + w].copy()
    left[12:28, 50:70] = square
    right[12:28, 38:58] = square  # disparity 12 on the square, 4 elsewhere
    checked = CensusSGM(speckle_window=0)(left, right, 20)
    unchecked = CensusSGM(speckle_window=0, lr_check=False)(left, right, 20)
    band = (slice(15, 25), slice(43, 49))  # background hidden in the right image
    assert unchecked.valid[band].all() and checked.valid[band].mean() < 0.2
    assert np.abs(checked.disparity[15:25, 54:66] - 12).max() < 0.5
    assert np.abs(checked.disparity[15:25, 10:40] - 4).max() < 0.5


def test_guidance_moves_a_textureless_region_to_the_hinted_disparity():
    """A texture-less wall (every disparity matches equally well) beside a textured
    surround at disparity 6: without hints SGM carries the surround's 6 into it; sparse Lidar
    hints of 9 on it (1 pixel in 6, as a near scan's), spread by the aggregation, put every
    pixel between them at 9."""
    left, right = textured_pair(shift=6, size=(40, 96))
    left[:, 24:80] = 128
    right[:, 18:74] = 128
    lidar = np.zeros(left.shape, np.float32)
    lidar[2::2, 32:74:3] = 9.0
    # a hint (k = 2) outweighs the penalty of a jump (P2 = 1) that takes a path to it; the
    # diagonal paths carry it to the rows between the hints
    options = {"speckle_window": 0, "lr_check": False, "guidance_k": 2.0, "paths": 8}
    plain = CensusSGM(**options)(left, right, 20)
    guided = CensusSGM(**options)(left, right, 20, lidar)
    region = (slice(6, 34), slice(36, 68))
    assert np.abs(plain.disparity[region] - 6).max() < 0.5  # the surround, carried in
    assert np.abs(guided.disparity[region] - 9).max() < 0.5
    assert guided.confidence[region].min() > 0
    off = CensusSGM(**{**options, "guidance_k": 0})(left, right, 20, lidar)
    np.testing.assert_array_equal(off.disparity, plain.disparity)


def test_guidance_adds_the_gaussian_notch_at_the_points():
    cost = torch.zeros(2, 3, 5, dtype=torch.int16)
    lidar = torch.zeros(2, 3)
    lidar[1, 2] = 2.0
    guide(cost, lidar, 100.0, 1.0)
    d = torch.arange(5.0)
    want = (100 * (1 - torch.exp(-(d - 2) ** 2 / 2))).round().to(torch.int16)
    assert torch.equal(cost[1, 2], want)
    assert int(cost.abs().sum()) == int(want.sum())


def test_cost_units_keep_the_sum_of_the_paths_in_16_bits():
    unit = cost_units(62, 8, 1.0, 1.5)
    assert unit % 62 == 0
    assert 8 * unit * (1 + 1.0 + 1.5) <= INT16_MAX
    with pytest.raises(InputError, match="guidance_k, p2"):
        cost_units(62, 8, 16, 1000)


def test_registered_and_built_from_specs():
    built = lsn.CLASSICAL.build({"type": "census-sgm", "paths": 4, "p1": 0.2, "p2": 1.0})
    assert isinstance(built, CensusSGM) and built.spec.paths == 4
    left, right = textured_pair()
    np.testing.assert_array_equal(census_sgm(left, right, 16, paths=4, p1=0.2, p2=1.0).disparity,
                                  built(left, right, 16).disparity)


@pytest.mark.parametrize("field, value, message", [
    ("census_width", 8, "census_width: expected an odd number"),
    ("census_height", 9, "at most"),  # 9 x 9 = 80 neighbours
    ("p2", 0.2, "p2: expected more than p1"),
    ("paths", 6, "paths"),
    ("guidance_c", 0, "guidance_c"),
    ("lr_tolerence", 1, "lr_tolerence"),
])
def test_bad_specs_are_named(field, value, message):
    with pytest.raises((InputError, lsn.SpecError), match=message):
        lsn.CLASSICAL.build({"type": "census-sgm", field: value})


def test_bad_inputs_get_one_clear_error_each():
    left, right = textured_pair()
    matcher = CensusSGM()
    with pytest.raises(InputError, match=r"right: expected the shape of left \(24, 64\)"):
        matcher(left, right[:, :60], 16)
    with pytest.raises(InputTypeError, match="left: expected a NumPy array"):
        matcher(torch.zeros(24, 64), right, 16)
    with pytest.raises(InputError, match="max_disparity: expected a range narrower than the "
                                         "image's width"):
        matcher(left, right, 64)
    with pytest.raises(InputError, match="max_disparity: expected a positive"):
        matcher(left, right, float("nan"))
    with pytest.raises(InputTypeError, match="max_disparity: expected a number of px, got str"):
        matcher(left, right, "16")
    lidar = np.zeros(left.shape, np.float32)
    with pytest.raises(InputError, match=r"lidar_left: expected the images' size \(24, 64\)"):
        matcher(left, right, 16, lidar[:, :10])
    for bad in (np.nan, -1.0):
        lidar[3, 3] = bad
        with pytest.raises(InputError, match="lidar_left: expected finite disparities >= 0"):
            matcher(left, right, 16, lidar)


def test_an_empty_lidar_is_no_guidance():
    left, right = textured_pair()
    empty = np.zeros(left.shape, np.float32)
    np.testing.assert_array_equal(CensusSGM()(left, right, 16, empty).disparity,
                                  CensusSGM()(left, right, 16).disparity)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_gives_the_cpu_result():
    left, right = textured_pair()
    cpu = CensusSGM(device="cpu")(left, right, 16)
    gpu = CensusSGM(device="cuda")(left, right, 16)
    np.testing.assert_allclose(gpu.disparity, cpu.disparity, atol=1e-4)


def test_the_left_view_alone_is_the_left_view_of_the_pair():
    """``__call__`` skips the right view's confidence: the same left view as ``pair``."""
    left, right = textured_pair(shift=5, size=(30, 70))
    lidar = np.zeros(left.shape, np.float32)
    lidar[::3, ::4] = 5.0
    alone = CensusSGM()(left, right, 16, lidar)
    paired = CensusSGM().pair(left, right, 16, lidar)[0]
    for name in ("disparity", "confidence", "valid"):
        np.testing.assert_array_equal(getattr(alone, name), getattr(paired, name))
