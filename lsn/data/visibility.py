"""Occlusion-aware projection: remove the Lidar points a camera cannot see.

The Lidar does not sit at the camera's centre (KITTI's Velodyne is about 27 cm behind, 8 cm
above and 6 cm to the right of the left colour camera), so it sees parts of the background
that a foreground object hides from the camera. Projected into the image, those returns land
*inside* the foreground object's outline, among the object's own (much nearer) points, and
a per-pixel z-buffer keeps them: each lands on a pixel of its own. This is one of the
"known ways" a real Lidar is wrong in the paper (Section 3.1, Fig. 2).

:func:`hidden_points` finds them with a neighbourhood test in the image. A point of
disparity ``D`` (depth ``z``, ``D + doffs = B f / z``) is hidden when a projected point within
``radius`` px (a ``(2 radius + 1)^2`` window) of disparity ``D_n`` is

1. nearer by more than ``depth_ratio``: ``D_n + doffs > depth_ratio (D + doffs)``, i.e.
   ``z_n < z / depth_ratio``; and
2. near enough to open a see-through strip at least ``min_strip`` windows wide:
   ``offset_ratio (D_n - D) >= min_strip radius``.

The see-through strip beside an object at ``z_n`` before a background at ``z`` is ``f c (1/z_n
- 1/z) = (c / B) (D_n - D)`` px wide, ``c`` the Lidar's offset across the ray (at most its
distance from the camera); the Lidar's *shadow* on the object's other side, background that
holds no return, is as wide. A window wider than the strip reaches over the shadow to visible
background and removes it, beside each edge of the object (an edge whose strip is ``s < radius``
loses ``s`` hidden points and ``2 (radius - s)`` visible ones), so the test asks for a strip of
``min_strip = 0.8`` windows: there a removal costs at most one visible point for two hidden
ones. ``offset_ratio`` is ``c / B`` with ``c`` the Lidar's distance from the view's camera,
each view its own (:func:`lsn.data.geometry.project_lidar` takes both from the rig): KITTI's
Velodyne is 0.29 m from the left colour camera and 0.55 m from the right one (``B`` = 0.53 m),
so a neighbour must be nearer by 3.0 px of disparity in the left view and 1.5 px in the right
(0.3 px in both on a rig with ``f = 380`` px and ``B = 0.12`` m under the same Lidar).
One max filter of the sparse disparity map does both tests (``scipy.ndimage.maximum_filter``,
or ``max_pool2d`` for a tensor on an accelerator): about 5 ms for a 375 x 1242 KITTI frame on
one CPU core, and a few more for :func:`scan_radius`.

Every threshold follows the rig, so the test is the same in metres and in angle at any focal
length ``f``, baseline ``B`` and Lidar mount (a fixed margin in pixels is not: issue 38):

- ``depth_ratio = 1.1``: the relative margin of before (10 % of the disparity), now of the
  depth, so with the rig's ``doffs``. A car at 8 m before a wall at 15 m is a ratio of 1.9 on
  any rig, but 2.7 px of disparity at ``f = 380`` px, ``B = 0.12`` m (under the 3 px margin of
  before, which kept every point seen through the car) and 22.7 px on KITTI's. On a smooth
  surface seen at a grazing angle ``alpha``, two points ``dtheta`` apart differ by a ratio of
  about ``1 + dtheta / alpha``: under 1.1 unless ``alpha < 10 dtheta``, 2.2 degrees for the
  farthest neighbours of KITTI's window (2.8 px, 0.22 degrees).
- ``radius``: the scan's own spacing in the image (:func:`scan_radius`, the median distance
  from a projected point to its nearest other one, rounded, at least 1 px), so the window
  reaches the next point of the scan. KITTI's HDL-64E points are 2.4 px apart along a beam at
  ``f = 721`` px (the median on the kitti2015_scans frames), so 2 px as before, and its beams
  are 4 to 6 px apart, so the window never mixes beams; the same Lidar behind ``f = 380`` px
  is 1.2 px apart, so 1 px. Strip, shadow and spacing all grow with ``f``, so the window
  keeps its angle. A scan 1 px apart or denser gets 1 px and finds less of a wide strip (the
  pole of ``tests/data/test_visibility.py`` scanned every 0.08 degrees: a quarter of it;
  3 px find all of it, and more visible background beside the pole).

On the 40 kitti2015_scans frames this removes what the fixed margins of before removed in the
left image (3.77 % of its points, 92.4 % of those with ground truth off it by more than 3 px
and 5 %, half of all the points off it); in the right image, whose camera is twice as far from
the Lidar, it removes 5.71 % (5.15 % before): the extra ones are nearer than 3 px to the
truth, most of them 1 to 3 px behind it (docs/lidar-projection.md has the figures).

A map alone carries no rig: :func:`hidden_points` then takes KITTI's (a 2 px window,
:data:`KITTI_OFFSET_RATIO`, ``doffs = 0``), which is the rule of before but for the rounding
of the 3 px margin (3.03 px). :func:`lsn.data.geometry.project_lidar` gives the rig's own.

This is the screen-space cousin of hidden-point removal (Katz, Tal and Basri, SIGGRAPH
2007), which decides visibility from the point cloud alone; here the camera's own image
grid is the neighbourhood.
"""

