"""Census loss L_c (Eq. 5) with the soft census transform."""

import numpy as np
import pytest
import torch

import lsn
from lsn.losses import CensusLoss, census_loss, census_offsets, census_transform
from lsn.config.spec import SpecError
from lsn.warp import warp

from losses_synthetic import erode

BETA = 0.9 / 255


def census_reference(image, window=7, stride=1, beta=BETA):
    """Loops: luminance, replicate border, taps in row-major order without the centre."""
    gray = 0.299 * image[:, 0] + 0.587 * image[:, 1] + 0.114 * image[:, 2]
    b, h, w = gray.shape
    r = window // 2
    taps = [(dy, dx) for dy in range(-r, r + 1, stride) for dx in range(-r, r + 1, stride)
            if (dy, dx) != (0, 0)]
    out = np.zeros((b, len(taps), h, w))
    for i, y, x in np.ndindex(b, h, w):
        for k, (dy, dx) in enumerate(taps):
            yy, xx = min(max(y + dy, 0), h - 1), min(max(x + dx, 0), w - 1)
            delta = gray[i, yy, xx] - gray[i, y, x]
            out[i, k, y, x] = delta / np.sqrt(delta ** 2 + beta ** 2)
    return out


def test_offsets():
    assert len(census_offsets(7)) == 48
    sampled = census_offsets(7, 2)
    assert len(sampled) == 16 and {dy for dy, _ in sampled} == {-3, -1, 1, 3}
    assert census_offsets(3) == [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1),
                                 (1, 0), (1, 1)]


@pytest.mark.parametrize("window,stride", [(7, 1), (7, 2), (3, 1), (5, 4)])
def test_transform_matches_brute_force(window, stride):
    image = torch.rand(2, 3, 5, 8, generator=torch.Generator().manual_seed(window + stride),
                       dtype=torch.float64)
    out = census_transform(image, window, stride)
    np.testing.assert_allclose(out.numpy(), census_reference(image.numpy(), window, stride),
                               atol=1e-12)
    assert out.shape[1] == len(census_offsets(window, stride))


def test_loss_matches_brute_force():
    g = torch.Generator().manual_seed(2)
    image, warped = (torch.rand(1, 3, 6, 7, generator=g, dtype=torch.float64) for _ in range(2))
    mask = torch.rand(1, 1, 6, 7, generator=g) > 0.3
    diff = census_reference(warped.numpy()) - census_reference(image.numpy())
    per_pixel = np.sqrt(diff ** 2 + 1e-6).mean(axis=1, keepdims=True)
    expected = (per_pixel * mask.numpy()).sum() / mask.numpy().sum()
    assert float(census_loss(image, warped, mask)) == pytest.approx(expected, rel=1e-12)
    assert torch.equal(CensusLoss()(image, warped, mask), census_loss(image, warped, mask))


def test_one_channel_images():
    image = torch.rand(1, 1, 6, 6, dtype=torch.float64)
    assert census_transform(image, 3).shape == (1, 8, 6, 6)
    with pytest.raises(ValueError, match="image: expected 1 or 3 channels, got 2"):
        census_transform(torch.rand(1, 2, 6, 6))


def test_minimal_at_the_true_disparity(pair):
    truth, valid = warp(pair.right, pair.disparity)
    valid = erode(valid, 3)  # the window must not reach the out-of-view border
    at_truth = float(census_loss(pair.left, truth, valid))
    assert at_truth == pytest.approx(0.001, abs=1e-6)
    for wrong in (pair.disparity + 1.0, pair.disparity * 1.5):
        warped, valid = warp(pair.right, wrong)
        assert float(census_loss(pair.left, warped, valid)) > at_truth + 0.1


def test_invariant_to_a_global_brightness_change(pair):
    """A brighter right image changes the photometric loss, not the census loss."""
    truth, valid = warp(pair.right, pair.disparity)
    brighter, _ = warp(pair.right + 0.15, pair.disparity)
    for stride in (1, 2):
        assert float(census_loss(pair.left, brighter, valid, stride=stride)) == pytest.approx(
            float(census_loss(pair.left, truth, valid, stride=stride)), abs=1e-9)


def test_gradcheck_and_empty_mask():
    g = torch.Generator().manual_seed(4)
    image = torch.rand(1, 3, 3, 4, generator=g, dtype=torch.float64, requires_grad=True)
    warped = torch.rand(1, 3, 3, 4, generator=g, dtype=torch.float64, requires_grad=True)
    mask = torch.rand(1, 1, 3, 4, generator=g) > 0.4
    # beta of 0.1 keeps the finite differences well inside the soft comparison's curvature
    assert torch.autograd.gradcheck(lambda i, w: census_loss(i, w, mask, 3, beta=0.1),
                                    (image, warped))
    assert torch.autograd.gradcheck(lambda i, w: census_loss(i, w, mask, 7, 2, beta=0.1),
                                    (image, warped), fast_mode=True)
    empty = census_loss(image, warped, torch.zeros_like(mask))
    empty.backward()
    assert float(empty.detach()) == 0.0 and bool(torch.isfinite(warped.grad).all())


def test_spec_validation():
    assert lsn.build_loss({"type": "census", "stride": 2}).stride == 2
    with pytest.raises(SpecError, match="window: expected an odd size >= 3, got 6"):
        lsn.build_loss({"type": "census", "window": 6})
    with pytest.raises(SpecError, match="stride: expected a divisor of window - 1 = 6, got 4"):
        CensusLoss(stride=4)
    with pytest.raises(SpecError, match="census.beta"):
        CensusLoss(beta=0.0)
