"""The frame cache (superpixels, proxy labels), the flip with the views swapped, colour jitter."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lsn.data.cache import ArrayCache, digest
from lsn.data.sample import check_sample
from lsn.data.transforms import (ClassicalProxy, PhotometricAugment, RandomFlip, Superpixels,
                                 flip_views)
from lsn.errors import InputKeyError
from lsn.warp import warp

from tests.losses.test_proxy import textured_sample


# -- ArrayCache ------------------------------------------------------------------------------
def test_cache_computes_once_then_serves_memory_then_disk(tmp_path):
    calls = []

    def compute():
        calls.append(1)
        return {"a": np.arange(6).reshape(2, 3)}

    cache = ArrayCache(tmp_path)
    first = cache.get("k", compute)
    again = cache.get("k", compute)
    assert len(calls) == 1 and (cache.hits, cache.misses) == (1, 1)
    np.testing.assert_array_equal(first["a"], again["a"])
    fresh = ArrayCache(tmp_path)  # another process: from disk
    np.testing.assert_array_equal(fresh.get("k", compute)["a"], first["a"])
    assert len(calls) == 1 and fresh.hits == 1
    assert [p.name for p in tmp_path.iterdir()] == ["k.npz"]  # no temporary left


def test_a_corrupt_or_mismatched_file_is_computed_again(tmp_path):
    cache = ArrayCache(tmp_path, max_cached=0)
    cache.get("k", lambda: {"a": np.zeros(3)})
    (tmp_path / "k.npz").write_bytes(b"not a zip")
    np.testing.assert_array_equal(cache.get("k", lambda: {"a": np.ones(3)})["a"], np.ones(3))
    got = cache.get("k", lambda: {"a": np.full(4, 2.0)}, expect=lambda a: a["a"].shape == (4,))
    np.testing.assert_array_equal(got["a"], np.full(4, 2.0))
    assert cache.misses == 3 and cache.hits == 0


def test_memory_keeps_the_most_recent():
    cache = ArrayCache(max_cached=2)
    for key in "abc":
        cache.get(key, lambda: {"x": np.zeros(1)})
    cache.get("a", lambda: {"x": np.zeros(1)})
    assert cache.misses == 4  # 'a' was dropped when 'c' came
    with pytest.raises(ValueError, match="^max_cached: expected a number >= 0, got -1"):
        ArrayCache(max_cached=-1)


def test_digest_depends_on_every_part_and_the_pixels():
    image = torch.rand(3, 4, 5)
    base = digest("slic", "frame", image)
    assert base == digest("slic", "frame", image.clone())
    assert base != digest("slic", "other", image)
    changed = image.clone()
    changed[0, 0, 0] += 0.5
    assert base != digest("slic", "frame", changed)
    assert digest(np.zeros((2, 3))) != digest(np.zeros((3, 2)))  # the shape counts
    assert digest(None) != digest(np.zeros(0))


# -- the transforms cache their results ------------------------------------------------------
def test_proxy_labels_are_cached_by_frame_and_matcher(tmp_path):
    sample = textured_sample(k=6)
    proxy = ClassicalProxy(32, {"type": "sgbm", "block_size": 3}, cache_dir=tmp_path)
    first = proxy(sample)
    assert proxy.cache.misses == 1
    again = ClassicalProxy(32, {"type": "sgbm", "block_size": 3}, cache_dir=tmp_path)(sample)
    for key in ("proxy_left", "proxy_right", "proxy_confidence_left"):
        assert torch.equal(first[key], again[key])
    assert len(list(tmp_path.glob("*.npz"))) == 1
    ClassicalProxy(32, {"type": "sgbm", "block_size": 5}, cache_dir=tmp_path)(sample)
    ClassicalProxy(32, {"type": "sgbm", "block_size": 3}, cache_dir=tmp_path)(
        {**sample, "lidar_left": torch.ones(1, 48, 128)})  # another scan, another entry
    assert len(list(tmp_path.glob("*.npz"))) == 3
    assert "cache_dir=" in repr(proxy)


def test_superpixels_are_cached_per_view(tmp_path):
    sample = textured_sample()
    slic = Superpixels(n_segments=20, cache_dir=tmp_path)
    out = slic(sample)
    assert slic.cache.misses == 2
    again = Superpixels(n_segments=20, cache_dir=tmp_path)
    assert torch.equal(again(sample)["segments_right"], out["segments_right"])
    assert (again.cache.hits, again.cache.misses) == (2, 0)
    assert out["segments_left"].dtype == torch.int64


def test_run_spec_cache_dir_holds_both(tmp_path):
    from lsn.training.run_spec import DataSpec

    spec = DataSpec(args={"length": 1, "size": [48, 96], "max_disparity": 16}, proxy=16,
                    superpixels=10, crop=None, augment=False, cache_dir=str(tmp_path))
    spec.build()[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["proxy", "slic"]
    assert len(list((tmp_path / "slic").glob("*.npz"))) == 2


# -- the flip --------------------------------------------------------------------------------
def flip_sample():
    sample = textured_sample(k=6)
    sample["lidar_left"] = torch.zeros(1, 48, 128)
    sample["lidar_left"][0, ::4, 10:] = 6.0
    sample["lidar_right"] = torch.zeros(1, 48, 128)
    sample["lidar_right"][0, ::4, :-10] = 6.0
    sample["gt_left"] = torch.full((1, 48, 128), 6.0)
    return sample


def test_flip_swaps_and_mirrors_the_views():
    sample = flip_sample()
    out = flip_views(sample)
    assert torch.equal(out["left"], sample["right"].flip(-1))
    assert torch.equal(out["right"], sample["left"].flip(-1))
    assert torch.equal(out["lidar_left"], sample["lidar_right"].flip(-1))
    assert torch.equal(out["gt_right"], sample["gt_left"].flip(-1))
    assert (out["focal"], out["baseline"], out["name"]) == (700.0, 0.5, sample["name"])
    check_sample(out)


def test_the_flipped_pair_is_a_rectified_pair_with_the_same_disparities():
    """The new right image warped by the new left disparity (6 px, positive) is the new left
    image: the flip made a true pair, not a mirrored one."""
    out = flip_views(flip_sample())
    left, right = out["left"][None], out["right"][None]
    warped, _ = warp(right, out["gt_left"][None])
    inside = slice(8, -8)
    assert (warped - left)[..., inside].abs().max() < 1e-5
    shifted, _ = warp(right, -out["gt_left"][None])  # the wrong sign does not match
    assert (shifted - left)[..., inside].abs().mean() > 0.02


def test_a_view_map_without_its_twin():
    sample = flip_sample()
    out = flip_views(sample)  # gt_left has no gt_right: forward-warped to the other view
    valid = out["gt_left"] > 0
    assert valid.float().mean() > 0.9 and torch.all(out["gt_left"][valid] == 6.0)
    assert torch.equal(flip_views(out)["left"], sample["left"])
    with pytest.raises(InputKeyError, match="'mask_left' has no 'mask_right'"):
        flip_views({**sample, "mask_left": torch.ones(1, 48, 128)})


def test_random_flip_draws_from_the_generator():
    sample = flip_sample()
    flips = [torch.equal(RandomFlip(generator=torch.Generator().manual_seed(s))(sample)["left"],
                         sample["right"].flip(-1)) for s in range(40)]
    assert 5 < sum(flips) < 35
    assert RandomFlip(p=0.0)(sample) is sample
    with pytest.raises(ValueError, match=r"^p: expected a probability in \[0, 1\], got 2"):
        RandomFlip(p=2)


# -- colour jitter ---------------------------------------------------------------------------
def test_colour_jitter_is_the_same_per_channel_gain_on_both_views():
    sample = textured_sample()
    sample["left"] = sample["left"] * 0.5 + 0.1  # no clipping
    sample["right"] = sample["right"] * 0.5 + 0.1
    plain = PhotometricAugment(gamma=0, gain=0, brightness=0)(sample)
    assert torch.equal(plain["left"], sample["left"])
    out = PhotometricAugment(gamma=0, gain=0, brightness=0, colour=0.2,
                             generator=torch.Generator().manual_seed(3))(sample)
    ratio_left = (out["left"] / sample["left"]).flatten(1)
    ratio_right = (out["right"] / sample["right"]).flatten(1)
    assert torch.allclose(ratio_left, ratio_left[:, :1].expand_as(ratio_left), atol=1e-5)
    assert torch.allclose(ratio_left, ratio_right, atol=1e-5)
    gains = ratio_left[:, 0]
    assert ((gains - 1).abs() <= 0.2).all() and gains.std() > 0
    with pytest.raises(ValueError, match=r"^colour: expected a range in \[0, 1\), got 1.5"):
        PhotometricAugment(colour=1.5)


def test_drop_lidar_empties_the_lidar_and_a_run_spec_asks_for_it():
    """Stereo alone (issue 32's neutral start): the Lidar maps all 0, the outlier masks gone,
    the rest untouched; ``data.lidar: false`` puts the transform first."""
    import torch

    from lsn.data.transforms import DropLidar
    from lsn.training.run_spec import run_spec

    sample = {"left": torch.rand(3, 4, 5), "lidar_left": torch.rand(1, 4, 5),
              "lidar_right": torch.rand(1, 4, 5), "outliers_left": torch.ones(1, 4, 5, dtype=bool)}
    out = DropLidar()(sample)
    assert set(out) == {"left", "lidar_left", "lidar_right"}
    assert not out["lidar_left"].any() and not out["lidar_right"].any()
    assert out["lidar_left"].shape == (1, 4, 5) and out["left"] is sample["left"]
    spec = run_spec({"data": {"dataset": "synthetic", "args": {"length": 2, "size": [64, 96]},
                              "lidar": False, "crop": None}})
    item = spec.data.build()[0]
    assert not item["lidar_left"].any() and not item["lidar_right"].any()
    with_lidar = run_spec({"data": {"dataset": "synthetic", "args": {"length": 2, "size": [64, 96]},
                                    "crop": None}}).data.build()[0]
    assert with_lidar["lidar_left"].any()
