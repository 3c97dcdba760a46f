"""Per-pixel evidence for a merge: what the network and the classical matcher already produce.

Every array is (H, W), disparities in px of that size. The network's estimate competes with
the *other* candidate: the classical disparity where the matcher's left-right check kept it,
its background fill (:func:`lsn.classical.fill.fill_holes`) where not. :func:`evidence` stacks
:data:`FEATURES` into (H, W, F) float32, each on a scale that carries across rigs, image sizes
and exposures (issue 37: the merge is chosen on driving frames, indoor scenes and a family of
simulated Lidars together):

- disparities as a share of the image's width (a resized pair keeps them), gaps in px / 10
  (the 3 px rule is in px) and relative to the disparity (the 5% of KITTI's rule), clipped;
- photometric costs and the image gradient divided by their image's own median / mean (an
  exposure or a camera's gain changes neither);
- the Lidar near the pixel: the distance to the nearest point (px / 10, reach 10 px) and each
  candidate's gap to it; whether the pixel lies above the scan's first row in its column (the
  top of a driving image has no Lidar); the pixel's row as a share of the height.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from lsn.classical.base import ClassicalDisparity
from lsn.classical.fill import fill_holes
from lsn.merging.base import box_mean, grey_image, matching_cost
from lsn.workers import single_threaded_workers

FEATURES = ("network", "other", "classical valid", "gap", "relative gap",
            "network confidence", "classical confidence", "network cost", "other cost",
            "cost gap", "image gradient", "network roughness", "other roughness",
            "lidar distance", "lidar gap network", "lidar gap other",
            "lidar relative gap network", "lidar relative gap other", "above the lidar", "row")
"""The evidence's channels, in order ("other": the classical disparity where valid, its fill
where not)."""

LIDAR_REACH = 10.0
"""px: a Lidar point farther than this from a pixel says nothing about it."""


def _clip(value: np.ndarray, low: float, high: float) -> np.ndarray:
    """``value`` clipped to [low, high], NaN as ``high`` (infinities clip to the bounds)."""
    out = np.clip(value, low, high)
    out[np.isnan(out)] = high
    return out


def _roughness(disparity: np.ndarray, size: int = 5) -> np.ndarray:
    """The local standard deviation of a map in a ``size x size`` window, px."""
    mean = box_mean(disparity, size)
    return np.sqrt(np.maximum(box_mean(disparity * disparity, size) - mean ** 2, 0.0))


def _nearest_lidar(lidar: np.ndarray | None) -> tuple[np.ndarray, np.ndarray] | None:
    """(distance, nearest): each pixel's distance to the nearest Lidar point (px) and that
    point's disparity, (H, W) each (SciPy's exact distance transform); None without a point."""
    if lidar is None or not (lidar > 0).any():
        return None
    distance, index = ndimage.distance_transform_edt(lidar <= 0, return_indices=True)
    return distance, lidar[index[0], index[1]]


def _lidar_channels(lidar: np.ndarray | None, near: tuple[np.ndarray, np.ndarray] | None,
                    network: np.ndarray, other: np.ndarray) -> list[np.ndarray]:
    """distance, gaps (px / 10 and relative) of both candidates, above the scan, (H, W) each;
    ``near``: :func:`_nearest_lidar` of ``lidar``."""
    shape = network.shape
    if near is None:
        return [np.ones(shape), np.full(shape, 5.0), np.full(shape, 5.0), np.ones(shape),
                np.ones(shape), np.ones(shape)]
    distance, nearest = near
    far = distance > LIDAR_REACH
    out = [np.minimum(distance, LIDAR_REACH) / LIDAR_REACH]
    for scale, top in ((10.0, 5.0), (None, 1.0)):
        for candidate in (network, other):
            gap = np.abs(nearest - candidate)
            gap = gap / 10.0 if scale else gap / np.maximum(nearest, 1.0)
            out.append(np.where(far, top, _clip(gap, 0.0, top)))
    has = lidar > 0
    height = shape[0]
    first = np.where(has.any(0), has.argmax(0), height)  # the scan's first row per column
    out.append(_clip((first[None, :] - np.arange(height)[:, None]) / height, -1.0, 1.0))
    return out


def evidence(network: np.ndarray, classical: ClassicalDisparity, left: np.ndarray,
             right: np.ndarray, network_confidence: np.ndarray,
             lidar: np.ndarray | None = None, *, network_cost: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
    """``(features, fill)``: the (H, W, F) evidence of :data:`FEATURES` and the classical
    map's background fill (:func:`lsn.classical.fill.fill_holes`, the candidate in the
    matcher's holes).

    Args:
        network: (H, W) the network's disparity, px.
        classical: the matcher's result at that size.
        left, right: the pair at that size, uint8 (H, W, 3) or (H, W).
        network_confidence: (H, W) c_net in [0, 1].
        lidar: (H, W) the (checked) Lidar, px, 0 = no point; None: none.
        network_cost: (H, W) ``matching_cost`` of the network's disparity (window
            :data:`~lsn.merging.base.WINDOW`) when the caller has it (the learned merge,
            which gives it to the rule too); None: computed here.
    """
    shape = network.shape
    height, width = shape
    grey = [grey_image(x, n, shape) for x, n in ((left, "left"), (right, "right"))]
    valid = np.asarray(classical.valid, bool)
    d_cls = np.where(valid, classical.disparity, 0.0).astype(np.float32)

    def background() -> tuple:  # the other candidate, and what is measured on it
        fill = fill_holes(d_cls) if (d_cls > 0).any() else network.copy()  # nothing to fill
        other = np.where(valid, d_cls, fill).astype(np.float32)
        gradient = np.hypot(ndimage.sobel(grey[0], 1), ndimage.sobel(grey[0], 0))
        return fill, other, matching_cost(*grey, other), _roughness(other), gradient

    def own() -> tuple:  # what needs neither the matcher's fill nor the other candidate
        cost = matching_cost(*grey, network) if network_cost is None else network_cost
        return cost, _roughness(network), _nearest_lidar(lidar)

    # two independent halves at once (NumPy, SciPy and OpenCV let go of the GIL in them:
    # 0.8x the evidence's time on a KITTI frame, 2 threads), about even with the distance
    # transform in the second
    (fill, other, cost_other, rough_other, gradient), (cost_net, rough_net, near) = \
        single_threaded_workers(lambda k: (background, own)[k](), 2)
    finite = cost_net[np.isfinite(cost_net)]
    scale = (float(np.median(finite)) if finite.size else 1.0) + 1e-3
    cost_net, cost_other = _clip(cost_net / scale, 0.0, 8.0), _clip(cost_other / scale, 0.0, 8.0)
    gradient = _clip(gradient / (float(gradient.mean()) + 1e-3), 0.0, 8.0)
    gap = np.abs(network - other)
    channels = [network / width, other / width, valid, _clip(gap / 10.0, 0.0, 5.0),
                _clip(gap / np.maximum(network, 1.0), 0.0, 2.0), network_confidence,
                np.where(valid, classical.confidence, 0.0), cost_net, cost_other,
                _clip(cost_other - cost_net, -8.0, 8.0), gradient,
                _clip(rough_net / 10.0, 0.0, 5.0), _clip(rough_other / 10.0, 0.0, 5.0),
                *_lidar_channels(lidar, near, network, other),
                np.broadcast_to(np.arange(height, dtype=np.float32)[:, None] / height, shape)]
    assert len(channels) == len(FEATURES)
    # a plane each, then one transpose: 4x faster than writing the channels strided
    planes = np.empty((len(FEATURES),) + shape, np.float32)
    for index, channel in enumerate(channels):
        planes[index] = channel
    return np.ascontiguousarray(planes.transpose(1, 2, 0)), fill
