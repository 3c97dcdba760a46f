"""Virtual pattern projection, a peer's row in the benchmarks (not part of lsn).

Bartolomei, Poggi, Tosi, Conti, Mattoccia, "Active Stereo Without Pattern Projector", ICCV
2023: each Lidar point paints one random colour into a ``patch x patch`` square at its pixel
in the left image and at its match ``x - d`` in the right one, blended with the image
(``(1 - alpha) I + alpha colour``), and any stereo matcher then runs on the painted pair
unchanged. Occlusion handling: a point whose match in the right image falls on the patch of
a nearer point (a larger disparity, by more than 1 px) is occluded in the right view and is
painted in neither image (a pattern with no match would mislead the matcher). The match is
rounded to the nearest pixel (the paper splats it over two). The method is patent pending
(University of Bologna): lsn measures it as a peer and does not ship it.
"""

from __future__ import annotations

import numpy as np

PATCH = 3
ALPHA = 0.4


def virtual_patterns(left: np.ndarray, right: np.ndarray, lidar: np.ndarray, *,
                     patch: int = PATCH, alpha: float = ALPHA, seed: int = 0
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The pair with each Lidar point's pattern painted in (module docstring).

    Args:
        left, right: (H, W, 3) or (H, W) uint8 images.
        lidar: (H, W) Lidar disparity of the left view, px, 0 = no point.
        patch: side of each painted square, px (odd).
        alpha: blending weight of the pattern.
        seed: seeds the random colours.

    Returns:
        The painted (left, right), uint8 copies of the inputs' shapes.
    """
    if patch % 2 == 0 or patch < 1:
        raise ValueError(f"patch: expected an odd number of px, got {patch}")
    height, width = lidar.shape
    rows, cols = np.nonzero(lidar > 0)
    d = lidar[rows, cols]
    match = np.rint(cols - d).astype(np.int64)
    seen = (match >= 0) & (match < width)
    rows, cols, d, match = rows[seen], cols[seen], d[seen], match[seen]
    # the right view's z-buffer over the patches: the largest disparity painted at each pixel
    half = patch // 2
    nearest = np.zeros((height, width), np.float32)
    offsets = [(dy, dx) for dy in range(-half, half + 1) for dx in range(-half, half + 1)]
    for dy, dx in offsets:
        y, x = np.clip(rows + dy, 0, height - 1), np.clip(match + dx, 0, width - 1)
        np.maximum.at(nearest, (y, x), d)
    visible = nearest[rows, match] <= d + 1.0
    rows, cols, match = rows[visible], cols[visible], match[visible]
    channels = 1 if left.ndim == 2 else left.shape[2]
    colours = np.random.default_rng(seed).integers(0, 256, (len(rows), channels)).astype(
        np.float32)
    out = []
    for image, xs in ((left, cols), (right, match)):
        painted = image.astype(np.float32).reshape(height, width, channels)
        for dy, dx in offsets:
            y, x = np.clip(rows + dy, 0, height - 1), np.clip(xs + dx, 0, width - 1)
            painted[y, x] = (1 - alpha) * painted[y, x] + alpha * colours
        out.append(np.clip(np.rint(painted), 0, 255).astype(np.uint8).reshape(image.shape))
    return out[0], out[1]
