"""Calibration of the merge's probabilities (lsn.merging.calibration), the reliability diagram
and ECE (lsn.metrics), and the depth's sigma from them (issue 30, item 4): each against a
brute-force reference."""

import math

import numpy as np
import pytest
import torch

from lsn.data.geometry import depth_sigma, disparity_to_depth
from lsn.merging.calibration import apply, apply_table, disparity_sigma, isotonic
from lsn.metrics import expected_calibration_error, reliability


def isotonic_brute_force(y):
    """The min-max formula of isotonic regression: y_i = max_{j<=i} min_{k>=i} mean(y[j:k+1])."""
    n = len(y)
    return np.array([max(min(np.mean(y[j:k + 1]) for k in range(i, n)) for j in range(i + 1))
                     for i in range(n)])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_isotonic_is_the_least_squares_monotone_fit(seed):
    rng = np.random.default_rng(seed)
    p = rng.random(25)
    right = (rng.random(25) < p).astype(float)
    x, y = isotonic(p, right, knots=25)
    order = np.argsort(p, kind="stable")
    np.testing.assert_allclose(x, p[order])
    np.testing.assert_allclose(y, isotonic_brute_force(right[order]), atol=1e-12)
    assert np.all(np.diff(y) >= 0)


def test_isotonic_pools_tied_probabilities_whatever_their_order():
    """Issue 38: tied p were fitted by their order (1.0 at 0.9 where the rate is 0.5)."""
    p = np.array([0.2, 0.2, 0.9, 0.9, 0.9, 0.9])
    right = np.array([1, 0, 0, 0, 1, 1])
    x, y = isotonic(p, right)
    assert x == [0.2, 0.9] and y == pytest.approx([0.5, 0.5])
    rng = np.random.default_rng(0)
    p = rng.integers(0, 5, 300) / 4  # five levels, many ties
    right = rng.random(300) < p
    first = isotonic(p, right)
    for _ in range(3):
        order = rng.permutation(300)
        again = isotonic(p[order], right[order])
        assert again[0] == first[0] and again[1] == pytest.approx(first[1])
    # each level's fit is its own rate where the rates already rise
    rates = [right[p == v].mean() for v in np.unique(p)]
    if np.all(np.diff(rates) >= 0):
        assert first[1] == pytest.approx(rates)


def test_isotonic_calibrates_an_overconfident_probability():
    rng = np.random.default_rng(0)
    truth = rng.random(20000)
    right = rng.random(20000) < truth
    raw = np.sqrt(truth)  # over-confident: says sqrt(q) where q is right
    curve = isotonic(raw, right)
    assert len(curve[0]) <= 32
    assert expected_calibration_error(raw, right) > 0.1
    assert expected_calibration_error(apply(raw, curve), right) < 0.02
    with pytest.raises(ValueError, match="p, right: expected two equal non-empty"):
        isotonic(np.zeros(3), np.zeros(2))


def test_apply_table_uses_each_sources_curve():
    p = np.array([[0.2, 0.8], [0.8, 0.2]], np.float32)
    source = np.array([[0, 0], [1, 2]], np.uint8)
    table = {"network": ([0.0, 1.0], [0.0, 0.5]), "classical": ([0.0, 1.0], [1.0, 1.0])}
    out = apply_table(p, source, table, ("network", "classical", "fill"))
    np.testing.assert_allclose(out, [[0.1, 0.4], [1.0, 0.2]])  # the fill keeps its raw p


def test_reliability_and_ece_against_brute_force():
    rng = np.random.default_rng(0)
    p = rng.random(500)
    right = rng.random(500) < p ** 2
    mean_p, share, count = reliability(p, right, bins=5)
    ece = 0.0
    for b in range(5):
        inside = (p >= b / 5) & ((p < (b + 1) / 5) | (b == 4))
        assert count[b] == inside.sum()
        assert mean_p[b] == pytest.approx(p[inside].mean())
        assert share[b] == pytest.approx(right[inside].mean())
        ece += inside.sum() * abs(right[inside].mean() - p[inside].mean()) / 500
    assert expected_calibration_error(p, right, bins=5) == pytest.approx(ece)
    with pytest.raises(ValueError, match=r"confidence: expected .* all in \[0, 1\]"):
        reliability([1.5], [1])
    with pytest.raises(ValueError, match="right: expected the shape of confidence"):
        reliability([0.5, 0.5], [1])


def test_disparity_sigma_gives_back_the_probability():
    p = np.array([0.2, 0.5, 0.9, 0.99])
    sigma = disparity_sigma(p).astype(np.float64)
    # P(|N(0, sigma^2)| <= 3) = erf(3 / (sigma sqrt 2))
    got = [math.erf(3.0 / (s * math.sqrt(2.0))) for s in sigma]
    np.testing.assert_allclose(got, p, rtol=1e-5)
    assert np.all(np.diff(sigma) < 0)  # surer, narrower


def test_depth_sigma_is_the_first_order_propagation():
    d = torch.tensor([[5.0, 20.0, 0.0]], dtype=torch.float64)
    s = torch.tensor([[0.01, 0.02, 1.0]], dtype=torch.float64)
    got = depth_sigma(d, s, 721.5, 0.54)
    numeric = (disparity_to_depth(d - s, 721.5, 0.54) - disparity_to_depth(d + s, 721.5, 0.54)) / 2
    np.testing.assert_allclose(got[0, :2], numeric[0, :2], rtol=1e-3)
    assert got[0, 2] == 0  # no disparity, no depth
    with pytest.raises(ValueError, match="disparity_sigma: expected the disparity's shape"):
        depth_sigma(d, s[:, :2], 721.5, 0.54)
