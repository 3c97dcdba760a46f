"""``lsn.fuse``: inputs in every accepted form, the derived right Lidar, the empty scan,
adaptation, and the errors of bad input."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

import lsn
from lsn.pipeline.confidence_domain import measuring
from lsn.pipeline.baselines import nearest_fill

# A network small enough for 2 CPU cores; its pooling windows fit a 64 x 128 working size.
TINY = {
    "image_encoder": {"type": "psm", "channels": 8, "width": 4, "blocks": [1, 1, 1, 1],
                      "pool_sizes": [8, 4, 2, 1]},
    "lidar_encoder": {"type": "sparse_conv", "channels": 4},
    "matching": {"type": "hourglass", "max_disparity": 16, "channels": 4, "hourglasses": 1},
}
KW = dict(model=TINY, pretrained=False, scale=1.0, progress=False)


@pytest.fixture(scope="module")
def pair():
    rng = np.random.default_rng(0)
    left = rng.integers(0, 256, (64, 128, 3), dtype=np.uint8)
    right = np.roll(left, -4, axis=1)
    lidar = np.zeros((64, 128), np.float32)
    lidar[::5, ::3] = 4.0
    return left, right, lidar


def test_output_is_dense_float32_at_the_input_size(pair):
    left, right, lidar = pair
    out = lsn.fuse(left, right, lidar, adapt_steps=0, **KW)
    assert out.shape == (64, 128) and out.dtype == np.float32
    assert np.isfinite(out).all() and (out >= 0).all()


def test_uint8_float_and_tensor_images_agree(pair):
    left, right, lidar = pair
    a = lsn.fuse(left, right, lidar, adapt_steps=0, **KW)
    b = lsn.fuse(left / 255.0, right / 255.0, lidar, adapt_steps=0, **KW)
    c = lsn.fuse(torch.from_numpy(left).permute(2, 0, 1) / 255.0,
                 torch.from_numpy(right).permute(2, 0, 1) / 255.0, torch.from_numpy(lidar),
                 adapt_steps=0, **KW)
    np.testing.assert_allclose(a, b, atol=1e-4)
    np.testing.assert_allclose(a, c, atol=1e-4)


def test_missing_right_lidar_is_derived_from_the_left(pair):
    left, right, lidar = pair
    from lsn.pipeline.inference import right_lidar_from_left

    derived = right_lidar_from_left(torch.from_numpy(lidar)[None, None])[0, 0].numpy()
    a = lsn.fuse(left, right, lidar, adapt_steps=0, **KW)
    b = lsn.fuse(left, right, lidar, derived, adapt_steps=0, **KW)
    np.testing.assert_array_equal(a, b)


def test_an_empty_scan_is_pure_stereo(pair):
    left, right, _ = pair
    empty = np.zeros((64, 128), np.float32)
    a = lsn.fuse(left, right, None, adapt_steps=1, **KW)
    b = lsn.fuse(left, right, empty, adapt_steps=1, **KW)
    np.testing.assert_array_equal(a, b)


def test_adaptation_changes_the_result_reproducibly(pair):
    left, right, lidar = pair
    before = lsn.fuse(left, right, lidar, adapt_steps=0, **KW)
    once = lsn.fuse(left, right, lidar, adapt_steps=2, return_details=True, **KW)
    again = lsn.fuse(left, right, lidar, adapt_steps=2, **KW)
    assert np.abs(once.disparity - before).max() > 1e-3
    np.testing.assert_array_equal(once.disparity, again)
    assert [r["step"] for r in once.records] == [1, 2]
    assert "lidar" in once.records[0] and "warping" in once.records[0]
    assert once.kept_left.shape == once.lidar_left.shape == (64, 128)
    assert once.kept_left.sum() <= (once.lidar_left > 0).sum()


def test_scale_runs_the_prediction_smaller_and_returns_every_map_at_the_input_size(pair):
    left, right, lidar = pair
    big = [np.repeat(np.repeat(x, 2, 0), 2, 1) for x in (left, right)]
    lidar2 = np.zeros((128, 256), np.float32)
    lidar2[::2, ::2] = lidar * 2
    net = lsn.create_model(TINY, pretrained=False)
    kw = {k: v for k, v in KW.items() if k not in ("model", "pretrained")}
    with measuring():  # a random network: its confidence is otherwise withheld
        out = lsn.fuse(*big, lidar2, adapt_steps=0, return_details=True, model=net,
                       **{**kw, "scale": 0.5})
    for name in ("disparity", "confidence", "network", "network_confidence", "lidar_left",
                 "kept_left", "source"):
        assert getattr(out, name).shape == (128, 256), name
    for name in ("disparity", "confidence", "valid"):
        assert getattr(out.classical, name).shape == (128, 256), name
    # the network ran at half the size: it is lsn.predict's prediction at scale 0.5, in px of
    # the input, and not the prediction at full size
    half = lsn.predict(net, *big, lidar2, scale=0.5)[0, 0].numpy()
    full = lsn.predict(net, *big, lidar2)[0, 0].numpy()
    np.testing.assert_allclose(out.network, half, atol=1e-4)
    assert np.abs(out.network - full).max() > 1e-2
    # the Lidar is the input's, and the Verify test keeps a subset of its points
    np.testing.assert_array_equal(out.lidar_left, lidar2)
    assert not (out.kept_left & (lidar2 == 0)).any() and out.kept_left.any()
    # the classical maps are the working scale's, by the nearest pixel, in px of the input
    assert (out.classical.disparity[~out.classical.valid] == 0).all()
    assert out.classical.disparity.max() <= 2 * out.range.max_disparity


def test_a_network_as_model_refuses_the_arguments_it_would_ignore(pair):
    left, right, lidar = pair
    net = lsn.create_model(TINY, pretrained=False)
    for kwargs, needle in ((dict(pretrained=True), "pretrained"), (dict(device="cpu"), "device")):
        with pytest.raises(ValueError, match=needle) as error:
            lsn.fuse(left, right, lidar, model=net, progress=False, **kwargs)
        assert "network as model" in str(error.value)


def test_predict_scale_is_the_old_name_of_scale(pair):
    left, right, lidar = pair
    with pytest.warns(DeprecationWarning, match="scale"):
        old = lsn.fuse(left, right, lidar, **{**KW, "scale": 1.0}, predict_scale=0.5)
    np.testing.assert_array_equal(old, lsn.fuse(left, right, lidar, **{**KW, "scale": 0.5}))


@pytest.mark.parametrize("kwargs, message", [
    (dict(adapt_steps=-1), "adapt_steps"),
    (dict(adapt_steps=1.5), "adapt_steps"),
    (dict(scale=0.0), "scale"),
    (dict(scale=1.5), "scale"),
    (dict(adapt_scale=0.0), "adapt_scale"),
    (dict(adapt_scale=True), "adapt_scale"),
])
def test_bad_options_name_the_argument(pair, kwargs, message):
    left, right, lidar = pair
    with pytest.raises(ValueError, match=message):
        lsn.fuse(left, right, lidar, **{**KW, "adapt_steps": 0, **kwargs})


def test_bad_inputs_name_the_argument(pair):
    left, right, lidar = pair
    with pytest.raises(ValueError, match="right"):
        lsn.fuse(left, right[:, :100], lidar, adapt_steps=0, **KW)
    with pytest.raises(ValueError, match="lidar_left"):
        lsn.fuse(left, right, lidar[:, :100], adapt_steps=0, **KW)
    bad = lidar.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="lidar_left"):
        lsn.fuse(left, right, bad, adapt_steps=0, **KW)
    with pytest.raises(ValueError, match="lidar_left"):
        lsn.fuse(left, right, -lidar, adapt_steps=0, **KW)


def test_a_kitti_png_not_divided_by_256_is_named_with_the_fix(pair):
    left, right, lidar = pair
    raw = (lidar * 256).astype(np.uint16)  # what a KITTI disparity PNG holds
    with pytest.raises(ValueError) as error:
        lsn.fuse(left, right, raw, adapt_steps=0, **KW)
    for needle in ("lidar_left", "128 px", "1024", "divide it by 256", "read_disparity_png"):
        assert needle in str(error.value)


def test_nearest_fill_against_brute_force():
    rng = np.random.default_rng(3)
    sparse = np.zeros((9, 11), np.float32)
    rows, cols = rng.integers(0, 9, 7), rng.integers(0, 11, 7)
    sparse[rows, cols] = rng.uniform(1, 20, 7).astype(np.float32)
    points = np.argwhere(sparse > 0)
    filled = nearest_fill(sparse)
    for r in range(9):
        for c in range(11):
            dist = ((points - (r, c)) ** 2).sum(1)
            nearest = points[dist == dist.min()]
            assert filled[r, c] in {sparse[tuple(p)] for p in nearest}


def test_nearest_fill_rejects_an_empty_scan():
    with pytest.raises(ValueError, match="empty"):
        nearest_fill(np.zeros((4, 4)))


# -- a raw scan with its calibration --------------------------------------------------------
def _rig_and_scan():
    from lsn.data.calibration import Calibration

    f, cx, cy, baseline = 100.0, 64.0, 32.0, 0.5
    calib = Calibration(P_left=[[f, 0, cx, 0], [0, f, cy, 0], [0, 0, 1, 0]],
                        P_right=[[f, 0, cx, -f * baseline], [0, f, cy, 0], [0, 0, 1, 0]])
    rng = np.random.default_rng(3)
    z = rng.uniform(5.0, 20.0, 400)  # identity T_velo_to_cam: points in the camera frame
    u, v = rng.uniform(0, 128, 400), rng.uniform(0, 64, 400)
    points = np.stack([(u - cx) * z / f, (v - cy) * z / f, z, rng.random(400)], axis=1)
    return calib, points.astype(np.float32)


def test_a_raw_scan_with_its_calibration_equals_its_projected_maps(pair):
    from lsn.data.geometry import lidar_disparity_maps

    left, right, _ = pair
    calib, points = _rig_and_scan()
    scan = torch.from_numpy(points[:, :3]).double()
    maps = lidar_disparity_maps(scan, calib, 64, 128)
    # identity T_velo_to_cam: the Lidar sits at the left camera's centre, so nothing is hidden
    # from the left view (lsn.data.visibility): it keeps every point the z-buffer keeps
    kept = lidar_disparity_maps(scan, calib, 64, 128, remove_hidden=False)[0]
    assert (maps[0] > 0).sum() == (kept > 0).sum() > 300
    by_maps = lsn.fuse(left, right, maps[0][0].float().numpy(), maps[1][0].float().numpy(),
                       **KW)
    by_points = lsn.fuse(left, right, points, calibration=calib, **KW)
    assert np.array_equal(by_maps, by_points)


@pytest.mark.parametrize("kwargs, error, message", [
    (dict(lidar_left=None), ValueError, "with a calibration, expected the raw scan"),
    (dict(lidar_left=np.zeros((5, 2))), ValueError, r"lidar_left: expected points of shape"),
    (dict(lidar_left=np.zeros((0, 3))), ValueError, "lidar_left: expected at least one point"),
    (dict(lidar_left=np.full((2, 3), np.nan)), ValueError, "finite coordinates"),
    (dict(lidar_left=np.ones((2, 3)), calibration=3), TypeError, "calibration: expected"),
])
def test_bad_scans_name_the_argument(pair, kwargs, error, message):
    left, right, _ = pair
    calib, _ = _rig_and_scan()
    kwargs = {"calibration": calib, **kwargs}
    with pytest.raises(error, match=message):
        lsn.fuse(left, right, **kwargs, **KW)


def test_clean_lidar_and_bf16_reach_the_network(pair):
    """fuse's network row is lsn.predict's with the same options."""
    left, right, lidar = pair
    torch.manual_seed(0)
    net = lsn.create_model(TINY)
    noisy = lidar.copy()
    noisy[::10, ::6] = 14.0  # points far off the pair's 4 px
    for options in (dict(clean_lidar=True), dict(clean_lidar=False), dict(bf16=True)):
        got = lsn.fuse(left, right, noisy, model=net, classical=None, progress=False,
                       return_details=True, **options).network
        want = lsn.predict(net, left, right, noisy, **options)[0, 0].numpy()
        assert np.array_equal(got, want), options
    plain = lsn.predict(net, left, right, noisy, clean_lidar=False)
    assert not torch.equal(plain, lsn.predict(net, left, right, noisy, clean_lidar=True))


def test_the_classical_partner_is_census_sgm_guided_by_the_checked_lidar(pair):
    """By default fuse merges with census-sgm called on the pair and the Lidar points that
    SGBM (in grey) does not contradict by more than 3 px, over the
    range it chose (guide_lidar="verified": the points the network's Verify test keeps;
    "raw": all the points); an SGBM partner takes no Lidar."""
    from lsn.classical.census_sgm import census_sgm
    from lsn.classical.sgbm import sgbm as opencv_sgbm

    left, right, lidar = pair
    lidar = lidar.copy()
    lidar[::7, ::5] = np.where(lidar[::7, ::5] > 0, 14.0, 0.0)  # points far off the pair's
    result = lsn.fuse(left, right, lidar, return_details=True, **KW)  # 4 px
    d = result.range.max_disparity
    grey = [cv2.cvtColor(x, cv2.COLOR_RGB2GRAY) for x in (left, right)]
    stereo = opencv_sgbm(*grey, d, lr_check=False)  # in grey, OpenCV's own check
    wrong = stereo.valid & (lidar > 0) & (np.abs(lidar - stereo.disparity) > 3)  # brute force
    assert 0 < wrong.sum() < (lidar > 0).sum()
    checked = np.where(wrong, 0.0, lidar).astype(lidar.dtype)
    want = census_sgm(left, right, d, lidar_left=checked)
    np.testing.assert_array_equal(result.classical.disparity, want.disparity)
    verified = lsn.fuse(left, right, lidar, return_details=True, guide_lidar="verified", **KW)
    assert 0 < verified.kept_left.sum() < (lidar > 0).sum()  # some points are not trusted
    np.testing.assert_array_equal(verified.classical.disparity, census_sgm(
        left, right, d, lidar_left=np.where(verified.kept_left, lidar, 0.0)).disparity)
    raw = lsn.fuse(left, right, lidar, return_details=True, guide_lidar="raw", **KW)
    np.testing.assert_array_equal(raw.classical.disparity, census_sgm(
        left, right, d, lidar_left=lidar).disparity)
    with pytest.raises(ValueError, match="guide_lidar: expected one of checked, verified, raw, "
                       "got 'x'"):
        lsn.fuse(left, right, lidar, guide_lidar="x", **KW)
    plain = census_sgm(left, right, d)
    assert not np.array_equal(want.disparity, plain.disparity)  # the Lidar guided it
    sgbm = lsn.fuse(left, right, lidar, return_details=True, classical="sgbm", **KW)
    np.testing.assert_array_equal(sgbm.classical.disparity, opencv_sgbm(left, right, d).disparity)


def test_kept_points_are_the_verify_pass_without_running_it_again(pair, monkeypatch):
    """The details' kept Lidar points are what the Verify phase of the feedback loop
    (lsn.filters.loop.clean_lidar: a pass on the raw Lidar, then the model's filter) keeps, read
    from the prediction that ran anyway: no second pass of the network."""
    from lsn.filters import loop as feedback
    from lsn.build import build_filter
    from lsn.factory import create_model
    from lsn.pipeline.inference import right_lidar_from_left

    left, right, _ = pair
    lidar = np.zeros((64, 128), np.float32)
    lidar[::5, ::3] = 4.0
    lidar[::10, ::6] = 12.0  # points the network disagrees with
    with lsn.random_state.seeded(0, torch.device("cpu")):
        net = create_model(TINY, pretrained=False).eval()
    images = [torch.from_numpy(x).permute(2, 0, 1)[None].float() / 255 for x in (left, right)]
    lidar_l = torch.from_numpy(lidar)[None, None]
    want = feedback.clean_lidar(net, build_filter(net.spec.filter), *images, lidar_l,
                                right_lidar_from_left(lidar_l)).mask_left[0, 0].numpy()
    calls = []
    monkeypatch.setattr(feedback, "clean_lidar", lambda *a, **k: calls.append(1))
    result = lsn.fuse(left, right, lidar, model=net, classical=None, max_disparity=None,
                      progress=False, return_details=True)
    assert calls == []
    np.testing.assert_array_equal(result.kept_left, want)
    assert 0 < want.sum() < (lidar > 0).sum()


def test_the_matcher_runs_on_the_device_of_the_call():
    """fuse(device=...) reaches the census SGM (its spec leaves the device open), a device the
    spec names is kept, and a matcher without one (SGBM) is built as it is (issue 39)."""
    import torch

    from lsn.pipeline.fusion import _matcher_on

    assert _matcher_on("census-sgm", torch.device("cpu")).spec.device == "cpu"
    named = _matcher_on({"type": "census-sgm", "device": "cuda:1"}, torch.device("cpu"))
    assert named.spec.device == "cuda:1"
    assert type(_matcher_on("sgbm", torch.device("cpu"))).__name__ == "SGBM"
