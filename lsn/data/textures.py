"""Real photographs as surface textures, mip-mapped, for the synthetic scenes.

A matcher trained on synthetic scenes must meet the statistics of real images, so the
surfaces of :mod:`lsn.data.synthetic` are textured with the photographs that ship with
scikit-image (:data:`PHOTOGRAPHS`). The Middlebury motorcycle pair
(``skimage.data.stereo_motorcycle``) is an evaluation pair and is refused.

:class:`TextureBank` holds the photographs and their mip-map pyramids in one flat uint8
atlas and samples them with trilinear filtering: bilinear within a level, linear between
the two levels around the requested one, mirrored beyond the borders. A texture lookup is
a function of the surface point alone (the caller picks the level from the point's
footprint in the left camera), so the two views of one point get the same colour.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Sequence

import numpy as np

from lsn.errors import InputError, size_text

PHOTOGRAPHS = ("astronaut", "brick", "camera", "chelsea", "coffee", "coins", "grass", "gravel",
               "hubble_deep_field", "immunohistochemistry", "moon", "rocket")
"""Photographs of ``skimage.data`` used as textures (all ship with scikit-image)."""

FORBIDDEN = ("stereo_motorcycle", "motorcycle")
"""Images never used for training: the Middlebury motorcycle pair is how lsn is judged."""

LEVELS = 6
"""Mip-map levels of every photograph (level ``l`` is ``2^l`` times smaller)."""


def load_photograph(name: str) -> np.ndarray:
    """``skimage.data.<name>()`` as (H, W, 3) float32 RGB in [0, 1] (grey repeated).

    Raises:
        ValueError: for the motorcycle pair, or a name that is not an image of
            ``skimage.data``.
    """
    import skimage.data

    if any(f in name for f in FORBIDDEN):
        raise InputError(f"photographs: {name!r} is the stereo evaluation pair and must never be "
                         f"used for training; choose from {', '.join(PHOTOGRAPHS)}")
    loader = getattr(skimage.data, name, None)
    if not callable(loader):
        raise InputError(f"photographs: {name!r} is not an image of skimage.data; choose from "
                         f"{', '.join(PHOTOGRAPHS)}")
    image = np.asarray(loader())
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    if image.ndim != 3 or image.shape[2] not in (3, 4):
        raise InputError(f"photographs: skimage.data.{name}() is not an RGB or grey image, got "
                         f"shape {image.shape}")
    image = image[..., :3]
    scale = 255.0 if image.dtype == np.uint8 else max(float(image.max()), 1e-12)
    return (image.astype(np.float32) / scale).clip(0.0, 1.0)


def _halve(image: np.ndarray) -> np.ndarray:
    """2 x 2 box average (a trailing odd row or column is dropped)."""
    h, w = image.shape[0] // 2 * 2, image.shape[1] // 2 * 2
    image = image[:h, :w]
    return 0.25 * (image[0::2, 0::2] + image[1::2, 0::2] + image[0::2, 1::2] + image[1::2, 1::2])


def _fold(x: np.ndarray, size: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bilinear taps of a signal mirrored beyond ``[0, size)`` (each edge pixel repeated).

    Returns the two pixel indices around ``x`` (pixel centres at integers) and the weight
    of the second.
    """
    extent = size.astype(x.dtype)
    period = 2 * extent
    t = x + 0.5
    t = t - period * np.floor(t / period)
    t = np.where(t >= extent, period - t, t) - 0.5  # in [-0.5, size - 0.5]
    low = np.floor(t)
    weight = t - low
    low = low.astype(np.int64)
    return np.maximum(low, 0), np.minimum(low + 1, size - 1), weight


