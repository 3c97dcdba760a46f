"""What every merge of :data:`lsn.MERGES` shares: its result (:class:`Merged`), the sources a
pixel can take (:data:`NETWORK`, :data:`CLASSICAL`, :data:`FILL`), and the photometric
matching cost by which the rule (:mod:`lsn.merging.confidence_merge`) and the learned merge's
evidence (:mod:`lsn.merging.evidence`) judge a disparity.

Every array is (H, W), disparities in px of that size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lsn.errors import InputError

NETWORK, CLASSICAL, FILL = 0, 1, 2
"""Values of :attr:`Merged.source`: the network, the classical disparity, its hole fill."""

WINDOW = 7
"""Side of the neighbourhood of the matching cost, px."""


@dataclass
class Merged:
    """What a merge returns.

    Attributes:
        disparity: (H, W) float32, px.
        source: (H, W) uint8, which estimate each pixel took: :data:`NETWORK`,
            :data:`CLASSICAL` or :data:`FILL`.
        confidence: (H, W) float32 in [0, 1], the merge's own probability that each pixel
            is within 3 px, where the merge gives one (the learned merge; the rule when
            asked, ``score=True``); else None.
    """

    disparity: np.ndarray
    source: np.ndarray
    confidence: np.ndarray | None = None


def grey_image(image: np.ndarray, name: str, shape: tuple[int, int]) -> np.ndarray:
    """``image`` ((H, W, 3) or (H, W), of ``shape``) as (H, W) float32 grey, the channels'
    mean; ``name`` names it in the error for another size."""
    image = np.asarray(image)
    if image.shape[:2] != shape or image.ndim not in (2, 3):
        raise InputError(f"{name}: expected an image of size {shape} (the network's), got "
                         f"shape {image.shape}")
    if image.ndim == 2:
        return image.astype(np.float32)
    # the channels' sum in the order of NumPy's mean, over 3 (twice mean(axis=2)'s speed)
    grey = image[..., 0].astype(np.float32)
    for channel in range(1, image.shape[2]):
        np.add(grey, image[..., channel], out=grey, dtype=np.float32)
    grey /= np.float32(image.shape[2])
    return grey


def matching_cost(left: np.ndarray, right: np.ndarray, disparity: np.ndarray,
                  window: int = WINDOW) -> np.ndarray:
    """How badly ``disparity`` explains the pair, per pixel (lower is better).

    The left image against the right one warped by ``disparity`` (linear interpolation
    along the row), each minus its ``window x window`` mean, absolute difference averaged
    over the window. Pixels whose match falls outside the right image cost ``inf``.

    Args:
        left, right: (H, W) grey images (any scale, the same for both).
        disparity: (H, W) px.

    Returns:
        (H, W) float32.
    """
    height, width = disparity.shape
    x = np.arange(width, dtype=np.float32)[None] - disparity
    x0 = np.floor(x)
    frac = x - x0
    lo = np.clip(x0.astype(np.int64), 0, width - 1)
    hi = np.clip(lo + 1, 0, width - 1)
    rows = np.arange(height)[:, None]
    warped = (1 - frac) * right[rows, lo] + frac * right[rows, hi]
    error = np.abs((left - box_mean(left, window)) - (warped - box_mean(warped, window)))
    cost = box_mean(error, window)
    cost[x < 0] = np.inf
    return cost.astype(np.float32)


def box_mean(image: np.ndarray, size: int) -> np.ndarray:
    """The mean of each ``size x size`` window of a (H, W) map, the border mirrored (``d c b a
    | a b c d``: SciPy's ``uniform_filter`` with its default ``mode="reflect"``), in the
    map's float dtype (float32 for any other). OpenCV's box filter: 2x SciPy's speed on a
    KITTI frame."""
    import cv2  # on first use, as lsn.classical does

    image = np.ascontiguousarray(image)
    if image.dtype not in (np.float32, np.float64):
        image = image.astype(np.float32)
    return cv2.blur(image, (size, size), borderType=cv2.BORDER_REFLECT)
