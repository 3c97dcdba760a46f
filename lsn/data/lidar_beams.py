"""Where a simulated Lidar's beams land, and what they return.

Sampling (where the points are):

- :func:`scan_pattern`: a spinning multi-beam Lidar (Velodyne HDL-64E: 64 beams from +2 to
  -24.8 deg elevation, about 0.18 deg between points along a beam), its beams thinned like
  :func:`lsn.data.geometry.reduce_lines`; about 5% of the pixels of a KITTI frame.
- :func:`random_pattern`: a random fraction of the pixels (the paper's Synthia protocol,
  Section 5.4).
- :func:`sample_lidar`: what those beams return, as :class:`~lsn.data.lidar_points.LidarPoints`
  of the left view. With an ``offset`` the Lidar looks from its own position (KITTI: 6 cm
  right of, 7.5 cm above and 27 cm behind the left colour camera): the scene's depth is
  projected into the Lidar's view with a z-buffer (:func:`lidar_view`); where the Lidar sees
  past a foreground edge onto a surface the camera cannot see (a small hole of that view),
  the hidden surface is taken to continue the farther neighbour, and those returns land on
  foreground pixels with background disparity: the see-through effect of the paper's
  Section 3.2.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from lsn.data.calibration import Calibration
from lsn.data.geometry import check_size, splat_index
from lsn.data.kitti_constants import HDL64_AZIMUTH_STEP, HDL64_ELEVATION, KITTI_LINES
from lsn.data.lidar_points import LeftCamera, LidarPoints, visible
from lsn.errors import InputError
from lsn.io import as_map


# -- sampling patterns --------------------------------------------------------------------------
def scan_pattern(calibration: Calibration, size: tuple[int, int], lines: int = KITTI_LINES, *,
                 horizontal_step: int = 1, total_lines: int = KITTI_LINES,
                 elevation: tuple[float, float] = HDL64_ELEVATION,
                 azimuth_step: float = HDL64_AZIMUTH_STEP, phase: float = 0.0
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The pixels that a spinning multi-beam Lidar's beams pass through.

    The sensor has ``total_lines`` beams evenly spread from ``elevation[0]`` (top) to
    ``elevation[1]`` degrees, each firing every ``azimuth_step`` degrees (from ``phase``,
    where a revolution starts). A beam at elevation ``phi`` and azimuth ``theta`` pierces
    the image plane of a camera aligned with the Lidar at ``u = cx + f tan(theta)``,
    ``v = cy - f tan(phi) / cos(theta)``: the curved scan lines of a KITTI frame. Beams are
    thinned like :func:`lsn.data.geometry.reduce_lines` (the paper's Fig. 6): ``lines`` of
    them, beam ``floor((i + 0.5) total_lines / lines)``, and every ``horizontal_step``-th
    point along a beam.

    Args:
        calibration: the camera (its left intrinsics are used).
        size: ``(H, W)`` of the image.

    Returns:
        ``(rows, cols)``, int64 arrays of distinct pixels inside the image.
    """
    camera = LeftCamera.of(calibration)
    height, width = check_size(size)
    if not 0 <= int(lines) <= int(total_lines):
        raise InputError(f"lines: expected 0 to total_lines={total_lines}, got {lines}")
    if int(horizontal_step) < 1:
        raise InputError(f"horizontal_step: expected a positive integer, got {horizontal_step}")
    if not azimuth_step > 0:
        raise InputError(f"azimuth_step: expected a positive angle (degrees), got {azimuth_step}")
    beams = np.linspace(elevation[0], elevation[1], int(total_lines))
    chosen = np.floor((np.arange(int(lines)) + 0.5) * int(total_lines) / max(int(lines), 1))
    phi = np.deg2rad(beams[chosen.astype(np.int64)])
    step = azimuth_step * int(horizontal_step)
    left = math.degrees(math.atan((-0.5 - camera.cx) / camera.fx))
    right = math.degrees(math.atan((width - 0.5 - camera.cx) / camera.fx))
    first = math.floor((left - phase) / step)
    theta = np.deg2rad(phase + step * np.arange(first, math.ceil((right - phase) / step) + 1))
    u = camera.cx + camera.fx * np.tan(theta)[None, :]
    v = camera.cy - camera.fy * np.tan(phi)[:, None] / np.cos(theta)[None, :]
    rows = np.floor(v + 0.5).astype(np.int64).ravel()
    cols = np.floor(np.broadcast_to(u, v.shape) + 0.5).astype(np.int64).ravel()
    inside = (rows >= 0) & (rows < height) & (cols >= 0) & (cols < width)
    flat = np.unique(rows[inside] * width + cols[inside])
    return flat // width, flat % width


