"""Lidar points in the left view, the left camera they are measured with, their labels.

Points (:class:`LidarPoints`) live in the left view: column ``u``, row ``v`` (pixel centres
at integers, a point lands on pixel ``floor(u + 0.5), floor(v + 0.5)``) and disparity
``D`` (pixels). Geometry uses the left camera frame (x right, y down, z forward, metres),
depth ``z = B f / (D + doffs)`` with ``f``, ``B``, the principal point and ``doffs`` from a
:class:`~lsn.data.calibration.Calibration` (:class:`LeftCamera`).

A point is *wrong* (:func:`wrong_points`) when it is off the true disparity of the pixel it
lands on by more than a tolerance: the label that every step of the Lidar simulation
(:mod:`lsn.data.lidar_beams`, :mod:`lsn.data.lidar_errors`, :mod:`lsn.data.noise`) returns
with its points.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from lsn.data.calibration import Calibration
from lsn.data.geometry import splat
from lsn.errors import InputError, InputTypeError
from lsn.io import as_map


@dataclass(frozen=True)
class LidarPoints:
    """Lidar points in the left view.

    Attributes:
        u: (N,) column, pixels (float64; pixel centres at integers).
        v: (N,) row, pixels.
        disparity: (N,) disparity ``D``, pixels, > 0.
    """

    u: np.ndarray
    v: np.ndarray
    disparity: np.ndarray

    def __post_init__(self) -> None:
        arrays = [np.ascontiguousarray(getattr(self, k), dtype=np.float64)
                  for k in ("u", "v", "disparity")]
        if any(a.ndim != 1 for a in arrays) or len({len(a) for a in arrays}) != 1:
            raise InputError("u, v, disparity: expected three 1-D arrays of one length, got "
                             f"shapes {[a.shape for a in arrays]}")
        for key, array in zip(("u", "v", "disparity"), arrays):
            object.__setattr__(self, key, array)

    def __len__(self) -> int:
        return len(self.disparity)

    @classmethod
    def from_map(cls, disparity: Any) -> LidarPoints:
        """The points of a sparse ``(H, W)`` or ``(1, H, W)`` disparity map (> 0), row-major."""
        disparity = as_map(disparity, "disparity")
        rows, cols = np.nonzero(np.isfinite(disparity) & (disparity > 0))
        return cls(cols.astype(np.float64), rows.astype(np.float64), disparity[rows, cols])

    def take(self, index: np.ndarray) -> LidarPoints:
        """The points selected by a boolean mask or an index array."""
        return LidarPoints(self.u[index], self.v[index], self.disparity[index])

    def pixels(self) -> tuple[np.ndarray, np.ndarray]:
        """The (row, column) of the pixel each point lands on, int64."""
        return (np.floor(self.v + 0.5).astype(np.int64),
                np.floor(self.u + 0.5).astype(np.int64))

    def to_right(self) -> LidarPoints:
        """The same points in the right view: column ``u - D``, same row and disparity."""
        return LidarPoints(self.u - self.disparity, self.v, self.disparity)

    def to_map(self, size: tuple[int, int]) -> np.ndarray:
        """The ``size = (H, W)`` float32 disparity map, px: the nearest point per pixel
        (:func:`lsn.data.geometry.splat`), 0 = no point."""
        rows, cols = self.pixels()
        disparity = splat(torch.from_numpy(self.disparity), torch.from_numpy(rows),
                          torch.from_numpy(cols), size)
        return disparity.numpy().astype(np.float32)


def wrong_points(points: LidarPoints, truth: np.ndarray, tolerance: float) -> np.ndarray:
    """(N,) bool: points off the true disparity of their pixel by more than ``tolerance`` px.

    ``truth`` is the (H, W) true disparity of the left view; a point on a pixel whose truth
    is unknown (0 or not finite) or outside the image is not counted as wrong.
    """
    truth = as_map(truth, "truth")
    rows, cols = points.pixels()
    height, width = truth.shape
    inside = (rows >= 0) & (rows < height) & (cols >= 0) & (cols < width)
    true = np.zeros(len(points))
    true[inside] = truth[rows[inside], cols[inside]]
    known = np.isfinite(true) & (true > 0)
    return known & (np.abs(points.disparity - np.where(known, true, 0.0)) > tolerance)


# -- the left camera ------------------------------------------------------------------------------
@dataclass(frozen=True)
class LeftCamera:
    """The left camera of a rectified pair, in the numbers the simulated Lidar needs.

    Attributes:
        fx, fy: focal lengths, px. cx, cy: principal point, px.
        baseline: ``B``, metres. doffs: ``cx_right - cx_left``, px (0 for KITTI).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    baseline: float
    doffs: float

    @classmethod
    def of(cls, calibration: Calibration) -> LeftCamera:
        """The left camera of ``calibration`` (its ``P_left``, baseline and ``doffs``)."""
        if not isinstance(calibration, Calibration):
            raise InputTypeError(f"calibration: expected an lsn.data.calibration.Calibration, got "
                            f"{type(calibration).__name__}")
        P = calibration.P_left
        return cls(float(P[0, 0]), float(P[1, 1]), float(P[0, 2]), float(P[1, 2]),
                   calibration.baseline, calibration.doffs)

    def unproject(self, u: np.ndarray, v: np.ndarray, disparity: np.ndarray) -> np.ndarray:
        """(N, 3) points of the left camera frame, metres."""
        z = self.fx * self.baseline / (disparity + self.doffs)
        return np.stack([(u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z], axis=1)

    def project(self, xyz: np.ndarray) -> LidarPoints:
        """Points of the left camera frame (with ``z > 0``) to the left view."""
        z = xyz[:, 2]
        return LidarPoints(self.cx + self.fx * xyz[:, 0] / z, self.cy + self.fy * xyz[:, 1] / z,
                           self.fx * self.baseline / z - self.doffs)


def visible(points: LidarPoints, xyz: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(N,) bool: the points in front of the camera, with a positive disparity, inside the
    ``size = (H, W)`` image.

    Args:
        points: the points in the left view. xyz: (N, 3) the same, left camera frame, metres.
    """
    rows, cols = points.pixels()
    return ((xyz[:, 2] > 0) & (points.disparity > 0) & (rows >= 0) & (rows < size[0])
            & (cols >= 0) & (cols < size[1]))
