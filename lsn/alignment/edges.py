"""The edge term of the check (Levinson, Thrun, "Automatic Online Calibration of Cameras and
Lasers", RSS 2013): depth discontinuities of the scan should land on image edges.

:func:`scan_discontinuities` weighs each point by how much nearer the camera it is than its
neighbours beside it in the image, ``D_i = max(r_left - r_i, r_right - r_i, 0) ** 0.5`` (r the
distance from the camera, m). Levinson takes the neighbours along the sweep, from the order the
scanner wrote the points; that order is lost in a cloud re-saved by a filter, a Livox or Ouster
driver's or an Open3D ``.pcd``, so here they are found where the points land in the image: the
nearest point to the left and to the right, a row counting :data:`ROW_WEIGHT` times a column so
that the neighbours come from the same scan line (a Velodyne's lines lie 4-25 px apart on a
KITTI image, its points 1-2 px apart along them), within :data:`NEIGHBOUR_REACH`. The result
does not depend on the points' order. :func:`edge_map` is the image's gradient magnitude,
normalised and spread with a decay (a pixel near an edge scores nearly as high as one on it), so
that the score is smooth in the extrinsic. :func:`edge_score` is ``sum_i D_i E(p_i) / sum_i D_i``
over the points that land in the image: 1 when every discontinuity lies on a strong edge.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

DECAY = 0.7
"""Per pixel of distance, the share of an edge's strength a neighbour keeps (Levinson's gamma)."""

REACH = 4
"""px: how far an edge's strength is spread."""

LEAST_JUMP = 0.3
"""m: a point is an edge point when it is at least this much nearer than a neighbour."""

ROW_WEIGHT = 4.0
"""How many columns a row of difference counts as when a point's neighbours are found: a point
of the next scan line (4 px or more above or below) is then farther than one 16 px along the
same line."""

NEIGHBOUR_REACH = 1.0
"""deg (of the camera's view, through its focal length; 12.6 px on KITTI): the farthest a
neighbour may be, rows weighted by :data:`ROW_WEIGHT`. Past a gap this wide (the sky, a window,
the image's border) a point has no neighbour on that side."""

NEIGHBOURS = 8
"""How many nearest points are looked at for the one to the left and the one to the right."""


def scan_discontinuities(cols: np.ndarray, rows: np.ndarray, ranges: np.ndarray, focal: float
                         ) -> np.ndarray:
    """(N,) float64 D_i (see the module) of N points seen at ``cols``, ``rows`` (px, (N,)
    floats: where the camera sees them, inside the image or not) at ``ranges`` (N,) m from the
    camera, with the camera's ``focal`` length (px); 0 below :data:`LEAST_JUMP`."""
    from scipy.spatial import cKDTree

    cols, rows, ranges = (np.asarray(x, np.float64) for x in (cols, rows, ranges))
    if cols.size < 2:
        return np.zeros(cols.size)
    where = np.column_stack([cols, ROW_WEIGHT * rows])
    reach = focal * np.radians(NEIGHBOUR_REACH)
    distance, index = cKDTree(where).query(where, k=min(NEIGHBOURS, cols.size - 1) + 1,
                                           distance_upper_bound=reach)
    found = np.isfinite(distance[:, 1:])            # the first is the point itself
    index = np.where(found, index[:, 1:], 0)
    step = cols[index] - cols[:, None]
    jump = np.zeros(cols.size)
    for side in (step < 0, step > 0):               # the nearest to the left, to the right
        candidates = found & side
        nearest = index[np.arange(cols.size), candidates.argmax(axis=1)]
        jump = np.maximum(jump, np.where(candidates.any(axis=1), ranges[nearest] - ranges, 0.0))
    return np.where(jump >= LEAST_JUMP, np.sqrt(jump), 0.0)


def edge_map(grey: np.ndarray) -> np.ndarray:
    """(H, W) float32 in [0, 1]: the gradient magnitude of ``grey`` (any scale), divided by
    its 99th percentile and clipped, then spread: each pixel takes the largest
    ``E(q) * DECAY ** |p - q|`` within :data:`REACH` px (Chebyshev distance)."""
    grey = np.asarray(grey, np.float32)
    magnitude = np.hypot(ndimage.sobel(grey, 1), ndimage.sobel(grey, 0))
    top = float(np.percentile(magnitude, 99)) or 1.0
    edges = np.clip(magnitude / top, 0.0, 1.0)
    out = edges.copy()
    for distance in range(1, REACH + 1):
        out = np.maximum(out, ndimage.maximum_filter(edges, 2 * distance + 1) * DECAY ** distance)
    return out.astype(np.float32)


def edge_score(edges: np.ndarray, cols: np.ndarray, rows: np.ndarray, weights: np.ndarray
               ) -> float:
    """``sum w E(row, col) / sum w`` over points given by integer pixel ``rows``, ``cols``
    (inside the image) and their weights ``weights``; 0 without weight."""
    total = float(weights.sum())
    return float((weights * edges[rows, cols]).sum() / total) if total > 0 else 0.0
