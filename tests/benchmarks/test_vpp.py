"""benchmarks/vpp.py: the peer's virtual patterns land at a point and at its match."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import vpp  # noqa: E402


def test_a_point_paints_one_colour_at_its_pixel_and_at_its_match():
    left = np.full((9, 20, 3), 100, np.uint8)
    right = left.copy()
    lidar = np.zeros((9, 20), np.float32)
    lidar[4, 12] = 5.0
    painted_left, painted_right = vpp.virtual_patterns(left, right, lidar, seed=3)
    changed_left = np.argwhere((painted_left != left).any(-1))
    changed_right = np.argwhere((painted_right != right).any(-1))
    assert {tuple(p) for p in changed_left} == {(y, x) for y in (3, 4, 5) for x in (11, 12, 13)}
    assert {tuple(p) for p in changed_right} == {(y, x) for y in (3, 4, 5) for x in (6, 7, 8)}
    np.testing.assert_array_equal(painted_left[3:6, 11:14], painted_right[3:6, 6:9])
    colour = (painted_left[4, 12].astype(float) - 0.6 * 100) / 0.4  # (1 - a) I + a c
    assert ((colour > -2) & (colour < 258)).all()


def test_an_occluded_point_is_painted_in_neither_image():
    """The far point (disparity 2) matches right column 8, where the near one (disparity
    6, at column 14) lands too: the far one is occluded in the right view."""
    image = np.full((7, 20), 50, np.uint8)
    lidar = np.zeros((7, 20), np.float32)
    lidar[3, 10], lidar[3, 14] = 2.0, 6.0
    painted_left, painted_right = vpp.virtual_patterns(image, image.copy(), lidar)
    assert (painted_left[2:5, 9:12] == 50).all()  # far point: not painted
    assert (painted_left[2:5, 13:16] != 50).any() and (painted_right[2:5, 7:10] != 50).any()


def test_patch_must_be_odd():
    with pytest.raises(ValueError, match="patch: expected an odd number"):
        vpp.virtual_patterns(np.zeros((4, 4), np.uint8), np.zeros((4, 4), np.uint8),
                             np.zeros((4, 4), np.float32), patch=2)
