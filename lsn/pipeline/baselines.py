"""Baselines a fusion result has to beat: densification of a sparse disparity map.

- "Lidar only" rows, which use no image at all: :func:`nearest_fill`.
- Classical stereo (:mod:`lsn.classical`, OpenCV SGBM) made dense: :func:`fill_holes`
  (the images alone) and :func:`sgbm_lidar_fill` (SGBM where valid, the Lidar elsewhere).

The two fills live in :mod:`lsn.classical.fill` (the merges of :mod:`lsn.merging`, below the
pipeline, fill with :func:`fill_holes` too) and are named here with the third.
"""

from __future__ import annotations

import numpy as np

from lsn.classical import ClassicalDisparity
from lsn.classical.fill import fill_holes, nearest_fill, sparse_map
from lsn.errors import InputError

__all__ = ["fill_holes", "nearest_fill", "sgbm_lidar_fill"]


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
    classical = sparse_map(classical, "classical", point=None)
    lidar = sparse_map(lidar, "lidar")
    if lidar.shape != classical.shape:
        raise InputError(f"lidar: expected the shape of classical {classical.shape}, got "
                         f"{lidar.shape}")
    return np.where(classical > 0, classical, nearest_fill(lidar)).astype(np.float32)
