"""The edge term of the check (Levinson, Thrun, "Automatic Online Calibration of Cameras and
Lasers", RSS 2013): depth discontinuities of the scan should land on image edges.

:func:`scan_discontinuities` weighs each point by how much nearer it is than its neighbours
along the sweep, ``D_i = max(r_{i-1} - r_i, r_{i+1} - r_i, 0) ** 0.5`` (r the range, m; the
points in the order the scanner wrote them, as KITTI's ``.bin`` files and ROS drivers keep
them). :func:`edge_map` is the image's gradient magnitude, normalised and spread with a decay
(a pixel near an edge scores nearly as high as one on it), so that the score is smooth in the
extrinsic. :func:`edge_score` is ``sum_i D_i E(p_i) / sum_i D_i`` over the points that land in
the image: 1 when every discontinuity lies on a strong edge.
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


def scan_discontinuities(points: np.ndarray) -> np.ndarray:
    """(N,) float64 D_i of (N, 3+) points (see the module); 0 below :data:`LEAST_JUMP`."""
    r = np.linalg.norm(np.asarray(points, np.float64)[:, :3], axis=1)
    before = np.concatenate([[r[0]], r[:-1]]) - r
    after = np.concatenate([r[1:], [r[-1]]]) - r
    jump = np.maximum(np.maximum(before, after), 0.0)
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
