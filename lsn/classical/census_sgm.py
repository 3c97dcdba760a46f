"""Census + semi-global matching (Hirschmüller, TPAMI 2008), optionally guided by the Lidar.

The strongest classical Lidar-stereo fusion a stereo engineer builds in an afternoon, and
the classical partner of :func:`lsn.fuse`. Written in torch (CPU or GPU, the images' device
chosen by ``device``), the cost volume as ``(H, W, D)`` int16 with the disparity axis last,
and no loop over pixels, only over the scan line; on a CPU the same steps compiled by numba
(:mod:`lsn.classical.census_sgm_numba`, ``backend``: bit for bit the same integers and
float32 maps, about 3x faster on two cores), this torch code the reference and the GPU path:

1. **Census cost.** Each pixel of the grey image gets a ``census_height x census_width``
   census: one bit per neighbour, set where the neighbour is darker than the centre (the
   centre itself is left out; at most 63 bits). The matching cost of left pixel ``x`` at
   disparity ``d`` is the Hamming distance of the census at ``x`` in the left image and
   ``x - d`` in the right one, divided by the number of bits: a cost ``C(p, d)`` in [0, 1].
   Where ``x - d`` leaves the right image the cost is 1. The distances of a whole row are
   one banded matrix product of the censuses as +-1 vectors (:func:`census_cost`).
2. **Guidance by the Lidar** (Poggi et al., CVPR 2019, "Guided Stereo Matching", in the
   form written for a cost): at each Lidar pixel with disparity ``h`` (px),
   ``C(p, d) += k (1 - exp(-(d - h)^2 / (2 c^2)))`` before aggregation, so that SGM spreads
   the hint to the pixels around it. ``k = 0`` (or no Lidar) turns it off.
3. **Semi-global aggregation** along 4 (horizontal and vertical) or 8 (and the diagonals)
   paths r: ``L_r(p, d) = C(p, d) + min(L_r(p - r, d), L_r(p - r, d -+ 1) + P1,
   min_k L_r(p - r, k) + P2) - min_k L_r(p - r, k)``, and ``S(p, d) = sum_r L_r(p, d)``. A
   path starts at the image border with ``L_r = C``.
4. **Both views from one aggregation.** Winner-take-all on ``S`` gives the left view; the
   right view's volume is the same one read along the match, ``S_R(x, d) = S(x + d, d)``
   (columns where ``x + d`` leaves the image are never chosen). Each winner is refined by a
   parabola through its two neighbours' costs (sub-pixel, within +-0.5 px); a winner at
   either end of the range (0 or D - 1, where the true minimum may lie beyond it, and 0 would
   read as "no value") is invalid.
5. **Speckle filter** (OpenCV's ``filterSpeckles``: connected regions of at most
   ``speckle_window`` pixels whose neighbours differ by at most ``speckle_range`` px are
   removed) and the **left-right check** ``|d_L(x) - d_R(x - d_L)| <= lr_tolerance``.
6. **Confidence** from the aggregated cost: ``1 - S_1 / S_2``, ``S_1`` the best cost and
   ``S_2`` the best one more than 1 px away from it (0 where the two are alike, near 1 for a
   sharp, unique minimum), 0 where a check removed the pixel.

The cost, the penalties and the guidance are fixed-point: one unit of cost is
:func:`cost_units` int16 steps, as many as the sum over the paths can hold without overflow
(each ``L_r`` is at most ``C + P2``). Memory: ``H W D`` int16 cells for the cost (reused
as the winners' workspace), as many for the aggregate (the right view reads it in place):
a KITTI frame at 192 disparities about 0.4 GB, and the censuses as float32 signs, 62 x 4
bytes a pixel per view (0.23 GB) while the cost is built (numba: the aggregate alone, 0.18
GB, each pixel's cost made where a path reaches it from the censuses as 8 bytes a pixel;
numba itself holds about 0.15 GB once loaded).

Example:
    >>> rng = np.random.default_rng(0)
    >>> base = (rng.random((32, 96)) * 255).astype(np.uint8)
    >>> out = census_sgm(base[:, :80], base[:, 4:84], max_disparity=16)
    >>> float(np.median(out.disparity[out.valid]))
    4.0
"""

