"""Hole fills of sparse disparity maps: :func:`fill_holes`, the classic occlusion fill that
makes a classical matcher's semi-dense map dense (the merges' third candidate,
:mod:`lsn.merging`), and :func:`nearest_fill`, the nearest point's disparity everywhere (a
"Lidar only" baseline, :mod:`lsn.pipeline.baselines`).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from lsn.errors import InputError


def sparse_map(sparse: np.ndarray, name: str, point: str | None = "Lidar point") -> np.ndarray:
    """``sparse`` as an (H, W) float32 map of finite disparities >= 0 with at least one
    ``point`` (> 0); ``point=None`` allows an empty map. ``name`` names it in the errors."""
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
    sparse = sparse_map(sparse, "sparse")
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
    disparity = sparse_map(disparity, "disparity", "valid pixel")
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
