"""What every classical matcher returns, the checks of its input pair, the left-right
disagreement, and the right view of a matcher that gives the left."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from lsn.errors import InputError, InputTypeError
from lsn.io import to_uint8


@dataclass
class ClassicalDisparity:
    """The disparity of one view from a classical matcher.

    Attributes:
        disparity: (H, W) float32, px, 0 where invalid.
        confidence: (H, W) float32 in [0, 1], 0 where invalid.
        valid: (H, W) bool, True where the matcher (and its checks) kept the pixel.
    """

    disparity: np.ndarray
    confidence: np.ndarray
    valid: np.ndarray

    def mirrored(self) -> "ClassicalDisparity":
        """The same maps flipped left to right (contiguous copies)."""
        return ClassicalDisparity(*(np.ascontiguousarray(m[:, ::-1]) for m in (
            self.disparity, self.confidence, self.valid)))


def match(matcher: Any, left: np.ndarray, right: np.ndarray, max_disparity: float,
          lidar_left: np.ndarray | None = None) -> ClassicalDisparity:
    """The left view's disparity by ``matcher``, guided by ``lidar_left`` ((H, W) px, 0 = no
    point) where the matcher takes a Lidar (its ``takes_lidar`` is True, as census-sgm's);
    a matcher that does not is called on the pair alone."""
    return matcher(left, right, max_disparity, **_guidance(matcher, lidar_left))


def _guidance(matcher: Any, lidar_left: np.ndarray | None) -> dict[str, np.ndarray]:
    """The keyword that passes ``lidar_left`` to a matcher that takes one; none otherwise."""
    if lidar_left is not None and getattr(matcher, "takes_lidar", False):
        return {"lidar_left": lidar_left}
    return {}


def both_views(matcher: Any, left: np.ndarray, right: np.ndarray, max_disparity: float,
               lidar_left: np.ndarray | None = None
               ) -> tuple[ClassicalDisparity, ClassicalDisparity]:
    """The left and the right view's disparities from ``matcher``.

    ``matcher.pair(left, right, max_disparity)`` where the matcher has it (SGBM, which
    shares its left-right check between the views, and census-sgm, which reads both views
    from one aggregation: guided by ``lidar_left`` there, as :func:`match` passes it);
    otherwise the matcher called on the pair and on the mirrored pair (the flipped right
    image as the left one), whose result, flipped back, is the right view's disparity.
    """
    pair = getattr(matcher, "pair", None)
    if pair is not None:
        return pair(left, right, max_disparity, **_guidance(matcher, lidar_left))
    mirrored = matcher(np.ascontiguousarray(right[:, ::-1]),
                       np.ascontiguousarray(left[:, ::-1]), max_disparity)
    return matcher(left, right, max_disparity), mirrored.mirrored()


def search_range(max_disparity: object) -> float:
    """``max_disparity`` checked: a positive finite number of px.

    Raises:
        TypeError: not a number. ValueError: not positive and finite.
    """
    if isinstance(max_disparity, bool) or not isinstance(max_disparity, (int, float, np.number)):
        raise InputTypeError(f"max_disparity: expected a number of px, got "
                             f"{type(max_disparity).__name__}")
    if not (math.isfinite(max_disparity) and max_disparity > 0):
        raise InputError(f"max_disparity: expected a positive number of px, got {max_disparity}")
    return float(max_disparity)


def pair_inputs(left: object, right: object) -> tuple[np.ndarray, np.ndarray]:
    """A classical matcher's pair, checked: contiguous uint8 ``(H, W, 3)`` or ``(H, W)``
    arrays of one shape (floats in [0, 1] are converted).

    Raises:
        TypeError: not NumPy arrays, or of two dtypes.
        ValueError: another shape, or two shapes, or (for floats) values outside [0, 1].
    """
    for name, image in (("left", left), ("right", right)):
        if not isinstance(image, np.ndarray):
            raise InputTypeError(f"{name}: expected a NumPy array, got {type(image).__name__}")
        if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
            raise InputError(f"{name}: expected shape (H, W, 3) or (H, W), got {image.shape}")
    if right.shape != left.shape:
        raise InputError(f"right: expected the shape of left {left.shape}, got {right.shape}")
    if right.dtype != left.dtype:
        raise InputTypeError(f"right: expected the dtype of left ({left.dtype}), got {right.dtype}")
    return to_uint8(left, "left"), to_uint8(right, "right")


def disagreement(own: np.ndarray, other: np.ndarray, side: str) -> np.ndarray:
    """The left-right check's ``|d(x) - d_other(x -+ d(x))|`` px, the match rounded to a
    pixel; inf where either is invalid (NaN) or the match leaves the image.

    Args:
        own: (H, W) disparity of the view ``side`` (``"left"`` or ``"right"``), px, NaN
            where invalid.
        other: (H, W) disparity of the other view, the same way.
    """
    height, width = own.shape
    valid = np.isfinite(own)
    d = np.where(valid, own, 0.0)
    match = np.rint(np.arange(width)[None, :] + (-d if side == "left" else d))
    inside = valid & (match >= 0) & (match < width)
    match = np.clip(match, 0, width - 1).astype(np.intp)
    seen = other[np.arange(height)[:, None], match]
    out = np.abs(d - seen)
    out[~inside | ~np.isfinite(seen)] = np.inf
    return out