from __future__ import annotations

import functools
import math
from types import ModuleType
from typing import Any, Literal

import numpy as np
import torch
from pydantic import Field, model_validator
from torch import Tensor

from lsn.classical.base import ClassicalDisparity, disagreement, pair_inputs, search_range
from lsn.errors import InputError
from lsn.io import as_map
from lsn.config.registries import CLASSICAL
from lsn.config.spec import Spec, validate

INT16_MAX = 32767
BLOCK = 64
"""Left pixels of a row matched at once by one block of the cost's GEMM."""


class CensusSGMSpec(Spec):
    """Census cost, semi-global matching, both views from one aggregation; guided by the
    Lidar when given one. Costs and penalties in units of the census cost, which is in [0, 1]."""

    type: Literal["census-sgm"] = "census-sgm"
    census_height: int = Field(7, ge=1, le=15, description="census window rows, px (odd)")
    census_width: int = Field(9, ge=1, le=15, description="census window columns, px (odd); "
                              "at most 63 neighbours in all")
    paths: Literal[4, 8] = Field(4, description="aggregation paths: 4 (rows and columns) or "
                                 "8 (and the diagonals)")
    p1: float = Field(0.25, gt=0, description="penalty of a 1 px disparity change")
    p2: float = Field(1.0, gt=0, description="penalty of a larger change (> p1)")
    guidance_k: float = Field(1.0, ge=0, le=16, description="height k of the Lidar's "
                              "guidance, 1 - exp(-(d - h)^2 / 2 c^2) times k; 0 = off")
    guidance_c: float = Field(1.0, gt=0, description="width c of the guidance, px")
    lr_check: bool = Field(True, description="invalidate pixels the other view disagrees with")
    lr_tolerance: float = Field(1.0, gt=0, description="largest left-right disagreement "
                                "kept, px")
    speckle_window: int = Field(100, ge=0, description="largest speckle removed, px; 0 = off")
    speckle_range: float = Field(2.0, ge=0, description="disparity step within a speckle, px")
    device: str | None = Field(None, description="torch device of the matching; None: cuda "
                               "when available (cpu for the numba backend), else cpu")
    backend: Literal["auto", "torch", "numba"] = Field(
        "auto", description="the code that matches: 'numba' (compiled, on the "
        "CPU), 'torch' (the reference; CPU or GPU), 'auto': numba on a CPU where numba is "
        "importable, else torch")

    @model_validator(mode="after")
    def _odd_and_ordered(self) -> "CensusSGMSpec":
        for name in ("census_height", "census_width"):
            if getattr(self, name) % 2 == 0:
                raise InputError(f"{name}: expected an odd number, got {getattr(self, name)}")
        bits = self.census_height * self.census_width - 1
        if not 1 <= bits <= 63:
            raise InputError(f"census_height, census_width: expected 2 to 64 pixels in the "
                             f"window (63 neighbours at most), got {self.census_height} x "
                             f"{self.census_width}")
        if self.p2 <= self.p1:
            raise InputError(f"p2: expected more than p1 = {self.p1}, got {self.p2}")
        if self.backend == "numba" and self.device is not None and \
                self.device.split(":")[0] != "cpu":
            raise InputError(f"backend: expected 'torch' or 'auto' on device {self.device!r} "
                             f"(numba compiles for the CPU), got 'numba'")
        return self


