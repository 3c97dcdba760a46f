"""Lidar loss L_l (Eqs. 7-8): truncated L2 under the Verify mask M, with an L1 warm-up."""

import numpy as np
import pytest
import torch

import lsn
from lsn.losses import LidarLoss, View, lidar_loss, truncated_l2
from lsn.config.spec import SpecError


def lidar_reference(disparity, lidar, mask, epsilon, l1=False):
    total, count = 0.0, 0
    for idx in np.ndindex(lidar.shape):
        if lidar[idx] > 0 and mask[idx]:
            x = disparity[idx] - lidar[idx]
            total += abs(x) if l1 else (0.5 * x * x if abs(x) < epsilon else 0.5 * epsilon ** 2)
            count += 1
    return total / count if count else 0.0


def random_case(seed=0, shape=(2, 1, 5, 7)):
    g = torch.Generator().manual_seed(seed)
    disparity = torch.rand(shape, generator=g, dtype=torch.float64) * 20
    lidar = (disparity + torch.randn(shape, generator=g, dtype=torch.float64) * 3).clamp(min=0)
    lidar = lidar * (torch.rand(shape, generator=g) < 0.6)
    mask = torch.rand(shape, generator=g) < 0.7
    return disparity, lidar, mask


@pytest.mark.parametrize("epsilon", [0.5, 3.0, 100.0])
def test_matches_brute_force(epsilon):
    disparity, lidar, mask = random_case()
    out = lidar_loss(disparity, lidar, mask, epsilon)
    assert float(out) == pytest.approx(
        lidar_reference(disparity.numpy(), lidar.numpy(), mask.numpy(), epsilon), rel=1e-12)
    no_mask = lidar_loss(disparity, lidar, None, epsilon)
    assert float(no_mask) == pytest.approx(lidar_reference(
        disparity.numpy(), lidar.numpy(), np.ones(lidar.shape, bool), epsilon), rel=1e-12)
    l1 = lidar_loss(disparity, lidar, mask, l1=True)
    assert float(l1) == pytest.approx(
        lidar_reference(disparity.numpy(), lidar.numpy(), mask.numpy(), 0, l1=True), rel=1e-12)


def test_truncation_has_no_gradient_beyond_epsilon():
    x = torch.tensor([0.5, -2.0, 3.5, -10.0], dtype=torch.float64, requires_grad=True)
    out = truncated_l2(x, 3.0)
    torch.testing.assert_close(out.detach(), torch.tensor([0.125, 2.0, 4.5, 4.5],
                                                          dtype=torch.float64))
    out.sum().backward()
    torch.testing.assert_close(x.grad, torch.tensor([0.5, -2.0, 0.0, 0.0], dtype=torch.float64))


def test_zero_at_the_true_disparity_and_larger_off_it():
    disparity, lidar, mask = random_case()
    lidar_true = disparity * (lidar > 0)
    assert float(lidar_loss(disparity, lidar_true, mask)) == 0.0
    assert float(lidar_loss(disparity + 1.0, lidar_true, mask)) == pytest.approx(0.5)


def test_no_points_gives_zero_and_a_finite_gradient():
    disparity, lidar, mask = random_case()
    disparity.requires_grad_()
    for empty in (lidar_loss(disparity, torch.zeros_like(lidar), mask),
                  lidar_loss(disparity, lidar, torch.zeros_like(mask))):
        empty.backward()
        assert float(empty.detach()) == 0.0 and bool(torch.isfinite(disparity.grad).all())
    view = View("left", torch.rand(2, 3, 5, 7), torch.rand(2, 3, 5, 7), disparity)
    assert float(LidarLoss().evaluate(view)[0].detach()) == 0.0  # no Lidar on the view


def test_gradcheck():
    disparity, lidar, mask = random_case(seed=3)
    disparity.requires_grad_()
    assert torch.autograd.gradcheck(lambda d: lidar_loss(d, lidar, mask, 3.0), (disparity,))
    assert torch.autograd.gradcheck(lambda d: lidar_loss(d, lidar, mask, l1=True), (disparity,))


def test_warm_up_uses_l1_for_the_first_steps():
    disparity, lidar, mask = random_case()
    loss = LidarLoss(epsilon=2.0, warmup_steps=200)
    l1 = lidar_loss(disparity, lidar, mask, l1=True)
    tl2 = lidar_loss(disparity, lidar, mask, 2.0)
    assert torch.equal(loss(disparity, lidar, mask, step=0), l1)
    assert torch.equal(loss(disparity, lidar, mask, step=199), l1)
    assert torch.equal(loss(disparity, lidar, mask, step=200), tl2)
    assert torch.equal(loss(disparity, lidar, mask), tl2)  # no step: after the warm-up
    assert torch.equal(LidarLoss(2.0)(disparity, lidar, mask, step=0), tl2)


def test_errors():
    disparity, lidar, mask = random_case()
    with pytest.raises(TypeError, match="lidar: expected a floating-point tensor"):
        lidar_loss(disparity, lidar.long())
    with pytest.raises(TypeError, match="mask: expected a bool mask, got torch.float64"):
        lidar_loss(disparity, lidar, mask.double())
    with pytest.raises(ValueError, match="lidar: expected batch and size"):
        lidar_loss(disparity, lidar[:1])
    with pytest.raises(SpecError, match="lidar.epsilon"):
        LidarLoss(epsilon=0)
    with pytest.raises(SpecError, match="loss.warmup_steps"):
        lsn.build_loss({"type": "lidar", "warmup_steps": -5})
