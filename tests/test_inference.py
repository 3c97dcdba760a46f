"""lsn.pipeline.inputs, lsn.pipeline.resize and lsn.pipeline.inference: input conversion, resizing, prediction."""

import warnings

import numpy as np
import pytest
import torch

import lsn
from lsn.pipeline.inference import predict, right_lidar_from_left
from lsn.pipeline.inputs import as_disparity, as_image
from lsn.pipeline.resize import resize_sparse_disparity
from model_tiny import tiny_spec

TINY = tiny_spec(matching={"type": "hourglass", "max_disparity": 16, "channels": 4,
                           "hourglasses": 1})


def tiny_net(spec=TINY, seed: int = 0):
    torch.manual_seed(seed)
    return lsn.create_model(spec)


# -- as_image ----------------------------------------------------------------------------------
def test_as_image_layouts_and_dtypes():
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    t = as_image(rgb, "left")
    assert t.shape == (1, 3, 2, 3) and t.dtype == torch.float32
    assert torch.allclose(t[0].permute(1, 2, 0), torch.from_numpy(rgb).float() / 255)
    grey = np.full((4, 5), 0.5)
    g = as_image(grey, "left")
    assert g.shape == (1, 3, 4, 5) and torch.all(g == 0.5)
    assert as_image(np.zeros((4, 5, 4), np.uint8)).shape == (1, 3, 4, 5)  # alpha dropped
    assert as_image(np.full((4, 5), 65535, np.uint16)).max() == 1.0
    for x in (torch.rand(3, 4, 5), torch.rand(1, 3, 4, 5), torch.rand(4, 5)):
        assert as_image(x).shape == (1, 3, 4, 5)
    assert as_image(torch.full((3, 2, 2), 255, dtype=torch.uint8)).max() == 1.0


@pytest.mark.parametrize("bad, error, fragment", [
    (np.full((4, 4, 3), 2.0), ValueError, "[0, 1]"),
    (np.full((4, 4, 3), np.nan), ValueError, "finite"),
    (np.zeros((4, 4, 2)), ValueError, "(H, W, 3)"),
    (torch.zeros(2, 3, 4, 4), ValueError, "(3, H, W)"),
    ("left.png", TypeError, "NumPy array or torch.Tensor"),
    (np.zeros((4, 4, 3), np.int64), TypeError, "uint8"),
])
def test_as_image_errors_name_the_argument(bad, error, fragment):
    with pytest.raises(error) as info:
        as_image(bad, "right")
    assert str(info.value).startswith("right: ") and fragment in str(info.value)


# -- as_disparity --------------------------------------------------------------------------------
def test_as_disparity_layouts():
    assert as_disparity(None, "lidar_left") is None
    d = np.zeros((4, 5), np.float32)
    d[1, 2] = 3.5
    for x in (d, torch.from_numpy(d), torch.from_numpy(d)[None], torch.from_numpy(d)[None, None]):
        t = as_disparity(x, "lidar_left")
        assert t.shape == (1, 1, 4, 5) and t.dtype == torch.float32 and t[0, 0, 1, 2] == 3.5


@pytest.mark.parametrize("value, fragment", [(np.nan, "finite"), (np.inf, "finite"),
                                             (-1.0, ">= 0")])
def test_as_disparity_rejects_bad_values(value, fragment):
    d = np.zeros((4, 5))
    d[0, 0] = value
    with pytest.raises(ValueError) as info:
        as_disparity(d, "lidar_right")
    assert str(info.value).startswith("lidar_right: ") and fragment in str(info.value)


def test_as_disparity_rejects_bad_shapes():
    with pytest.raises(ValueError, match="lidar_left: expected a disparity map of shape"):
        as_disparity(np.zeros((2, 4, 5)), "lidar_left")


# -- right Lidar, sparse resizing ----------------------------------------------------------------
def test_right_lidar_from_left_is_a_zbuffered_warp():
    d = torch.zeros(1, 1, 2, 10)
    d[0, 0, 0, 6] = 2.0   # -> column 4
    d[0, 0, 0, 5] = 1.0   # -> column 4 too, farther: hidden
    d[0, 0, 1, 1] = 3.0   # -> column -2: outside
    r = right_lidar_from_left(d)
    assert r.shape == d.shape and r[0, 0, 0, 4] == 2.0 and int((r > 0).sum()) == 1
    assert right_lidar_from_left(d[0, 0].numpy()).shape == (1, 1, 2, 10)


def test_resize_sparse_disparity_keeps_points_and_scales_values():
    d = torch.zeros(1, 1, 8, 8)
    d[0, 0, 2, 4], d[0, 0, 3, 5] = 4.0, 6.0
    small = resize_sparse_disparity(d, (4, 4))
    assert small.shape == (1, 1, 4, 4)
    assert small[0, 0, 1, 2] == 3.0 and int((small > 0).sum()) == 1  # nearest wins, x 1/2


# -- predict -------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pair():
    rng = np.random.default_rng(1)
    wide = (rng.random((32, 56, 3)) * 255).astype(np.uint8)
    left, right = wide[:, 2:50], wide[:, 6:54]        # true disparity 4 px: left(x) = right(x - 4)
    lidar = np.zeros((32, 48), np.float32)
    lidar[::4, ::6] = 4.0
    return left, right, lidar