from __future__ import annotations

import math
from typing import TypeVar

import numpy as np
import torch
import torch.nn.functional as F
from scipy import ndimage
from scipy.spatial import cKDTree

from lsn.data.kitti_constants import KITTI_BASELINE, KITTI_LIDAR_OFFSET
from lsn.errors import InputError, InputTypeError

#: Default depth ratio: a neighbour hides a point that is more than this many times as far.
HIDDEN_DEPTH_RATIO = 1.1
#: Default narrowest see-through strip a neighbour must open, in window radii.
HIDDEN_MIN_STRIP = 0.8
#: Window radius of a map without its scan, px: KITTI's (its points 2.4 px apart).
HIDDEN_RADIUS = 2
#: ``c / B`` of a map without its rig: KITTI's Velodyne, 0.285 m from the left colour camera,
#: over KITTI's 0.54 m baseline.
KITTI_OFFSET_RATIO = math.hypot(*KITTI_LIDAR_OFFSET) / KITTI_BASELINE

#: Points whose nearest neighbour :func:`scan_radius` measures (evenly strided over the
#: scan): the median of 2048 is within 0.03 px of all ~18,000 of a KITTI frame's, in a
#: third of the time.
SPACING_SAMPLE = 2048

Map = TypeVar("Map", np.ndarray, torch.Tensor)


