"""Baselines a fusion result has to beat: densification of a sparse disparity map.

- "Lidar only" rows, which use no image at all: :func:`nearest_fill`.
- Classical stereo (:mod:`lsn.classical`, OpenCV SGBM) made dense: :func:`fill_holes`
  (the images alone) and :func:`sgbm_lidar_fill` (SGBM where valid, the Lidar elsewhere).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from lsn.classical import ClassicalDisparity
from lsn.errors import InputError


def _sparse(sparse: np.ndarray, name: str, point: str | None = "Lidar point") -> np.ndarray:
    """``sparse`` as an (H, W) float32 map of finite disparities >= 0 with at least one
    ``point`` (> 0); ``point=None`` allows an empty map."""
    sparse = np.asarray(sparse, dtype=np.float32)
    if sparse.ndim != 2:
        raise InputError(f"{name}: expected an (H, W) disparity map, got shape {sparse.shape}")
    if not np.isfinite(sparse).all() or (sparse < 0).any():
        raise InputError(f"{name}: expected finite disparities >= 0 (0 = no point), got "
                         f"values in [{np.nanmin(sparse)}, {np.nanmax(sparse)}]")
    if point is not None and not (sparse > 0).any():
        raise InputError(f"{name}: expected at least one {point}, got an empty map")
    return sparse


def nearest_fill(sparse: np.ndarray) -> np.ndarray:
    """Every pixel takes the disparity of the nearest Lidar point (Euclidean, in pixels).

    Args:
        sparse: (H, W) disparity, px, 0 where there is no point.

    Returns:
        (H, W) float32, dense.

    Example:
        >>> d = np.zeros((3, 4), np.float32); d[0, 0], d[2, 3] = 1.0, 5.0
        >>> nearest_fill(d)[0].tolist(), nearest_fill(d)[2].tolist()
        ([1.0, 1.0, 1.0, 5.0], [1.0, 5.0, 5.0, 5.0])
    """
    sparse = _sparse(sparse, "sparse")
    _, (rows, cols) = ndimage.distance_transform_edt(sparse <= 0, return_indices=True)
    return sparse[rows, cols]


def fill_holes(disparity: np.ndarray) -> np.ndarray:
    """A semi-dense map made dense by the classic occlusion fill, along each row.

    An invalid pixel (0) takes the disparity of the nearest valid pixel to its left or the
    nearest valid pixel to its right, whichever is SMALLER (the background: an occluded or
    mismatched pixel beside a depth edge belongs to the farther surface); a pixel with a
    valid neighbour on one side only takes that one. A row without any valid pixel takes,
    pixel by pixel, the nearest valid pixel of the map (:func:`nearest_fill`).

    Args:
        disparity: (H, W) px, 0 where invalid (e.g. :func:`lsn.classical.sgbm`'s output).

    Returns:
        (H, W) float32, dense; valid pixels unchanged.

    Example:
        >>> fill_holes(np.array([[0, 2, 0, 0, 5, 0]], np.float32))[0].tolist()
        [2.0, 2.0, 2.0, 2.0, 5.0, 5.0]
    """
    disparity = _sparse(disparity, "disparity", "valid pixel")
    valid = disparity > 0
    height, width = disparity.shape
    columns = np.broadcast_to(np.arange(width), (height, width))
    before = np.maximum.accumulate(np.where(valid, columns, -1), axis=1)
    after = np.minimum.accumulate(np.where(valid, columns, width)[:, ::-1], axis=1)[:, ::-1]
    rows = np.arange(height)[:, None]
    left = np.where(before >= 0, disparity[rows, np.maximum(before, 0)], np.inf)
    right = np.where(after < width, disparity[rows, np.minimum(after, width - 1)], np.inf)
    filled = np.minimum(left, right)
    empty = ~valid.any(axis=1)
    if empty.any():
        filled[empty] = nearest_fill(disparity)[empty]
    return np.where(valid, disparity, filled).astype(np.float32)


def sgbm_lidar_fill(classical: ClassicalDisparity | np.ndarray, lidar: np.ndarray) -> np.ndarray:
    """Classical stereo where it is valid, the nearest Lidar point's disparity elsewhere.

    Args:
        classical: a :class:`lsn.classical.ClassicalDisparity` (its ``valid`` pixels are
            used) or an (H, W) disparity, px, 0 where invalid.
        lidar: (H, W) Lidar disparity, px, 0 where there is no point; at least one point.

    Returns:
        (H, W) float32, dense: ``classical`` where valid, :func:`nearest_fill` of ``lidar``
        elsewhere.

    Example:
        >>> lidar = np.zeros((1, 4), np.float32); lidar[0, 3] = 7.0
        >>> sgbm_lidar_fill(np.array([[3, 0, 4, 0]], np.float32), lidar)[0].tolist()
        [3.0, 7.0, 4.0, 7.0]
    """
    if isinstance(classical, ClassicalDisparity):
        classical = np.where(classical.valid, classical.disparity, 0.0)
    classical = _sparse(classical, "classical", point=None)
    lidar = _sparse(lidar, "lidar")
    if lidar.shape != classical.shape:
        raise InputError(f"lidar: expected the shape of classical {classical.shape}, got "
                         f"{lidar.shape}")
    return np.where(classical > 0, classical, nearest_fill(lidar)).astype(np.float32)