def test_predict_shapes_and_no_grad(pair):
    left, right, lidar = pair
    net = tiny_net()
    out = predict(net, left, right, lidar)
    assert out.shape == (1, 1, 32, 48) and out.dtype == torch.float32
    assert not out.requires_grad and torch.isfinite(out).all()
    # a missing right map is the left one forward-warped: the same as passing it
    same = predict(net, left, right, lidar, right_lidar_from_left(lidar))
    assert torch.allclose(out, same)
    stereo = predict(net, left, right)
    assert stereo.shape == out.shape
    half = predict(net, left, right, lidar, scale=0.5)
    assert half.shape == out.shape


def test_predict_bf16_is_close_to_fp32(pair):
    left, right, lidar = pair
    net = tiny_net()
    full = predict(net, left, right, lidar)
    bf16 = predict(net, left, right, lidar, bf16=True)
    assert bf16.dtype == torch.float32 and bf16.shape == full.shape
    difference = (bf16 - full).abs()
    assert float(difference.mean()) < 0.25, float(difference.mean())  # px, range 0-16
    assert float(difference.median()) < 0.1


def test_predict_with_clean_lidar_and_the_specs_at_test(pair):
    """``clean_lidar=None`` follows the spec's ``feedback.at_test``: a Verify pass first
    where it is on, the raw Lidar (the paper at test time) where it is off."""
    left, right, lidar = pair
    lidar = lidar.copy()
    lidar[lidar > 0] += np.random.default_rng(3).choice([0.0, 9.0], int((lidar > 0).sum()))
    off = tiny_net()
    on = tiny_net({**TINY, "feedback": {"at_test": True}})
    cleaned = predict(off, left, right, lidar, clean_lidar=True)
    raw = predict(off, left, right, lidar)
    assert cleaned.shape == (1, 1, 32, 48) and torch.isfinite(cleaned).all()
    assert not torch.equal(cleaned, raw)
    torch.testing.assert_close(predict(on, left, right, lidar), cleaned, rtol=0, atol=0)
    torch.testing.assert_close(predict(on, left, right, lidar, clean_lidar=False), raw,
                               rtol=0, atol=0)


def test_read_only_arrays_are_taken_quietly(pair):
    """``np.asarray(PIL.Image)`` gives read-only arrays: no warning from torch about them."""
    left, right, lidar = (x.copy() for x in pair)
    for array in (left, right, lidar):
        array.setflags(write=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = predict(tiny_net(), left, right, lidar)
    assert torch.isfinite(out).all()


def test_predict_size_mismatch_names_the_argument(pair):
    left, right, lidar = pair
    with pytest.raises(ValueError, match=r"right: expected the size of left, 32 x 48 \(H x W\), got 32 x 40"):
        predict(tiny_net(), left, right[:, :40])
    with pytest.raises(ValueError, match="lidar_left: expected the size of left"):
        predict(tiny_net(), left, right, lidar[:30])


def test_points_that_miss_the_images_warn_and_bad_clouds_name_the_argument():
    from lsn.data.calibration import Calibration
    from lsn.pipeline.inputs import as_points, lidar_maps_from_points

    calib = Calibration(P_left=[[100.0, 0, 32, 0], [0, 100.0, 16, 0], [0, 0, 1, 0]],
                        P_right=[[100.0, 0, 32, -50.0], [0, 100.0, 16, 0], [0, 0, 1, 0]])
    behind = np.array([[0.0, 0.0, -5.0, 1.0], [1.0, 0.0, -3.0, 1.0]], np.float32)
    with pytest.warns(UserWarning, match="none of the 2 points projects into the 32 x 64"):
        left, right = lidar_maps_from_points(behind, calib, (32, 64))
    assert left.shape == right.shape == (1, 1, 32, 64) and not left.any()
    ahead = np.array([[0.0, 0.0, 10.0]])
    left, _ = lidar_maps_from_points(ahead, calib, (32, 64))
    assert left[0, 0, 16, 32] == pytest.approx(100.0 * 0.5 / 10.0)  # f B / z at (cx, cy)
    assert as_points(torch.ones(3, 4)).shape == (3, 3)
    with pytest.raises(TypeError, match="points: expected float coordinates"):
        as_points(np.ones((2, 3), bool))
    with pytest.raises(TypeError, match="expected points"):
        as_points("scan.bin")


def test_a_grey_view_beside_a_colour_one_is_refused():
    from lsn.pipeline.inputs import prepare_pair

    rng = np.random.default_rng(0)
    colour = rng.integers(0, 256, (8, 12, 3), dtype=np.uint8)
    grey = colour[..., 0]
    for left, right in ((grey, np.roll(grey, 1, 1)), (colour, np.roll(colour, 1, 1)),
                        (np.stack([grey] * 3, -1), np.roll(grey, 1, 1))):
        prepare_pair(left, right)  # both grey (a grey image as 3 equal channels too) or colour
    with pytest.raises(ValueError, match=r"^right: expected a grey image like left, got a "
                                         r"colour one \(a pair is matched in one colour space"):
        prepare_pair(grey, colour)
    with pytest.raises(ValueError, match=r"^right: expected a colour image like left, got a "
                                         r"grey one"):
        lsn.fuse(colour, grey, progress=False)
