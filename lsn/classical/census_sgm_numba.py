"""The census SGM of :mod:`lsn.classical.census_sgm` compiled for the CPU by numba: the
census cost, the path aggregation and both views' winners, the same integers (the
aggregate, int16) and the same float32 disparities and confidences, bit for bit, as the
torch code there, which stays the reference and the GPU path. :class:`CensusSGM` runs it on
a CPU where numba is importable (its ``backend`` field); the grey images, the guidance's notch, the
speckle filter and the left-right check are the torch module's, shared.

Each kernel runs over independent lines of the image, in parallel (``prange``) on as many
threads as torch uses (``torch.set_num_threads``, at most ``NUMBA_NUM_THREADS``):

- :func:`census_codes`: each pixel's census as the bits of an unsigned 64-bit integer (the
  neighbours in the torch code's order, darker than the centre = 1), rows in parallel;
- :func:`match`: the vertical (and diagonal) paths down and up the image, blocks of
  neighbouring columns (or diagonals) in parallel; then the horizontal paths a row per
  thread, and, while the row of ``S`` is in the cache, the winners of both views (the right
  view's ``S_R(x, d) = S(x + d, d)`` read from the same row). A path makes each pixel's
  cost where it reaches it (:func:`_pixel`: ``step`` times the popcount of two codes' XOR,
  the Hamming distance the torch code gets from a GEMM of the censuses as signs, plus the
  Lidar's guidance, kept for the Lidar's pixels only): the cost volume is never held, and
  ``S`` is the matcher's one (H, W, D) volume.

The recurrence is int16 arithmetic, as the torch code's (which never overflows:
:func:`lsn.classical.census_sgm.cost_units`); the float32 winners are the same operations
in the same order.

Each kernel is compiled twice, on first use and cached beside this file (``cache=True``; a
few seconds for the first call on a machine, tenths of a second to load the cache later):
parallel, and serial for one thread and for a forked child (a DataLoader worker, say),
where GNU OpenMP, numba's threading layer here, would terminate the process.
"""

from __future__ import annotations

import os
from types import FunctionType
from typing import Callable

import numba
import numpy as np
import torch
from numba import njit, prange, types
from numba.extending import intrinsic

from lsn.classical.census_sgm import INT16_MAX, census_bits
from lsn.errors import InputError

_I16, _U16 = np.int16, np.uint16
_KEY = 2 ** 32
LINES = 16
"""Neighbouring lines of a vertical or diagonal path that one thread steps together."""

_forked = False
"""Whether this process is a fork of one that imported this module (runs serially)."""


def _in_child() -> None:
    """At a fork, in the child: the kernels run serially from now on."""
    global _forked
    _forked = True


os.register_at_fork(after_in_child=_in_child)


class _Kernel:
    """A kernel with ``prange`` loops, compiled (lazily, cached apart: numba's cache index
    does not tell the two apart by their options) serially and in parallel; a call runs the
    parallel one on torch's threads (at most ``NUMBA_NUM_THREADS``) where there are more
    than one and the process is not a forked child."""

    def __init__(self, function: Callable):
        serial = FunctionType(function.__code__, function.__globals__,
                              f"{function.__name__}_serial", function.__defaults__)
        serial.__qualname__ = f"{function.__qualname__}_serial"
        self.serial = njit(cache=True)(serial)
        self.parallel = njit(parallel=True, cache=True)(function)
        self.__doc__ = function.__doc__

    def __call__(self, *args):
        threads = _threads()
        if threads > 1:
            numba.set_num_threads(threads)
            return self.parallel(*args)
        return self.serial(*args)


def _threads() -> int:
    """The threads a kernel runs on: torch's (at most ``NUMBA_NUM_THREADS``), 1 in a forked
    child."""
    return 1 if _forked else min(torch.get_num_threads(), numba.config.NUMBA_NUM_THREADS)


@intrinsic
def _popcount(typingctx, value):
    """The set bits of a uint64 (LLVM's ctpop: one instruction where the CPU has it)."""
    if value != types.uint64:
        return None

    def codegen(context, builder, signature, args):
        return builder.ctpop(args[0])

    return types.uint64(types.uint64), codegen


@_Kernel
def _codes(padded: np.ndarray, height: int, width: int, out: np.ndarray) -> None:
    """``out`` (H, W) uint64: the census codes of the (H + height - 1, W + width - 1) image
    ``padded`` (the grey image with its border repeated), a row per iteration in parallel,
    one neighbour at a time over the row (a loop of vector instructions)."""
    h, w = out.shape
    rows, cols = height // 2, width // 2
    one = np.uint64(1)
    for y in prange(h):
        code = out[y]
        code[:] = 0
        centre = padded[y + rows, cols:cols + w]
        for dy in range(height):
            for dx in range(width):
                if dy != rows or dx != cols:
                    for x in range(w):
                        code[x] = (code[x] << one) | np.uint64(padded[y + dy, x + dx] < centre[x])


