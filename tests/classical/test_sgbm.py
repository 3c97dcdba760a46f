"""Classical SGBM: accuracy on known shifts, the left-right check, confidence, errors, registry,
and the SGBM baselines (hole filling, Lidar filling)."""

import inspect
import json
import time

import numpy as np
import pytest
from scipy import ndimage
from skimage import data as skimage_data

import lsn
from lsn.pipeline.baselines import fill_holes, nearest_fill, sgbm_lidar_fill
from lsn.classical import SGBM, ClassicalDisparity, SGBMSpec, both_views, sgbm_pair
from lsn.classical.sgbm import sgbm
from lsn.config.registries import CLASSICAL
from lsn.config.spec import SpecError

H, W = 64, 160


def texture(height, width, seed=0, channels=3):
    """Smooth random texture, uint8 (H, W, 3) or (H, W)."""
    rng = np.random.default_rng(seed)
    shape = (height, width, channels) if channels > 1 else (height, width)
    x = ndimage.gaussian_filter(rng.random(shape), (1, 1, 0)[:len(shape)])
    x = (x - x.min()) / (x.max() - x.min())
    return np.rint(x * 255).astype(np.uint8)


def shifted_pair(k, seed=0, channels=3):
    """left(x) = right(x - k): a fronto-parallel plane at disparity k px."""
    base = texture(H, W + k, seed, channels)
    return base[:, :W], base[:, k:W + k]


def square_scene(background=4, foreground=12):
    """A textured background at ``background`` px and a square at ``foreground`` px in front.

    Returns left, right, the true left disparity and the occluded strip of the left view (the
    background left of the square that the right camera cannot see).
    """
    bg, fg = texture(H, W + 20, 1), texture(H, W + 20, 2)
    x0, x1, y0, y1 = 80, 120, 16, 48
    left, right = bg[:, :W].copy(), bg[:, background:W + background].copy()
    left[y0:y1, x0:x1] = fg[y0:y1, x0:x1]
    right[y0:y1, x0 - foreground:x1 - foreground] = fg[y0:y1, x0:x1]
    truth = np.full((H, W), float(background))
    truth[y0:y1, x0:x1] = foreground
    strip = np.zeros((H, W), bool)
    strip[y0:y1, x0 - (foreground - background):x0] = True
    return left, right, truth, strip


# -- accuracy --------------------------------------------------------------------------------
@pytest.mark.parametrize("k,channels", [(7, 3), (3, 1), (20, 3)])
def test_recovers_a_known_shift(k, channels):
    left, right = shifted_pair(k, channels=channels)
    out = sgbm(left, right, max_disparity=32)
    assert isinstance(out, ClassicalDisparity)
    assert out.disparity.shape == out.confidence.shape == out.valid.shape == (H, W)
    assert out.disparity.dtype == out.confidence.dtype == np.float32 and out.valid.dtype == bool
    away = out.valid[:, 32:]
    assert away.mean() > 0.8
    assert np.median(np.abs(out.disparity[out.valid] - k)) < 0.25
    assert (out.disparity[~out.valid] == 0).all() and (out.confidence[~out.valid] == 0).all()
    assert out.confidence.min() >= 0 and out.confidence.max() <= 1


def test_float_images_give_the_uint8_result():
    left, right = shifted_pair(5)
    a = sgbm(left, right, 16)
    b = sgbm(left / 255.0, right / 255.0, 16)
    np.testing.assert_array_equal(a.disparity, b.disparity)


def test_padding_matches_the_leftmost_columns():
    left, right = shifted_pair(7)
    padded, plain = sgbm(left, right, 32), sgbm(left, right, 32, pad=False)
    assert not plain.valid[:, :32].any()
    assert padded.valid[:, 8:32].mean() > 0.8  # the match x - 7 is inside the right image
    assert np.abs(padded.disparity[:, 8:32][padded.valid[:, 8:32]] - 7).max() <= 1