class TextureBank:
    """Photographs and their pyramids, sampled trilinearly with mirrored borders.

    Args:
        names: images of ``skimage.data`` (default :data:`PHOTOGRAPHS`).

    Example:
        >>> bank = texture_bank()
        >>> rgb = bank.sample(np.array([0]), np.array([10.0]), np.array([20.0]), np.array([0.5]))
        >>> rgb.shape
        (1, 3)
    """

    def __init__(self, names: Sequence[str] = PHOTOGRAPHS):
        names = tuple(names)
        if not names:
            raise InputError("photographs: expected at least one image name, got none")
        self.names = names
        chunks, offsets, sizes, start = [], [], [], 0
        for name in names:
            image = load_photograph(name)
            if min(image.shape[:2]) < 2 ** LEVELS:
                raise InputError(f"photographs: {name!r} is {size_text(*image.shape[:2])}, "
                                 f"smaller than the {2 ** LEVELS} px its {LEVELS} levels need")
            row_offsets, row_sizes = [], []
            for _ in range(LEVELS):
                chunks.append(np.rint(image.reshape(-1, 3) * 255).astype(np.uint8))
                row_offsets.append(start)
                row_sizes.append(image.shape[:2])
                start += image.shape[0] * image.shape[1]
                image = _halve(image)
            offsets.append(row_offsets)
            sizes.append(row_sizes)
        self.atlas = np.concatenate(chunks)
        """(N, 3) uint8: every level of every photograph, row-major, one after the other."""
        self.offsets = np.asarray(offsets, dtype=np.int64)  # (P, LEVELS)
        self.sizes = np.asarray(sizes, dtype=np.int64)  # (P, LEVELS, 2): height, width

    def __len__(self) -> int:
        return len(self.names)

    def size(self, photo: int) -> tuple[int, int]:
        """(height, width) of photograph ``photo`` at full resolution."""
        return int(self.sizes[photo, 0, 0]), int(self.sizes[photo, 0, 1])

    def _bilinear(self, photo: np.ndarray, x: np.ndarray, y: np.ndarray, level: np.ndarray
                  ) -> np.ndarray:
        scale = np.ldexp(np.float32(1.0), -level.astype(np.int32))
        height = self.sizes[photo, level, 0]
        width = self.sizes[photo, level, 1]
        x0, x1, ax = _fold((x.astype(np.float32) + 0.5) * scale - 0.5, width)
        y0, y1, ay = _fold((y.astype(np.float32) + 0.5) * scale - 0.5, height)
        offset = self.offsets[photo, level]
        rows = offset + y0 * width, offset + y1 * width
        at = [np.take(self.atlas, r + c, axis=0).astype(np.float32) for r in rows for c in (x0, x1)]
        ax, ay = ax[:, None], ay[:, None]
        top = at[0] + ax * (at[1] - at[0])
        bottom = at[2] + ax * (at[3] - at[2])
        return (top + ay * (bottom - top)) * np.float32(1.0 / 255.0)

    def sample(self, photo: np.ndarray, x: np.ndarray, y: np.ndarray, level: np.ndarray
               ) -> np.ndarray:
        """Colours of photographs at points.

        Args:
            photo: (N,) int, which photograph.
            x, y: (N,) column and row in full-resolution pixels of that photograph (pixel
                centres at integers), any value (mirrored beyond the borders).
            level: (N,) mip-map level, ``log2`` of the photograph's pixels per image pixel;
                clipped to ``[0, LEVELS - 1]``.

        Returns:
            (N, 3) float32 RGB in [0, 1].
        """
        photo = np.asarray(photo, dtype=np.int64)
        level = np.clip(np.asarray(level, dtype=np.float64), 0.0, LEVELS - 1)
        low = np.floor(level).astype(np.int64)
        blend = (level - low).astype(np.float32)
        out = self._bilinear(photo, x, y, low)
        mixed = np.nonzero(blend > 1e-3)[0]
        if len(mixed):
            high = self._bilinear(photo[mixed], x[mixed], y[mixed], low[mixed] + 1)
            out[mixed] += blend[mixed, None] * (high - out[mixed])
        return out


@lru_cache(maxsize=4)
def texture_bank(names: tuple[str, ...] = PHOTOGRAPHS) -> TextureBank:
    """The process-wide :class:`TextureBank` of ``names`` (built once, then shared)."""
    return TextureBank(names)