def census_codes(grey: np.ndarray, height: int, width: int) -> np.ndarray:
    """The census transform as bits: (H, W) float32 grey -> (H, W) uint64, bit
    ``bits - 1 - i`` set where neighbour i of the ``height x width`` window (row-major, the
    centre left out, at most 63) is darker than the centre; neighbours outside the image
    repeat the border pixel (:func:`lsn.classical.census_sgm.census`, as bits)."""
    padded = np.pad(np.asarray(grey, np.float32), ((height // 2,) * 2, (width // 2,) * 2),
                    mode="edge")
    out = np.empty(grey.shape, np.uint64)
    _codes(padded, height, width, out)
    return out


@njit(cache=True)
def _pixel(left: np.ndarray, right: np.ndarray, y: int, x: int, step: int, unit: int,
           index: np.ndarray, extra: np.ndarray, out: np.ndarray) -> None:
    """Pixel (y, x)'s cost ``C`` (D,) int16 to ``out``, made from the (H, W) uint64 census
    codes of both views: ``step * popcount(left(x) ^ right(x - d))``, ``unit`` where
    ``x - d < 0``, plus the guidance ``extra[index[y, x]]`` (D,) int16 where the pixel has a
    Lidar point (``index`` (H, W) int32, -1 where not): the torch code's
    :func:`lsn.classical.census_sgm.census_cost` with :func:`~lsn.classical.census_sgm.guide`
    added, one pixel of it."""
    n = out.shape[0]
    code, row = left[y, x], right[y]
    inside = min(n, x + 1)
    step16 = _I16(step)
    for d in range(inside):
        out[d] = _I16(_popcount(code ^ row[x - d])) * step16
    for d in range(inside, n):
        out[d] = unit
    k = index[y, x]
    if k >= 0:
        for d in range(n):
            out[d] = _I16(out[d] + extra[k, d])


@njit(cache=True)
def _step(prev: np.ndarray, least: int, cost: np.ndarray, p1: int, p2: int,
          out: np.ndarray) -> int:
    """One pixel of the SGM recurrence: ``prev`` (D,) int16 the path's previous ``L_r``
    (``least`` its minimum), ``cost`` (D,) int16 this pixel's ``C``; this pixel's ``L_r``
    is written to ``out`` (D,) int16 (D >= 2) and its minimum returned.

    In int16 as the torch code's ``_step`` (each sum cast back to int16: numba would widen
    it to 64 bits, and the loop runs on 32 lanes of int16 instead of 8 of int64)."""
    n = out.shape[0]
    least, p1 = _I16(least), _I16(p1)
    jump = _I16(least + p2)
    value = _I16(_I16(min(min(prev[0], jump), _I16(prev[1] + p1)) + cost[0]) - least)
    out[0] = value
    best = value
    for d in range(1, n - 1):
        value = _I16(_I16(min(min(prev[d], jump), _I16(min(prev[d - 1], prev[d + 1]) + p1))
                          + cost[d]) - least)
        out[d] = value
        best = min(best, value)
    value = _I16(_I16(min(min(prev[n - 1], jump), _I16(prev[n - 2] + p1)) + cost[n - 1])
                 - least)
    out[n - 1] = value
    return min(best, value)


@_Kernel
def _down_and_up(left: np.ndarray, right: np.ndarray, step: int, unit: int, index: np.ndarray,
                 extra: np.ndarray, total: np.ndarray, p1: int, p2: int, shift: int,
                 threads: int) -> None:
    """Add the ``L_r`` of the two paths along (1, ``shift``) and (-1, ``-shift``) (rows down
    and up the image; ``shift`` 0: vertical, +-1: diagonal) to ``total`` (H, W, D) int16, in
    place, each pixel's cost made where the path down reaches it (:func:`_pixel`, of the
    codes ``left``, ``right`` and the guidance ``index``, ``extra``) and kept for the path up.

    A path's lines are ``u``, its pixels ``(y, u + shift * y)`` in the image; blocks of
    :data:`LINES` neighbouring lines are stepped together, every ``threads``-th block on a
    thread (a block's pixels of one row are neighbours in memory). A line's buffers are zeros until
    it enters the image, read as the neighbour of a border pixel (where it starts:
    ``L_r = C``)."""
    h, w, n = total.shape
    first = -(h - 1) if shift > 0 else 0  # the lines that cross the image, first to last
    last = w - 1 + (h - 1 if shift < 0 else 0)
    blocks = (last - first + LINES) // LINES
    for chunk in prange(threads):  # a thread's blocks, with its buffers
        lines = np.empty((2, LINES, n), np.int16)  # [step parity, line, d]
        least = np.empty((2, LINES), np.int64)
        costs = np.empty((h, LINES, n), np.int16)  # the block's C, made down, read up
        for block in range(chunk, blocks, threads):
            start = first + block * LINES
            for r in range(2):  # down, then up
                lines[:] = 0
                least[:] = 0
                for k in range(h):
                    y = k if r == 0 else h - 1 - k
                    old, new = k % 2, 1 - k % 2
                    for j in range(LINES):
                        x = start + j + shift * y
                        if 0 <= x < w:
                            if r == 0:
                                _pixel(left, right, y, x, step, unit, index, extra, costs[y, j])
                            least[new, j] = _step(lines[old, j], least[old, j], costs[y, j],
                                                  p1, p2, lines[new, j])
                            for d in range(n):
                                total[y, x, d] += lines[new, j, d]


@njit(cache=True)
def _subpixel(best: int, index: int, low: np.float32, high: np.float32, n: int) -> np.float32:
    """The disparity, px, of a winner ``index`` of ``n`` whose cost is ``best`` and whose
    neighbours' are ``low`` and ``high`` (clamped at the ends): a parabola's offset within
    +-0.5 px; NaN at either end of the range or where nothing was matchable (``best`` =
    INT16_MAX)."""
    centre = np.float32(best)
    curve = low - np.float32(2) * centre + high
    offset = np.float32(0)
    if 0 < index < n - 1 and curve > 0:
        offset = min(max((low - high) / (np.float32(2) * curve), np.float32(-0.5)),
                     np.float32(0.5))
    if index == 0 or index == n - 1 or best == INT16_MAX:
        return np.float32(np.nan)
    return np.float32(index) + offset


@njit(cache=True)
def _pick(costs: np.ndarray, confident: bool) -> tuple[np.float32, np.float32]:
    """One pixel's winner of (D,) int16 aggregated costs (>= 0; INT16_MAX: not matchable),
    as :func:`lsn.classical.census_sgm.winner` computes it in float32: the disparity, px
    (the first minimum, :func:`_subpixel`) and, when ``confident``, the confidence ``1 - S_1
    / S_2`` in [0, 1] (else 0)."""
    n = costs.shape[0]
    key = costs[0] * _KEY  # the least of cost * 2^32 + disparity: the first minimum, in one
    for d in range(1, n):  # loop of vector instructions
        key = min(key, costs[d] * _KEY + d)
    best, index = key >> 32, key & (_KEY - 1)
    disparity = _subpixel(best, index, np.float32(costs[max(index - 1, 0)]),
                          np.float32(costs[min(index + 1, n - 1)]), n)
    if not confident:
        return disparity, np.float32(0)
    # S_2: the best cost more than 1 px from the winner, in one loop on int16 lanes (D < 2^15)
    second, below = _I16(INT16_MAX), _I16(index - 1)
    for d in range(n):
        near = _U16(_I16(d) - below) <= _U16(2)
        second = min(second, _I16(INT16_MAX) if near else costs[d])
    confidence = np.float32(0)
    if second > 0:
        confidence = min(max(np.float32(1) - np.float32(best) / np.float32(max(second, 1)),
                             np.float32(0)), np.float32(1))
    return disparity, confidence


@njit(cache=True)
def _right_cost(total: np.ndarray, y: int, x: int, d: int) -> np.float32:
    """The right view's aggregated cost at (y, x) for disparity ``d`` (clamped to the range):
    ``S(y, x + d, d)``, INT16_MAX past the image."""
    w, n = total.shape[1], total.shape[2]
    d = min(max(d, 0), n - 1)
    return np.float32(total[y, x + d, d] if x + d < w else INT16_MAX)


@_Kernel
def _rows(left: np.ndarray, right: np.ndarray, step: int, unit: int, index: np.ndarray,
          extra: np.ndarray, total: np.ndarray, p1: int, p2: int, disparity: np.ndarray,
          confidence: np.ndarray, both: bool, threads: int) -> None:
    """Add the horizontal paths' ``L_r`` to ``total`` (H, W, D) int16 in place (each
    pixel's cost made by :func:`_pixel` left to right and kept for the way back), every
    ``threads``-th row on a thread, and write the winners of ``S`` where it is complete, on
    the way back from right to left: column x's (the left view's, to ``disparity[0]``,
    ``confidence[0]``, (2, H, W) float32), and the right view's at x (``S(x + d, d)``,
    INT16_MAX past the image; to ``[1]``, its confidence only when ``both``, else 0).

    The right view's winner without its confidence (``both`` False, the left view's call)
    needs no gather of ``S(x + d, d)``: each complete column x offers its ``S(x, d)`` to the
    right view's pixels ``x - d`` (a contiguous run of their first-minimum keys), and the
    right view's pixel x is complete with column x."""
    h, w, n = total.shape
    for chunk in prange(threads):  # a thread's rows, with its buffers
        lines = np.empty((2, n), np.int16)
        view = np.empty(n, np.int16)
        keys = np.empty(w, np.int64)  # the right view's first-minimum keys (not both)
        costs = np.empty((w, n), np.int16)  # the row's C, made left to right, read back
        for y in range(chunk, h, threads):
            if not both:  # INT16_MAX past the image, first at d = w - x
                for x in range(w):
                    keys[x] = INT16_MAX * _KEY + (w - x) if w - x < n else 2 ** 62
            for r in range(2):  # left to right, then right to left
                lines[0] = 0  # before the border: L_r = C
                least = 0
                for i in range(w):
                    x = i if r == 0 else w - 1 - i
                    out = lines[1 - i % 2]
                    if r == 0:
                        _pixel(left, right, y, x, step, unit, index, extra, costs[x])
                    least = _step(lines[i % 2], least, costs[x], p1, p2, out)
                    for d in range(n):
                        total[y, x, d] += out[d]
                    if r == 1:
                        disparity[0, y, x], confidence[0, y, x] = _pick(total[y, x], True)
                        if both:
                            for d in range(min(n, w - x)):
                                view[d] = total[y, x + d, d]
                            view[w - x:] = INT16_MAX
                            disparity[1, y, x], confidence[1, y, x] = _pick(view, True)
                            continue
                        column = total[y, x]
                        for d in range(min(n, x + 1)):
                            keys[x - d] = min(keys[x - d], column[d] * _KEY + d)
                        best, at = keys[x] >> 32, keys[x] & (_KEY - 1)
                        disparity[1, y, x] = _subpixel(best, at, _right_cost(total, y, x, at - 1),
                                                       _right_cost(total, y, x, at + 1), n)
                        confidence[1, y, x] = 0


def match(left: np.ndarray, right: np.ndarray, count: int, unit: int,
          window: tuple[int, int], p1: int, p2: int, paths: int,
          hints: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None, both: bool = True
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The census SGM of two (H, W) float32 grey images over ``count`` disparities: the
    census cost (``unit`` int16 steps a unit of cost, ``window`` the census's (height,
    width) in px) plus the guidance ``hints`` (rows, cols (P,) int and their extra cost
    (P, count) int16, :func:`lsn.classical.census_sgm.guidance`; None: none), aggregated as
    ``S = sum_r L_r`` over ``paths`` (4 or 8) paths with the penalties ``p1``, ``p2`` (int16
    steps), and both views' winners (the right view's confidence only when ``both``: the
    left view's check needs its disparity alone). The cost is made where a path reaches a
    pixel, from the censuses' codes (8 bytes a pixel a view), never held as a volume: ``S``
    is the one (H, W, D) volume.

    Returns:
        ``S`` (H, W, count) int16, equal to :func:`lsn.classical.census_sgm.aggregate` of
        :func:`~lsn.classical.census_sgm.census_cost` with the guidance added;
        disparity (2, H, W) float32 px (left view, right view; NaN where not kept) and
        confidence (2, H, W) float32 in [0, 1], equal to
        :func:`lsn.classical.census_sgm.winner` of ``S`` and of its right view (the right
        view's 0 without ``both``).

    Raises:
        InputError: ``count`` not in [2, 2^15), ``paths`` not 4 or 8, or ``hints`` not
            (P,), (P,), (P, count) int16.
    """
    if not 2 <= count <= INT16_MAX:
        raise InputError(f"count: expected 2 <= count < 2^15 disparities, got {count!r}")
    if paths not in (4, 8):
        raise InputError(f"paths: expected 4 or 8, got {paths!r}")
    h, w = left.shape
    index = np.full((h, w), -1, np.int32)
    extra = np.zeros((0, count), np.int16)
    if hints is not None:
        rows, cols, extra = (np.asarray(x) for x in hints)
        if extra.dtype != np.int16 or extra.shape != (len(rows), count) or \
                len(cols) != len(rows):
            raise InputError(f"hints: expected rows, cols (P,) and an extra cost (P, {count}) "
                             f"int16, got shapes {rows.shape}, {cols.shape}, {extra.shape} "
                             f"({extra.dtype})")
        index[rows, cols] = np.arange(len(rows), dtype=np.int32)
        extra = np.ascontiguousarray(extra)
    codes = [census_codes(g, *window) for g in (left, right)]
    step = unit // census_bits(*window)
    total = np.zeros((h, w, count), np.int16)  # calloc's pages, zero already
    disparity = np.empty((2, h, w), np.float32)
    confidence = np.empty((2, h, w), np.float32)
    options = step, unit, index, extra, total, int(p1), int(p2)
    for shift in (0, 1, -1) if paths == 8 else (0,):
        _down_and_up(*codes, *options, shift, _threads())
    _rows(*codes, *options, disparity, confidence, both, _threads())
    return total, disparity, confidence
