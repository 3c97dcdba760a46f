"""Resizing disparity maps between a working scale and the input's size.

Disparities are pixels of their own map: resizing a map to another width multiplies its
values by the ratio of the widths.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from lsn.data.geometry import splat
from lsn.errors import InputError


def scaled_size(height: int, width: int, scale: float) -> tuple[int, int]:
    """``(round(H * scale), round(W * scale))``, at least 1 x 1."""
    if not (isinstance(scale, (int, float)) and not isinstance(scale, bool)
            and 0 < float(scale) <= 1):
        raise InputError(f"scale: expected a number in (0, 1], got {scale!r}")
    return max(1, round(height * float(scale))), max(1, round(width * float(scale)))


def resize_sparse_disparity(disparity: Tensor, size: tuple[int, int]) -> Tensor:
    """A sparse disparity map ``(..., H, W)`` resized to ``size = (h, w)``, points kept sparse.

    Each point moves to the pixel holding its (scaled) position, its disparity multiplied
    by ``w / W``; where several land on one pixel the nearest (largest disparity) wins.
    Nothing is interpolated, so no value between a foreground and a background point is
    invented.
    """
    height, width = disparity.shape[-2:]
    h, w = size
    if (h, w) == (height, width):
        return disparity
    flat = disparity.reshape(-1, height, width)
    batch, row, col = torch.nonzero(flat > 0, as_tuple=True)
    r = ((row.to(torch.float64) + 0.5) * (h / height)).long().clamp(max=h - 1)
    c = ((col.to(torch.float64) + 0.5) * (w / width)).long().clamp(max=w - 1)
    out = splat(flat[batch, row, col] * (w / width), batch * h + r, c, (flat.shape[0] * h, w))
    return out.view(*disparity.shape[:-2], h, w)


def resize_map(values: Tensor, size: tuple[int, int]) -> Tensor:
    """A dense map ``(B, C, h, w)`` resized bilinearly to ``size = (H, W)``, its values as
    they are (a confidence, a mask's share)."""
    if tuple(values.shape[-2:]) == tuple(size):
        return values
    return F.interpolate(values, size=size, mode="bilinear", align_corners=False)


def resize_nearest(values: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A (h, w) array (labels, a mask, a sparse map) resized to ``size = (H, W)`` by the
    nearest pixel (each output pixel takes the input pixel its centre falls in); its values
    as they are, its dtype kept."""
    height, width = values.shape[:2]
    if (height, width) == tuple(size):
        return values
    rows = np.minimum((np.arange(size[0]) + 0.5) * height / size[0], height - 1).astype(int)
    cols = np.minimum((np.arange(size[1]) + 0.5) * width / size[1], width - 1).astype(int)
    return np.ascontiguousarray(values[rows[:, None], cols[None, :]])


def upsample_disparity(disparity: Tensor, size: tuple[int, int]) -> Tensor:
    """A dense disparity ``(B, 1, h, w)`` resized bilinearly to ``size = (H, W)``, its values
    multiplied by ``W / w`` (pixels of the new size)."""
    if tuple(disparity.shape[-2:]) == tuple(size):
        return disparity
    return resize_map(disparity, size) * (size[1] / disparity.shape[-1])
