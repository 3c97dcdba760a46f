"""The stereo term of the check: a scan's points should have the disparity stereo finds
where they land.

:func:`stereo_disparity` matches the pair once (OpenCV's SGBM in grey with its own left-right
check, as :func:`lsn.pipeline.fusion.checked_lidar`); :func:`agreement` is, over the points
that land on a pixel stereo is sure of, the mean of ``1 - min(|d_lidar - d_stereo|, 3 px) /
3 px``: 1 when every point agrees, and smooth in the extrinsic. :func:`disagreement` is the
share of those points more than 3 px off, what ``lsn infer`` warns about.
"""

from __future__ import annotations

import numpy as np

from lsn.classical.base import ClassicalDisparity

TRUNCATION = 3.0
"""px: a point this far from stereo's disparity or farther counts as wholly wrong."""


def stereo_disparity(left: np.ndarray, right: np.ndarray, max_disparity: float
                     ) -> ClassicalDisparity:
    """The left view's SGBM disparity of the pair (uint8 (H, W, 3) or (H, W))."""
    import cv2

    from lsn.classical.sgbm import sgbm

    grey = [cv2.cvtColor(x, cv2.COLOR_RGB2GRAY) if x.ndim == 3 else x for x in (left, right)]
    return sgbm(*grey, max_disparity, lr_check=False)


def _gaps(stereo: ClassicalDisparity, cols: np.ndarray, rows: np.ndarray,
          disparity: np.ndarray) -> np.ndarray:
    sure = stereo.valid[rows, cols]
    return np.abs(disparity[sure] - stereo.disparity[rows[sure], cols[sure]])


def agreement(stereo: ClassicalDisparity, cols: np.ndarray, rows: np.ndarray,
              disparity: np.ndarray) -> float:
    """See the module; 0 where no point lands on a sure pixel."""
    gaps = _gaps(stereo, cols, rows, disparity)
    return float(1.0 - np.minimum(gaps, TRUNCATION).mean() / TRUNCATION) if gaps.size else 0.0


def disagreement(stereo: ClassicalDisparity, cols: np.ndarray, rows: np.ndarray,
                 disparity: np.ndarray) -> float:
    """The share of the points on sure pixels more than 3 px off (nan without any)."""
    gaps = _gaps(stereo, cols, rows, disparity)
    return float((gaps > TRUNCATION).mean()) if gaps.size else float("nan")
