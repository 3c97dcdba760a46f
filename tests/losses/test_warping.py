"""Warping loss L_w = L_i + 0.1 L_c + 1.0 L_g (Eq. 3), a composite of registered parts."""

from typing import Literal

import pytest
import torch

import lsn
from lsn.losses import (ImageLoss, View, WarpingLoss, census_loss, gradient_loss,
                        photometric_loss)
from lsn.config.registries import LOSSES
from lsn.config.spec import Spec, SpecError
from lsn.warp import warp


def test_is_the_weighted_sum_of_its_parts(pair):
    warped, valid = warp(pair.right, pair.disparity + 0.7)
    loss = lsn.build_loss("warping")
    expected = (photometric_loss(pair.left, warped, valid)
                + 0.1 * census_loss(pair.left, warped, valid)
                + 1.0 * gradient_loss(pair.left, warped, valid))
    torch.testing.assert_close(loss(pair.left, warped, valid), expected)
    parts = loss.parts(pair.left, warped, valid)
    assert list(parts) == ["photometric", "census", "gradient"]
    weighted = WarpingLoss(lambda_1=0.5, lambda_2=0.0, gradient=None)
    torch.testing.assert_close(weighted(pair.left, warped, valid),
                               parts["photometric"] + 0.5 * parts["census"])


def test_evaluate_on_a_view_warps_once_and_reports_parts(pair):
    view = View("left", pair.left, pair.right, pair.disparity + 0.5, pair.disparity)
    value, parts = WarpingLoss().evaluate(view)
    warped, _ = warp(pair.right, pair.disparity + 0.5)
    torch.testing.assert_close(value, WarpingLoss()(pair.left, warped, view.occlusion))
    assert set(parts) == {"photometric", "census", "gradient"}


def test_gradcheck_through_the_warp():
    g = torch.Generator().manual_seed(0)
    left, right = (torch.rand(1, 3, 4, 9, generator=g, dtype=torch.float64) for _ in range(2))
    d = (1.2 + 1.5 * torch.rand(1, 1, 4, 9, generator=g, dtype=torch.float64)).requires_grad_()
    loss = WarpingLoss(census={"type": "census", "window": 3, "beta": 0.1})

    def f(d):
        view = View("left", left, right, d)
        return loss.evaluate(view)[0]

    assert torch.autograd.gradcheck(f, (d,), fast_mode=True)


def test_empty_occlusion_mask_gives_zero_with_finite_gradient(pair):
    d = torch.full_like(pair.disparity, 500.0, requires_grad=True)  # every sample out of view
    value, parts = WarpingLoss().evaluate(View("left", pair.left, pair.right, d))
    value.backward()
    assert float(value.detach()) == 0.0 and all(float(v.detach()) == 0.0 for v in parts.values())
    assert bool(torch.isfinite(d.grad).all())


class ZeroMeanSpec(Spec):
    type: Literal["test_zero_mean_difference"] = "test_zero_mean_difference"


class ZeroMeanDifference(ImageLoss):
    """A third-party image term: the absolute difference of the mean intensities."""

    Spec = ZeroMeanSpec

    def forward(self, image, warped, mask=None):
        return (image.mean() - warped.mean()).abs()


@pytest.fixture
def third_party_part():
    LOSSES.register(ZeroMeanDifference)
    yield "test_zero_mean_difference"
    LOSSES._entries.pop("test_zero_mean_difference")


def test_a_registered_third_party_part_joins(third_party_part, pair):
    loss = lsn.build_loss({"type": "warping", "census": {"type": third_party_part}})
    image = pair.left
    parts = loss.parts(image, image * 0.5)
    torch.testing.assert_close(parts["census"], (image.mean() - 0.5 * image.mean()).abs())


def test_spec_errors():
    with pytest.raises(SpecError, match="every part .* is off"):
        WarpingLoss(photometric=None, census=None, gradient=None)
    with pytest.raises(SpecError, match="loss.lambda_1"):
        lsn.build_loss({"type": "warping", "lambda_1": -1})
    with pytest.raises(SpecError, match="unknown loss 'censsu'.*did you mean 'census'"):
        lsn.build_loss({"type": "warping", "census": "censsu"})
    with pytest.raises(TypeError, match=r"warping.census: expected a term .*ImageLoss.*got loss "
                                        "'smoothness'"):
        WarpingLoss(census="smoothness")
