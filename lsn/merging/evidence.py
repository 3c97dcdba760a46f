"""Per-pixel evidence for a merge: what the network and the classical matcher already produce.

Every array is (H, W), disparities in px of that size. :func:`evidence` stacks
:data:`FEATURES` into (H, W, F) float32, each on a fixed scale (so that the same weights read
any image size): disparities / 100 px, gaps / 10 px (clipped at 5), costs as they come
(grey levels 0-255 averaged over a 7 x 7 window, clipped at 64, / 16).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from lsn.classical.base import ClassicalDisparity
from lsn.classical.fill import fill_holes
from lsn.merging.base import grey_image, matching_cost

FEATURES = ("network", "classical", "classical valid", "gap", "network confidence",
            "classical confidence", "network cost", "classical cost", "cost gap",
            "image gradient", "network roughness", "fill gap", "fill cost", "fill cost gap",
            "lidar distance", "lidar gap network", "lidar gap classical", "lidar gap fill")
"""The evidence's channels, in order."""

LIDAR_REACH = 10.0
"""px: a Lidar point farther than this from a pixel says nothing about it."""


def _gap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.clip(np.abs(a - b) / 10.0, 0.0, 5.0)


def _cost(value: np.ndarray) -> np.ndarray:
    return np.clip(np.nan_to_num(value, nan=64.0, posinf=64.0), 0.0, 64.0) / 16.0


def evidence(network: np.ndarray, classical: ClassicalDisparity, left: np.ndarray,
             right: np.ndarray, network_confidence: np.ndarray,
             lidar: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(features, fill)``: the (H, W, F) evidence of :data:`FEATURES` and the classical
    map's background fill (:func:`lsn.classical.fill.fill_holes`, the third candidate).

    Args:
        network: (H, W) the network's disparity, px.
        classical: the matcher's result at that size.
        left, right: the pair at that size, uint8 (H, W, 3) or (H, W).
        network_confidence: (H, W) c_net in [0, 1].
        lidar: (H, W) the (cleaned) Lidar, px, 0 = no point; None: none.
    """
    shape = network.shape
    grey = [grey_image(x, n, shape) for x, n in ((left, "left"), (right, "right"))]
    valid = np.asarray(classical.valid, bool)
    d_cls = np.where(valid, classical.disparity, 0.0).astype(np.float32)
    fill = fill_holes(d_cls) if valid.any() else network.copy()
    cost_net = _cost(matching_cost(*grey, network))
    cost_cls = np.where(valid, _cost(matching_cost(*grey, np.where(valid, d_cls, network))), 4.0)
    gradient = np.hypot(ndimage.sobel(grey[0], 1), ndimage.sobel(grey[0], 0)) / 255.0
    roughness = np.sqrt(np.maximum(ndimage.uniform_filter(network * network, 5)
                                   - ndimage.uniform_filter(network, 5) ** 2, 0.0)) / 10.0
    if lidar is not None and (lidar > 0).any():
        distance, index = ndimage.distance_transform_edt(lidar <= 0, return_indices=True)
        nearest = lidar[index[0], index[1]]
        far = distance > LIDAR_REACH
        lidar_net = np.where(far, 5.0, _gap(nearest, network))
        lidar_cls = np.where(far | ~valid, 5.0, _gap(nearest, d_cls))
        lidar_fill = np.where(far, 5.0, _gap(nearest, fill))
        distance = np.minimum(distance, LIDAR_REACH) / LIDAR_REACH
    else:
        distance, lidar_net, lidar_cls, lidar_fill = (np.full(shape, v, np.float32)
                                                      for v in (1.0, 5.0, 5.0, 5.0))
    cost_fill = _cost(matching_cost(*grey, fill))
    channels = [network / 100.0, d_cls / 100.0, valid, np.where(valid, _gap(network, d_cls), 5.0),
                network_confidence, np.where(valid, classical.confidence, 0.0), cost_net,
                cost_cls, np.clip(cost_cls - cost_net, -4.0, 4.0), np.minimum(gradient, 4.0),
                np.minimum(roughness, 5.0), _gap(fill, network), cost_fill,
                np.clip(cost_fill - cost_net, -4.0, 4.0), distance, lidar_net, lidar_cls,
                lidar_fill]
    assert len(channels) == len(FEATURES)
    out = np.empty(shape + (len(FEATURES),), np.float32)
    for index, channel in enumerate(channels):
        out[..., index] = channel
    return out, fill