@CLASSICAL.register
class CensusSGM:
    """The matcher of :func:`census_sgm`, configured once:
    ``CensusSGM(...)(left, right, max_disparity, lidar_left=None)``.

    Args: the fields of :class:`CensusSGMSpec`.

    Raises:
        InputError: ``backend="numba"`` where numba is not importable.
    """

    Spec = CensusSGMSpec
    takes_lidar = True
    """Called with ``lidar_left=`` by :func:`lsn.classical.base.match` (and so by lsn.fuse)."""

    def __init__(self, census_height: int = 7, census_width: int = 9, paths: int = 4,
                 p1: float = 0.25, p2: float = 1.0, guidance_k: float = 1.0,
                 guidance_c: float = 1.0, lr_check: bool = True, lr_tolerance: float = 1.0,
                 speckle_window: int = 100, speckle_range: float = 2.0,
                 device: str | None = None, backend: str = "auto"):
        self.spec: CensusSGMSpec = validate(CensusSGMSpec, {
            "census_height": census_height, "census_width": census_width, "paths": paths,
            "p1": p1, "p2": p2, "guidance_k": guidance_k, "guidance_c": guidance_c,
            "lr_check": lr_check, "lr_tolerance": lr_tolerance,
            "speckle_window": speckle_window, "speckle_range": speckle_range,
            "device": device, "backend": backend}, "census-sgm")
        if backend == "numba" and _compiled() is None:
            raise InputError("backend: expected 'torch' or 'auto' where numba is not "
                             "importable (pip install numba), got 'numba'")

    @property
    def device(self) -> torch.device:
        """The torch device a call matches on: ``device``, else cpu for the numba backend,
        else cuda when available, else cpu."""
        s = self.spec
        if s.device is not None:
            return torch.device(s.device)
        return torch.device("cuda" if s.backend != "numba" and torch.cuda.is_available()
                            else "cpu")

    @property
    def backend(self) -> str:
        """The code a call runs: ``"numba"`` (the spec's ``backend`` "numba", or "auto" on a
        CPU where numba is importable) or ``"torch"``."""
        if self.spec.backend == "auto":
            return "numba" if self.device.type == "cpu" and _compiled() is not None else "torch"
        return self.spec.backend

    def __call__(self, left: np.ndarray, right: np.ndarray, max_disparity: float,
                 lidar_left: np.ndarray | None = None) -> ClassicalDisparity:
        """The left view's disparity; see :func:`census_sgm`."""
        return self._views(left, right, max_disparity, lidar_left, both=False)[0]

    def pair(self, left: np.ndarray, right: np.ndarray, max_disparity: float,
             lidar_left: np.ndarray | None = None
             ) -> tuple[ClassicalDisparity, ClassicalDisparity]:
        """Both views' disparities (left, right) from one aggregation, each checked against
        the other (with ``lr_check``)."""
        return self._views(left, right, max_disparity, lidar_left, both=True)

    def _views(self, left: np.ndarray, right: np.ndarray, max_disparity: float,
               lidar_left: np.ndarray | None, both: bool) -> list[ClassicalDisparity]:
        """The left view, and the right one in full when ``both`` (else only its disparity,
        for the left-right check)."""
        s = self.spec
        left, right = pair_inputs(left, right)
        count = disparity_count(max_disparity, left.shape[1])
        lidar = _lidar(lidar_left, left.shape[:2])
        unit = cost_units(census_bits(s.census_height, s.census_width), s.paths,
                          s.guidance_k if lidar is not None else 0.0, s.p2)
        penalties = round(s.p1 * unit), round(s.p2 * unit)
        grey = [_grey(x) for x in (left, right)]
        guided = lidar is not None and s.guidance_k > 0
        window = (s.census_height, s.census_width)
        with torch.inference_mode():
            if self.backend == "numba":
                hints = None if not guided else [x.numpy() for x in guidance(
                    torch.from_numpy(lidar), count, s.guidance_k * unit, s.guidance_c)]
                _, disparity, confidence = _compiled().match(*grey, count, unit, window,
                                                             *penalties, s.paths, hints, both)
            else:
                cost = census_cost(*(torch.from_numpy(g).to(self.device) for g in grey),
                                   count, unit, window)
                if guided:
                    guide(cost, torch.from_numpy(lidar).to(cost.device), s.guidance_k * unit,
                          s.guidance_c)
                disparity, confidence = _torch_views(cost, *penalties, s.paths, both)
        d_left, d_right = [_speckles(d, s.speckle_window, s.speckle_range) for d in disparity]
        out = [self._result(d_left, d_right, confidence[0], "left")]
        if both:
            out.append(self._result(d_right, d_left, confidence[1], "right"))
        return out

    def _result(self, own: np.ndarray, other: np.ndarray, confidence: np.ndarray, side: str
                ) -> ClassicalDisparity:
        valid = np.isfinite(own)
        if self.spec.lr_check:
            valid &= disagreement(own, other, side) <= self.spec.lr_tolerance
        return ClassicalDisparity(np.where(valid, own, 0.0).astype(np.float32),
                                  np.where(valid, confidence, 0.0).astype(np.float32), valid)

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={getattr(self.spec, k)!r}" for k in type(self.spec).model_fields
                           if k != "type")
        return f"CensusSGM({fields})"