def scan_radius(positions: np.ndarray | torch.Tensor) -> int:
    """The hidden-point window radius for a scan: its spacing in the image, px.

    The median distance from a projected point to its nearest other one (the Lidar's angular
    spacing times the focal length, along a beam; measured on at most
    :data:`SPACING_SAMPLE` of the points), rounded, and at least 1 px: the window then
    reaches the next point of the scan around each point (module docstring).

    Args:
        positions: ``(N, 2)`` px, the projected points' image positions (column, row; or
            row, column), finite, NumPy or torch (any device), before the z-buffer.

    Returns:
        The radius, px (1 for fewer than two points).
    """
    if not isinstance(positions, (np.ndarray, torch.Tensor)):
        raise InputTypeError(f"positions: expected a NumPy array or a torch.Tensor, got "
                             f"{type(positions).__name__}")
    if isinstance(positions, torch.Tensor):
        positions = positions.detach().cpu().numpy()
    if positions.ndim != 2 or positions.shape[1] != 2:
        raise InputError(f"positions: expected shape (N, 2) (px), got {positions.shape}")
    positions = positions.astype(np.float64, copy=False)
    if not np.isfinite(positions).all():
        raise InputError(f"positions: expected finite pixel positions, got "
                         f"{int((~np.isfinite(positions).all(1)).sum())} rows with NaN or inf")
    if len(positions) < 2:
        return 1
    sample = positions[::-(-len(positions) // SPACING_SAMPLE)]
    distance, _ = cKDTree(positions).query(sample, k=[2])
    return max(1, math.floor(float(np.median(distance[:, 0])) + 0.5))


def _check_number(value: object, name: str, low: float, expected: str) -> None:
    """An InputError naming ``name`` unless ``value`` is a finite number >= ``low``."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not (math.isfinite(number) and number >= low):
        raise InputError(f"{name}: expected {expected}, got {value!r}")


def _check(disparity: object, radius: int, depth_ratio: float, min_strip: float,
           offset_ratio: float, doffs: float) -> None:
    if not isinstance(disparity, (np.ndarray, torch.Tensor)):
        raise InputTypeError(f"disparity: expected a NumPy array or a torch.Tensor, got "
                             f"{type(disparity).__name__}")
    if disparity.ndim < 2:
        raise InputError(f"disparity: expected shape (..., H, W), got {tuple(disparity.shape)}")
    if isinstance(disparity, torch.Tensor) and not disparity.is_floating_point():
        raise InputTypeError(f"disparity: expected floating point, got {disparity.dtype}")
    _check_number(radius, "radius", 0, "a whole number of pixels >= 0")
    if not float(radius).is_integer():
        raise InputError(f"radius: expected a whole number of pixels >= 0, got {radius!r}")
    _check_number(depth_ratio, "depth_ratio", 1, "a finite ratio of depths >= 1")
    _check_number(min_strip, "min_strip", 0, "a finite number of window radii >= 0")
    _check_number(offset_ratio, "offset_ratio", 0, "a finite ratio >= 0 (the Lidar's distance "
                  "from the camera over the baseline)")
    _check_number(doffs, "doffs", -math.inf, "a finite offset in px")


def _window_max(disparity: Map, radius: int) -> Map:
    """The largest value in each pixel's ``(2 radius + 1)^2`` window, per (H, W) map."""
    size = 2 * int(radius) + 1
    if isinstance(disparity, np.ndarray):
        footprint = (1,) * (disparity.ndim - 2) + (size, size)
        return ndimage.maximum_filter(disparity, size=footprint, mode="constant", cval=0.0)
    if disparity.device.type == "cpu":
        return torch.from_numpy(_window_max(disparity.detach().numpy(), radius))
    flat = disparity.reshape(-1, 1, *disparity.shape[-2:])
    return F.max_pool2d(flat, size, stride=1, padding=int(radius)).view(disparity.shape)


def hidden_points(disparity: Map, *, radius: int = HIDDEN_RADIUS,
                  depth_ratio: float = HIDDEN_DEPTH_RATIO, min_strip: float = HIDDEN_MIN_STRIP,
                  offset_ratio: float = KITTI_OFFSET_RATIO, doffs: float = 0.0) -> Map:
    """The points of a sparse disparity map that nearer points around them hide.

    A point (pixel with ``D > 0``) is hidden when some point within ``radius`` px (in both
    directions: a ``(2 radius + 1)^2`` window), of disparity ``D_n``, is nearer by more than
    ``depth_ratio`` (``D_n + doffs > depth_ratio (D + doffs)``: depth ``z_n < z /
    depth_ratio``) and opens a see-through strip of at least ``min_strip`` windows
    (``offset_ratio (D_n - D) >= min_strip radius`` px; module docstring).

    Args:
        disparity: ``(..., H, W)`` px, 0 = no point; a z-buffered projection (one point a
            pixel), NumPy or torch (any device), floating point.
        radius: window radius, px (0: nothing is hidden); the default is KITTI's, give the
            scan's :func:`scan_radius` where its points are known.
        depth_ratio: >= 1, how many times as far as a neighbour a hidden point is.
        min_strip: >= 0, the narrowest see-through strip that counts, in window radii.
        offset_ratio: >= 0, ``c / B``: the Lidar's distance from this view's camera over the
            stereo baseline (both m), the strip's width per px of disparity jump; 0 (a Lidar
            at the camera's centre) hides nothing unless ``min_strip`` is 0. The default is
            KITTI's left view.
        doffs: px, the rig's ``cx_right - cx_left`` (``D = B f / z - doffs``; 0 for KITTI).

    Returns:
        ``(..., H, W)`` bool, the kind (and device) of ``disparity``: True at hidden points.
    """
    _check(disparity, radius, depth_ratio, min_strip, offset_ratio, doffs)
    d = disparity.astype(np.float64, copy=False) if isinstance(disparity, np.ndarray) \
        else disparity.detach()
    nearest = _window_max(d, radius)
    return ((d > 0) & (nearest + doffs > depth_ratio * (d + doffs))
            & (offset_ratio * (nearest - d) >= min_strip * radius))


def remove_hidden_points(disparity: Map, *, radius: int = HIDDEN_RADIUS,
                         depth_ratio: float = HIDDEN_DEPTH_RATIO,
                         min_strip: float = HIDDEN_MIN_STRIP,
                         offset_ratio: float = KITTI_OFFSET_RATIO, doffs: float = 0.0
                         ) -> tuple[Map, int]:
    """``(map, removed)``: ``disparity`` with its :func:`hidden_points` set to 0, and how many
    were removed. Arguments as for :func:`hidden_points`; the map keeps the kind, shape,
    dtype and device of ``disparity``."""
    hidden = hidden_points(disparity, radius=radius, depth_ratio=depth_ratio,
                           min_strip=min_strip, offset_ratio=offset_ratio, doffs=doffs)
    if isinstance(disparity, np.ndarray):
        return np.where(hidden, 0, disparity).astype(disparity.dtype, copy=False), \
            int(hidden.sum())
    return disparity.masked_fill(hidden, 0), int(hidden.sum())