def test_a_wide_range_for_range_estimation():
    left, right = shifted_pair(30)
    out = sgbm(left, right, max_disparity=W // 4 + 7)  # 47 -> 48 disparities
    assert np.median(out.disparity[out.valid]) == pytest.approx(30, abs=0.25)


def test_right_view_of_the_pair():
    left, right = shifted_pair(6)
    d_left, d_right = sgbm_pair(left, right, 16)
    np.testing.assert_array_equal(d_left.disparity, sgbm(left, right, 16).disparity)
    assert d_right.valid[:, :W - 16].mean() > 0.8
    assert np.median(np.abs(d_right.disparity[d_right.valid] - 6)) < 0.25


def test_both_views_of_a_matcher_without_pair():
    left, right = shifted_pair(6)
    matcher = SGBM()
    a = both_views(matcher, left, right, 16)
    b = both_views(lambda *args: matcher(*args), left, right, 16)
    np.testing.assert_array_equal(a[0].disparity, b[0].disparity)
    np.testing.assert_array_equal(a[1].valid, b[1].valid)  # the same check, from 4 runs


# -- left-right check ------------------------------------------------------------------------
def test_left_right_check_removes_the_occluded_strip():
    left, right, truth, strip = square_scene()
    checked = sgbm(left, right, 32)
    unchecked = sgbm(left, right, 32, lr_check=False)
    error = np.abs(checked.disparity - truth)
    # OpenCV's own filters (uniqueness, speckles) already drop much of the strip; what they
    # keep there is partly wrong, and the check removes most of it
    assert unchecked.valid[strip].mean() > 0.2
    assert (np.abs(unchecked.disparity - truth)[strip & unchecked.valid] > 1).any()
    assert checked.valid[strip].mean() < 0.6 * unchecked.valid[strip].mean()
    assert checked.valid[strip].mean() < 0.2
    kept = checked.valid & ~strip
    assert kept[:, 32:].mean() > 0.9
    assert (error[kept] > 1).mean() < 0.01
    assert (error[checked.valid] > 1).mean() <= (
        np.abs(unchecked.disparity - truth)[unchecked.valid] > 1).mean()


def test_disp12_off_and_check_off_keeps_more():
    left, right, truth, strip = square_scene()
    out = sgbm(left, right, 32, lr_check=False, disp12_max_diff=None, speckle_window=0)
    assert out.valid.mean() >= sgbm(left, right, 32).valid.mean()


def test_left_disparity_is_the_unchecked_call_without_its_confidence():
    """SGBM.left_disparity (lsn.fuse's Lidar check): the values sgbm(lr_check=False) keeps,
    NaN where it keeps none, from one OpenCV run."""
    left, right, _, _ = square_scene()
    full = sgbm(left, right, 32, lr_check=False)
    alone = SGBM().left_disparity(left, right, 32)
    assert alone.dtype == np.float32 and alone.shape == left.shape[:2]
    assert 0 < np.isnan(alone).sum() and np.array_equal(np.isfinite(alone), full.valid)
    np.testing.assert_array_equal(alone[full.valid], full.disparity[full.valid])


# -- confidence ------------------------------------------------------------------------------
def test_confidence_ranks_errors():
    rng = np.random.default_rng(3)
    left, right, truth, _ = square_scene()
    noisy = [np.clip(x + rng.normal(0, 18, x.shape), 0, 255).astype(np.uint8)
             for x in (left, right)]
    out = sgbm(*noisy, 32)
    error = np.abs(out.disparity - truth)[out.valid]
    confidence = out.confidence[out.valid]
    order = np.argsort(-confidence, kind="stable")
    top, bottom = order[:len(order) // 2], order[len(order) // 2:]
    assert error[top].mean() < error[bottom].mean()
    assert (error[top] > 1).mean() < (error[bottom] > 1).mean()


def test_confidence_without_the_check_is_the_local_term():
    left, right = shifted_pair(7)
    out = sgbm(left, right, 32, lr_check=False)
    assert out.confidence[out.valid].min() > 0 and out.confidence.max() <= 1


# -- errors ----------------------------------------------------------------------------------
def test_bad_inputs_name_the_argument():
    left, right = shifted_pair(4)
    with pytest.raises(ValueError, match=r"^right: expected the shape of left \(64, 160, 3\)"):
        sgbm(left, right[:, :150], 16)
    with pytest.raises(TypeError, match="^right: expected the dtype of left"):
        sgbm(left, right.astype(np.float32), 16)
    with pytest.raises(ValueError, match=r"^max_disparity: .*width \(160 px\).* 150 -> 160"):
        sgbm(left, right, 150)
    with pytest.raises(ValueError, match="^max_disparity: expected a positive"):
        sgbm(left, right, 0)
    with pytest.raises(TypeError, match="^max_disparity: expected a number"):
        sgbm(left, right, "64")
    bad = left / 255.0
    bad[3, 4, 0] = np.nan
    with pytest.raises(ValueError, match="^left: expected finite values, got 1 non-finite"):
        sgbm(bad, right / 255.0, 16)
    with pytest.raises(ValueError, match=r"^left: expected floats in \[0, 1\]"):
        sgbm(left.astype(np.float64), right.astype(np.float64), 16)
    with pytest.raises(TypeError, match="^left: expected uint8 or floats"):
        sgbm(left.astype(np.int32), right.astype(np.int32), 16)
    with pytest.raises(ValueError, match=r"^left: expected shape \(H, W, 3\) or \(H, W\)"):
        sgbm(left[..., :2], right[..., :2], 16)
    with pytest.raises(TypeError, match="^left: expected a NumPy array, got list"):
        sgbm(left.tolist(), right, 16)
    with pytest.raises(SpecError, match="block_size"):
        SGBM(block_size=4)
    with pytest.raises(SpecError, match="p2"):
        SGBM(p1=100, p2=50)
    with pytest.raises(SpecError, match="lr_tolerance"):
        sgbm(left, right, 16, lr_tolerance=0)


# -- registry and spec -----------------------------------------------------------------------
def test_the_registry_builds_it_and_the_spec_round_trips():
    assert "sgbm" in CLASSICAL.names() and lsn.CLASSICAL is CLASSICAL
    entry = CLASSICAL.get("sgbm")
    assert entry.component is SGBM and entry.spec is SGBMSpec and entry.origin == "built-in"
    built = CLASSICAL.build({"type": "sgbm", "block_size": 7, "lr_tolerance": 0.5})
    assert isinstance(built, SGBM) and built.spec.block_size == 7
    spec = SGBMSpec(block_size=7, mode="sgbm")
    assert SGBMSpec.model_validate(json.loads(spec.model_dump_json())) == spec
    assert CLASSICAL.build(spec).spec == spec
    params = inspect.signature(SGBM).parameters
    assert set(params) == set(SGBMSpec.model_fields) - {"type"}
    for name, param in params.items():
        assert param.default == getattr(SGBMSpec(), name), name
    defaults = SGBMSpec()
    assert (defaults.block_size, defaults.uniqueness_ratio, defaults.speckle_window,
            defaults.speckle_range, defaults.disp12_max_diff, defaults.mode) == (
        5, 10, 100, 2, 1, "3way")
    with pytest.raises(SpecError, match="unknown field .blocksize."):
        CLASSICAL.build({"type": "sgbm", "blocksize": 5})


def test_listed_by_lsn_list(capsys):
    from lsn.cli import main
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "classical (entry-point group lsn.classical):" in out
    assert "sgbm" in out


# -- baselines -------------------------------------------------------------------------------
def test_fill_holes_takes_the_smaller_neighbour_along_the_row():
    d = np.array([[0, 2, 0, 0, 5, 0, 3, 0],
                  [0, 0, 0, 0, 0, 0, 0, 0],
                  [9, 0, 0, 0, 0, 0, 0, 1]], np.float32)
    want = np.array([[2, 2, 2, 2, 5, 3, 3, 3],
                     [2, 2, 2, 2, 5, 5, 3, 3],  # the nearest valid pixel of the map
                     [9, 1, 1, 1, 1, 1, 1, 1]], np.float32)
    got = fill_holes(d)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got[[0, 2]], want[[0, 2]])
    np.testing.assert_array_equal(got[1], nearest_fill(d)[1])
    with pytest.raises(ValueError, match="^disparity: expected at least one valid pixel"):
        fill_holes(np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"^disparity: expected an \(H, W\)"):
        fill_holes(np.ones((1, 2, 3)))


def test_sgbm_lidar_fill_takes_the_nearest_point_where_sgbm_is_invalid():
    classical = np.array([[3, 0, 4, 0],
                          [0, 0, 0, 6]], np.float32)
    lidar = np.zeros((2, 4), np.float32)
    lidar[0, 0], lidar[1, 2] = 10.0, 20.0
    want = np.array([[3, 10, 4, 20],
                     [10, 20, 20, 6]], np.float32)
    np.testing.assert_array_equal(sgbm_lidar_fill(classical, lidar), want)
    result = ClassicalDisparity(classical, (classical > 0).astype(np.float32), classical > 0)
    result.valid[0, 0] = False  # the valid mask wins over the disparity
    want[0, 0] = 10
    np.testing.assert_array_equal(sgbm_lidar_fill(result, lidar), want)
    with pytest.raises(ValueError, match=r"^lidar: expected the shape of classical \(2, 4\)"):
        sgbm_lidar_fill(classical, lidar[:, :3])
    with pytest.raises(ValueError, match="^lidar: expected at least one Lidar point"):
        sgbm_lidar_fill(classical, np.zeros_like(lidar))
    with pytest.raises(ValueError, match="^classical: expected finite"):
        sgbm_lidar_fill(-classical, lidar)


# -- Middlebury ------------------------------------------------------------------------------
def test_middlebury_motorcycle():
    """Middlebury 2014's Motorcycle as scikit-image ships it (a required dependency)."""
    left, right, truth = skimage_data.stereo_motorcycle()
    start = time.perf_counter()
    out = sgbm(left, right, max_disparity=64)
    seconds = time.perf_counter() - start
    known = np.isfinite(truth)
    kept = out.valid & known
    bad3 = float((np.abs(out.disparity - truth)[kept] > 3).mean())
    print(f"motorcycle {left.shape[1]}x{left.shape[0]}: kept {out.valid.mean():.3f}, "
          f"bad-3 on kept {bad3:.4f}, {seconds:.2f} s")
    assert out.valid.mean() > 0.75
    assert bad3 < 0.08
    dense = fill_holes(out.disparity)
    assert (dense > 0).all()