def _torch_views(cost: Tensor, p1: int, p2: int, paths: int, both: bool
                 ) -> tuple[list[np.ndarray], list[np.ndarray | None]]:
    """The torch backend's aggregation and winners of ``cost`` (H, W, D) int16 (penalties in
    int16 steps; its memory is reused): both views' (H, W) float32 disparities, px (NaN where
    not kept), and confidences (the right view's only with ``both``, else None)."""
    h, w, count = cost.shape
    # S, and the columns the right view reads past it (aggregate zeroes the first w)
    padded = torch.empty((h, w + count, count), dtype=torch.int16, device=cost.device)
    padded[:, w:] = INT16_MAX
    aggregate(cost, p1, p2, paths, out=padded[:, :w])
    # the cost's memory is the winners' workspace (it holds at least H W D cells)
    scratch = cost.as_strided((h, w, count), (w * count, count, 1), 0)
    views = [winner(padded[:, :w], scratch),
             winner(scratch.copy_(right_view(padded, w)), scratch) if both else
             winner(right_view(padded, w))]
    return ([d.cpu().numpy() for d, _ in views],
            [None if c is None else c.cpu().numpy() for _, c in views])


@functools.cache
def _compiled() -> ModuleType | None:
    """:mod:`lsn.classical.census_sgm_numba`, or None where numba is not importable (its
    first import here, not at lsn's: numba takes a few tenths of a second to import)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return None
    from lsn.classical import census_sgm_numba

    return census_sgm_numba


def census_sgm(left: np.ndarray, right: np.ndarray, max_disparity: float,
               lidar_left: np.ndarray | None = None, **options: Any) -> ClassicalDisparity:
    """The left view's disparity by census + SGM, guided by ``lidar_left`` (module docstring).

    Args:
        left, right: a rectified pair, uint8 ``(H, W, 3)`` or ``(H, W)``, or floats in
            [0, 1] of those shapes; the same shape and dtype.
        max_disparity: the largest disparity searched, px (disparities 0 to
            ``ceil(max_disparity)``); narrower than the image.
        lidar_left: ``(H, W)`` Lidar disparity of the left view, px, 0 = no point; None (or
            ``guidance_k=0``): no guidance.
        **options: the fields of :class:`CensusSGMSpec`.

    Returns:
        :class:`ClassicalDisparity` of the left view: disparity (H, W) float32 px, 0 where
        invalid; confidence (H, W) float32 in [0, 1]; valid (H, W) bool.

    Raises:
        ValueError / TypeError: naming the argument, for a bad image, Lidar or range.
    """
    return CensusSGM(**options)(left, right, max_disparity, lidar_left)


def disparity_count(max_disparity: float, width: int) -> int:
    """The number of disparities searched, ``ceil(max_disparity) + 1`` (0 px included).

    Raises:
        TypeError: ``max_disparity`` not a number.
        ValueError: not a positive finite number, or not narrower than the image (``width``
            px).
    """
    count = math.ceil(search_range(max_disparity)) + 1
    if count > width:
        raise InputError(f"max_disparity: expected a range narrower than the image's width "
                         f"({width} px), got {max_disparity}")
    return count


def census_bits(height: int, width: int) -> int:
    """Bits of a ``height x width`` census: every neighbour of the centre."""
    return height * width - 1


def cost_units(bits: int, paths: int, guidance: float, p2: float) -> int:
    """int16 steps per unit of cost: a multiple of ``bits`` (so that a Hamming distance is
    exact), as large as lets the sum over ``paths`` paths of ``L_r <= C + P2`` (with ``C`` at
    most ``1 + guidance``) stay below 2^15, and at most 8 steps a bit."""
    per_bit = min(8, INT16_MAX // (paths * bits * (1 + guidance + p2) + 1))
    if per_bit < 1:
        raise InputError(f"guidance_k, p2: expected a sum 1 + k + p2 that {paths} paths can "
                         f"add up in 16 bits, got 1 + {guidance} + {p2}")
    return per_bit * bits


def census(grey: Tensor, height: int, width: int, margins: tuple[int, int] = (0, 0)
           ) -> Tensor:
    """The census transform as signs: (H, W) grey -> (H, bits, W) float32, entry i +1 where
    neighbour i of the ``height x width`` window (row-major, the centre left out) is darker
    than the centre, else -1. Neighbours outside the image repeat the border pixel.

    ``margins`` (left, right): that many columns of zeros on either side, (H, bits,
    left + W + right), written in place (no copy of the censuses to pad them)."""
    rows, cols = height // 2, width // 2
    padded = torch.nn.functional.pad(grey[None, None], (cols, cols, rows, rows),
                                     mode="replicate")[0, 0]
    h, w = grey.shape
    before, after = margins
    out = torch.empty(h, census_bits(height, width), before + w + after, dtype=torch.float32,
                      device=grey.device)
    out[..., :before] = 0
    out[..., before + w:] = 0
    signs = out[..., before:before + w]
    bit = 0
    for dy in range(height):
        for dx in range(width):
            if dy == rows and dx == cols:
                continue
            torch.lt(padded[dy:dy + h, dx:dx + w], grey, out=signs[:, bit])
            bit += 1
    signs.mul_(2).sub_(1)
    return out


def census_cost(left: Tensor, right: Tensor, count: int, unit: int,
                window: tuple[int, int]) -> Tensor:
    """The census matching cost volume of two (H, W) grey images: (H, W, count) int16,
    ``C(y, x, d) = unit * hamming(c_L(y, x), c_R(y, x - d)) / bits`` with ``c`` the
    :func:`census` of ``window`` (height, width); ``unit`` where ``x - d`` leaves the image.

    The Hamming distance of two censuses a, b of ``bits`` signs is ``(bits - a . b) / 2``,
    and the dot products of a row's left pixels with the right pixels 0 to ``count - 1``
    columns to their left are a banded matrix product: blocks of :data:`BLOCK` left pixels
    against the ``BLOCK + count - 1`` right pixels they can match, one batched GEMM a row
    on strided views of the censuses (no copy), the band read out of each block. The
    censuses are made with the zero margins those views read past the image.
    """
    h, w = left.shape
    blocks = -(-w // BLOCK)
    span = BLOCK + count - 1  # right pixels a block of left pixels can match
    a = census(left, *window, margins=(0, blocks * BLOCK - w))
    # right pixels from column -(count - 1) (0 before the image) to the padded end
    b = census(right, *window, margins=(count - 1, blocks * BLOCK - w))
    bits = a.shape[1]
    step = unit // bits  # int16 steps per bit
    # step * hamming = step / 2 * (bits - a . b), in the GEMM's epilogue
    offset = torch.full((1, 1, 1), step * bits / 2, device=left.device)
    cost = torch.empty(h, blocks, BLOCK, count, dtype=torch.int16, device=left.device)
    for y in range(h):
        pixels = a[y].as_strided((blocks, BLOCK, bits), (BLOCK, 1, a.shape[-1]))
        windows = b[y].as_strided((blocks, bits, span), (BLOCK, b.shape[-1], 1))
        dots = torch.baddbmm(offset, pixels, windows, alpha=-step / 2)
        # block pixel i against window column i + count - 1 - d
        band = dots.as_strided((blocks, BLOCK, count), (BLOCK * span, span + 1, 1))
        cost[y] = band.flip(-1)
    cost = cost.view(h, blocks * BLOCK, count)[:, :w]
    near = min(count, w)  # the columns x < count - 1 have disparities with x - d < 0
    outside = torch.arange(count, device=left.device)[None, :] > torch.arange(
        near, device=left.device)[:, None]  # (x, d): x - d < 0
    cost[:, :near].masked_fill_(outside[None], unit)
    return cost


def guidance(lidar: Tensor, count: int, height: float, width: float
             ) -> tuple[Tensor, Tensor, Tensor]:
    """The Lidar's guidance at its pixels: their rows and columns (P,) int64 (the pixels of
    ``lidar`` (H, W) with a disparity ``h > 0`` px) and the extra cost (P, count) int16,
    ``round(height (1 - exp(-(d - h)^2 / (2 width^2))))`` at disparity d (px)."""
    rows, cols = torch.nonzero(lidar > 0, as_tuple=True)
    hint = lidar[rows, cols].to(torch.float32)[:, None]
    d = torch.arange(count, device=lidar.device, dtype=torch.float32)[None]
    # in place, one (P, count) float32 temporary (a KITTI scan's at 192 disparities: 15 MB);
    # the exponent clamped at -30, where 1 - exp is 1 in float32 as it is below: the same
    # notch, without exp's slow path for the far disparities' large ones (half the time)
    notch = (d - hint).square_().neg_().div_(2 * width ** 2).clamp_min_(-30).exp_()
    extra = notch.neg_().add_(1).mul_(height).round_()
    return rows, cols, extra.to(torch.int16)


def guide(cost: Tensor, lidar: Tensor, height: float, width: float) -> None:
    """Add the Lidar's :func:`guidance` to ``cost`` (H, W, D) int16 in place:
    ``height (1 - exp(-(d - h)^2 / (2 width^2)))`` at each pixel with a point ``h > 0`` px."""
    rows, cols, extra = guidance(lidar, cost.shape[-1], height, width)
    cost[rows, cols] += extra


def _step(prev: Tensor, cost: Tensor, p1: int, p2: int, out: Tensor, near: Tensor) -> None:
    """One step of the SGM recurrence along paths: ``prev`` (..., D) the previous pixels'
    ``L_r``, ``cost`` (..., D) these pixels' ``C``; their ``L_r`` is written to ``out``
    (``near`` is scratch of that shape)."""
    least = prev.amin(-1, keepdim=True)
    torch.minimum(prev, least + p2, out=out)
    torch.add(prev, p1, out=near)
    torch.minimum(out[..., 1:], near[..., :-1], out=out[..., 1:])
    torch.minimum(out[..., :-1], near[..., 1:], out=out[..., :-1])
    out -= least
    out += cost


def aggregate(cost: Tensor, p1: int, p2: int, paths: int, out: Tensor | None = None
              ) -> Tensor:
    """``S(p, d) = sum_r L_r(p, d)`` over 4 or 8 paths (module docstring): (H, W, D) int16,
    written to ``out`` when given (an (H, W, D) int16 tensor, e.g. a view of a larger one).

    Two opposite paths step together, their pixels stacked: the horizontal ones along the
    columns (all rows at once: columns ``i`` and ``W - 1 - i`` at step ``i``), the others
    along the rows (all columns at once). Each pair keeps two buffers, the previous and the
    current pixels' ``L_r``; a row path's buffer has a column of zeros on either side, which
    a diagonal path reads as the neighbour of a border pixel (a path that starts there has
    ``L_r = C``, as at any border).
    """
    h, w, count = cost.shape
    total = torch.zeros_like(cost) if out is None else out.zero_()
    options = {"dtype": cost.dtype, "device": cost.device}
    for axis, length, across in ((1, w, h), (0, h, w)):  # columns, then rows
        line = (lambda x, i: x[:, i]) if axis == 1 else (lambda x, i: x[i])
        pad = 1 if axis == 0 else 0
        # a diagonal path reads the previous row's pixel x - shift
        for shift in (0, 1, -1) if paths == 8 and axis == 0 else (0,):
            buffers = [torch.zeros(across + 2 * pad, 2, count, **options) for _ in range(2)]
            near = torch.empty(across, 2, count, **options)
            for i in range(length):
                j = length - 1 - i
                here = torch.stack((line(cost, i), line(cost, j)), dim=1)
                prev = buffers[i % 2][pad - shift:pad - shift + across]
                current = buffers[1 - i % 2][pad:pad + across]
                _step(prev, here, p1, p2, current, near)
                line(total, i).add_(current[:, 0])
                line(total, j).add_(current[:, 1])
    return total


def right_view(padded: Tensor, width: int) -> Tensor:
    """The right view's aggregated volume, read in place from the left one,
    ``S_R(x, d) = S(x + d, d)``.

    Args:
        padded: (H, W + D, D) int16: ``S`` in the first ``width`` (W) columns, INT16_MAX in
            the other D (read where ``x + d`` leaves the image).
    Returns:
        (H, W, D) int16, a strided view of ``padded``.
    """
    h, _, count = padded.shape
    return padded.as_strided((h, width, count), (padded.stride(0), count, count + 1))


def winner(total: Tensor, scratch: Tensor | None = None) -> tuple[Tensor, Tensor | None]:
    """Winner-take-all with a parabola's sub-pixel offset, and the confidence
    ``1 - S_1 / S_2``.

    Args:
        total: (H, W, D) int16 aggregated costs (INT16_MAX: not matchable); may be a
            strided view.
        scratch: (H, W, D) int16 workspace for the confidence (may be ``total`` itself,
            which is then overwritten); None: no confidence.

    Returns:
        (H, W) float32 disparity, px (NaN where nothing was matchable), and (H, W) float32
        confidence in [0, 1] (None without ``scratch``).
    """
    count = total.shape[-1]
    if scratch is not None and scratch is not total:
        total = scratch.copy_(total)
    best, index = total.min(-1)
    at = index[..., None]
    low = total.gather(-1, (at - 1).clamp_min(0))[..., 0].float()
    high = total.gather(-1, (at + 1).clamp_max(count - 1))[..., 0].float()
    centre = best.float()
    curve = low - 2 * centre + high
    inner = (index > 0) & (index < count - 1) & (curve > 0)
    offset = torch.where(inner, (low - high) / (2 * curve.clamp_min(1e-6)), 0.0)
    disparity = index.float() + offset.clamp(-0.5, 0.5)
    # a winner at either end of the range may be a minimum beyond it (and 0 reads as "no
    # value" in a disparity map): not kept
    ends = (index == 0) | (index == count - 1) | (best == INT16_MAX)
    disparity = torch.where(ends, float("nan"), disparity)
    if scratch is None:
        return disparity, None
    # S_2: the best cost more than 1 px from the winner
    near = (at + torch.tensor([-1, 0, 1], device=total.device)).clamp(0, count - 1)
    second = total.scatter_(-1, near, INT16_MAX).amin(-1).float()
    confidence = torch.where(second > 0, 1 - centre / second.clamp_min(1), 0.0).clamp(0, 1)
    return disparity, confidence


def _grey(image: np.ndarray) -> np.ndarray:
    """(H, W) float32 luminance of a uint8 (H, W, 3) or (H, W) image."""
    if image.ndim == 2:
        return image.astype(np.float32)
    return image.astype(np.float32) @ np.array([0.299, 0.587, 0.114], np.float32)


def _lidar(lidar: Any, shape: tuple[int, int]) -> np.ndarray | None:
    """``lidar`` ((H, W), (1, H, W) or (1, 1, H, W), NumPy or torch) as an (H, W) float32
    map of finite disparities >= 0, or None when absent or empty."""
    if lidar is None:
        return None
    lidar = as_map(lidar, "lidar_left").astype(np.float32)
    if lidar.shape != shape:
        raise InputError(f"lidar_left: expected the images' size {shape} (H, W), got shape "
                         f"{lidar.shape}")
    if not np.isfinite(lidar).all() or (lidar < 0).any():
        raise InputError("lidar_left: expected finite disparities >= 0 px (0 = no point), got "
                         f"values in [{np.nanmin(lidar)}, {np.nanmax(lidar)}]")
    return lidar if (lidar > 0).any() else None


def _speckles(disparity: np.ndarray, window: int, step: float) -> np.ndarray:
    """``disparity`` (NaN = invalid) with OpenCV's speckle filter applied (NaN where removed)."""
    if window <= 0:
        return disparity
    import cv2

    valid = np.isfinite(disparity)
    fixed = np.where(valid, np.rint(disparity * 16), -16).astype(np.int16)
    cv2.filterSpeckles(fixed, -16, window, max(1, int(round(step * 16))))
    return np.where(valid & (fixed >= 0), disparity, np.nan).astype(np.float32)
