"""Calibration of a merge's probabilities: isotonic regression, fitted on held-out choices.

A probability p that "this pixel is within 3 px" is calibrated when, of the pixels given p,
a share p is (Zadrozny, Elkan, KDD 2002; Guo et al., "On Calibration of Modern Neural
Networks", ICML 2017). :func:`isotonic` fits the monotone map from a model's raw p to the
share right (pool-adjacent-violators, :func:`scipy.optimize.isotonic_regression`: the least-squares
non-decreasing step function, tied probabilities pooled), on pixels the model did not train
on (:func:`lsn.merging.fit.leave_one_group_out`'s held-out groups), and keeps it as at most
``knots`` points; :func:`apply` reads it by linear
interpolation. A :class:`Table` maps each source a merge took (the network, the classical
matcher, its fill) to its own curve: a merge that picks the likelier of two estimates takes
the larger of two noisy probabilities, which is over-confident by construction, and the rule
takes each source under its own conditions.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
from scipy.optimize import isotonic_regression

from lsn.errors import InputError

WITHIN = 3.0
"""px: the probabilities are of being within this of the truth (bad-3's rule)."""

KNOTS = 32
"""Points kept of a fitted curve."""

Curve = tuple[list[float], list[float]]
"""``(x, y)``: raw probabilities, ascending, and the calibrated ones at them."""

Table = Mapping[str, Curve]
"""Source name ("network", "classical", "fill") -> its :data:`Curve`."""


def isotonic(p: np.ndarray, right: np.ndarray, knots: int = KNOTS) -> Curve:
    """The non-decreasing least-squares fit of ``right`` (0/1) on ``p`` (pool adjacent
    violators over the distinct values of ``p``, each the mean of its pixels), kept at
    ``knots`` of those values, evenly spaced by rank.

    Args:
        p: (N,) raw probabilities in [0, 1].
        right: (N,) whether each pixel was within 3 px (bool or 0/1).

    Example:
        >>> x, y = isotonic(np.array([0.1, 0.2, 0.3, 0.4]), np.array([0, 1, 0, 1]), knots=4)
        >>> [round(v, 2) for v in y]
        [0.0, 0.5, 0.5, 1.0]
    """
    p = np.asarray(p, np.float64).ravel()
    right = np.asarray(right, np.float64).ravel()
    if p.shape != right.shape or p.size == 0:
        raise InputError(f"p, right: expected two equal non-empty (N,) arrays, got "
                         f"{p.shape} and {right.shape}")
    # ties pooled first (a step function of p cannot tell tied pixels apart: their fit is
    # their mean, whatever their order), then SciPy's pool-adjacent-violators on the unique
    # values weighted by their counts
    levels, inverse, counts = np.unique(p, return_inverse=True, return_counts=True)
    means = np.bincount(inverse, weights=right) / counts
    fitted = isotonic_regression(means, weights=counts.astype(np.float64)).x
    pick = np.unique(np.linspace(0, levels.size - 1, knots).round().astype(int))
    return levels[pick].tolist(), fitted[pick].tolist()


def apply(p: np.ndarray, curve: Curve) -> np.ndarray:
    """``p`` (any shape) through ``curve``, float32 in [0, 1] (flat beyond its ends)."""
    x, y = curve
    return np.clip(np.interp(p, x, y), 0.0, 1.0).astype(np.float32)


def apply_table(p: np.ndarray, source: np.ndarray, table: Table,
                names: tuple[str, ...]) -> np.ndarray:
    """Each pixel's ``p`` through the curve of its ``source`` (an index into ``names``);
    a source without a curve keeps its raw p."""
    out = np.asarray(p, np.float32).copy()
    for index, name in enumerate(names):
        if name in table:
            where = source == index
            out[where] = apply(out[where], table[name])
    return out


def disparity_sigma(confidence: np.ndarray, within: float = WITHIN, least: float = 0.01,
                    most: float = 0.999) -> np.ndarray:
    """The disparity's standard deviation, px, that a calibrated probability ``confidence``
    of being within ``within`` px implies for a zero-mean Gaussian error:
    ``sigma_d = within / (sqrt(2) erfinv(p))``, p clipped to [``least``, ``most``] (so
    sigma_d lies in [0.91, 239] px at 3 px). A summary for depth's error bars
    (:func:`lsn.data.geometry.depth_sigma`); real errors have heavier tails.

    Example:
        >>> disparity_sigma(np.array([0.9545])).round(2).tolist()   # 3 px is 2 sigma
        [1.5]
    """
    from scipy.special import erfinv

    p = np.clip(np.asarray(confidence, np.float64), least, most)
    return (within / (np.sqrt(2.0) * erfinv(p))).astype(np.float32)