def random_pattern(size: tuple[int, int], density: float, rng: np.random.Generator
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``round(density H W)`` distinct random pixels (the paper's Synthia protocol: 10%).

    Returns:
        ``(rows, cols)``, int64, in row-major order.
    """
    height, width = check_size(size)
    if not 0 <= density <= 1:
        raise InputError(f"density: expected a fraction in [0, 1], got {density}")
    flat = np.sort(rng.choice(height * width, size=round(density * height * width),
                              replace=False))
    return flat // width, flat % width


# -- what the Lidar sees from its own position ----------------------------------------------------
def _hole_runs(hole: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The holes of an (H, W) mask, row by row, with the pixels bounding their runs.

    Returns, for every hole pixel in row-major order: its row and column, and the columns
    just before and just after its run of holes (-1 and W where the run touches the border).
    """
    height, width = hole.shape
    padded = np.zeros((height, width + 2), dtype=np.int8)
    padded[:, 1:-1] = hole
    step = np.diff(padded.ravel())
    starts = np.nonzero(step == 1)[0] + 1  # flat index (padded) of each run's first hole
    ends = np.nonzero(step == -1)[0] + 1  # one past its last hole
    length = ends - starts
    rows = np.repeat(starts // (width + 2), length)
    first = np.repeat(starts % (width + 2) - 1, length)
    cols = first + np.arange(length.sum()) - np.repeat(np.cumsum(length) - length, length)
    return rows, cols, first - 1, np.repeat(ends % (width + 2) - 1, length)


def lidar_view(truth: np.ndarray, calibration: Calibration, offset: tuple[float, float, float]
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scene as a pinhole camera at the Lidar's position sees it (same intrinsics).

    Every pixel of known truth is moved to the Lidar's centre (``offset``, metres, in the
    left camera frame) and projected with a z-buffer. A hole of that view no wider than the
    largest parallax between the two centres, with valid pixels on two opposite sides
    (left and right, or above and below), is a surface the camera cannot see: it is given the
    depth of the farthest of those neighbours (the background continues behind the edge).

    Args:
        truth: (H, W) true disparity of the left view, px; 0 or non-finite = unknown.
        calibration: the camera. offset: the Lidar's centre, metres.

    Returns:
        ``source`` (H, W) int64: the truth pixel (flat index) each Lidar pixel sees, -1 for
        none; ``inverse_depth`` (H, W): 1 / depth from the Lidar, 1/m, 0 for none;
        ``filled`` (H, W) bool: the holes given a hidden surface.
    """
    camera = LeftCamera.of(calibration)
    truth = as_map(truth, "truth")
    height, width = truth.shape
    t = np.asarray(offset, dtype=np.float64)
    flat = np.nonzero((np.isfinite(truth) & (truth > 0)).ravel())[0]
    rows, cols = flat // width, flat % width
    xyz = camera.unproject(cols.astype(np.float64), rows.astype(np.float64),
                           truth.ravel()[flat]) - t
    front = np.nonzero(xyz[:, 2] > 0)[0]
    xyz, flat = xyz[front], flat[front]
    rows, cols = camera.project(xyz).pixels()  # where each lands in the Lidar's view
    winner = splat_index(torch.from_numpy(1.0 / xyz[:, 2]), torch.from_numpy(rows),
                         torch.from_numpy(cols), (height, width)).numpy()
    seen = winner >= 0
    source = np.where(seen, flat[winner], -1)
    inverse = np.where(seen, 1.0 / xyz[winner, 2], 0.0)
    if len(flat) == 0:
        return source, inverse, np.zeros_like(seen)
    known = truth.ravel()[flat]
    span = float(known.max() - known.min())  # largest disparity step, px
    reach = max(camera.cx, width - 1 - camera.cx, camera.cy, height - 1 - camera.cy)
    gap = math.ceil((abs(t[0]) + abs(t[1]) + abs(t[2]) * reach / camera.fx)
                    / camera.baseline * span) + 2
    rows, cols, before, after = _hole_runs(~seen)  # now the holes of the Lidar's view
    t_cols, t_rows, above, below = _hole_runs(~seen.T)
    order = np.lexsort((t_cols, t_rows))  # the column pass, back in row-major order
    above, below = above[order], below[order]
    fill = np.full(len(rows), np.inf)
    sides = []
    for position, at, limit, vertical in ((cols, before, width, False), (cols, after, width, False),
                                          (rows, above, height, True), (rows, below, height, True)):
        near = (at >= 0) & (at < limit) & (np.abs(position - at) <= gap)
        at = np.where(near, at, 0)
        depth = inverse[at, cols] if vertical else inverse[rows, at]
        fill = np.where(near, np.minimum(fill, depth), fill)
        sides.append(near)
    bounded = (sides[0] & sides[1]) | (sides[2] & sides[3])
    filled = np.zeros_like(seen)
    filled[rows[bounded], cols[bounded]] = True
    inverse[rows[bounded], cols[bounded]] = fill[bounded]
    return source, inverse, filled


def sample_lidar(truth: np.ndarray, calibration: Calibration,
                 pattern: tuple[np.ndarray, np.ndarray],
                 offset: tuple[float, float, float] | None = None) -> LidarPoints:
    """The returns of a Lidar whose beams pass through the pixels ``pattern``.

    Without ``offset`` the Lidar sits at the left camera's centre: each beam returns the
    true disparity of its pixel (pixels of unknown truth return nothing). With ``offset``
    (the Lidar's centre in the left camera frame, metres) the beams start there and the
    pattern's pixels are those of the Lidar's own view (:func:`lidar_view`): a beam that
    sees a surface of the left view returns exactly that pixel's point; a beam into a
    filled hole returns the hidden surface's point, projected into the left view (the
    see-through points); beams seeing nothing return nothing.

    Returns:
        The points, in the left view.
    """
    truth = as_map(truth, "truth")
    rows, cols = (np.asarray(p, dtype=np.int64) for p in pattern)
    height, width = truth.shape
    if offset is None or not np.any(offset):
        value = truth[rows, cols]
        keep = np.isfinite(value) & (value > 0)
        return LidarPoints(cols[keep].astype(np.float64), rows[keep].astype(np.float64),
                           value[keep])
    camera = LeftCamera.of(calibration)
    source, inverse, filled = lidar_view(truth, calibration, offset)
    hit = source[rows, cols]
    exact = np.unique(hit[hit >= 0])
    seen = LidarPoints((exact % width).astype(np.float64), (exact // width).astype(np.float64),
                       truth.ravel()[exact])
    hidden = filled[rows, cols]
    r, c = rows[hidden].astype(np.float64), cols[hidden].astype(np.float64)
    z = 1.0 / inverse[rows[hidden], cols[hidden]]
    xyz = np.stack([(c - camera.cx) / camera.fx * z, (r - camera.cy) / camera.fy * z, z], 1)
    xyz = xyz + np.asarray(offset, dtype=np.float64)
    through = camera.project(xyz)
    through = through.take(visible(through, xyz, (height, width)))
    return LidarPoints(np.concatenate([seen.u, through.u]), np.concatenate([seen.v, through.v]),
                       np.concatenate([seen.disparity, through.disparity]))
