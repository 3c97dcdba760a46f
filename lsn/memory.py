"""Freed memory kept for reuse: the C allocator's setting for a process that fuses frame
after frame (issue 39).

torch's CPU tensors come from the C library's ``malloc``. glibc serves a large block (above
a threshold that grows to at most 32 MB) with a fresh ``mmap`` and gives it back to the
system when it is freed, and trims the heap's free top above twice that threshold. A frame
of :func:`lsn.fuse` makes and frees dozens of such blocks (the hourglass's 46 MB volumes at
384 x 1248, the soft-argmin's 92 MB interpolated scores, the matcher's aggregate), so every
frame touches their pages afresh: each first touch is a page fault and the system zeroes
the page. On the 2-core machine of ``docs/performance.md`` that is about a fifth of a KITTI
frame's time (``benchmarks/bench_fuse.py`` times it both ways).

:func:`keep_freed_memory` raises both thresholds (:data:`MMAP_THRESHOLD`,
:data:`TRIM_THRESHOLD`), so that freed blocks stay in the process and the next frame reuses
them, at the cost of a higher resident set (the largest frame's, kept, plus
fragmentation). The ``lsn`` command applies it; a program that calls :func:`lsn.fuse`
frame after frame may call it once. It is a process-wide setting of the C library, so lsn
never applies it on import.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

MMAP_THRESHOLD = 256 << 20
"""bytes: blocks up to this size come from the heap (glibc's default grows to 32 MB)."""

TRIM_THRESHOLD = 512 << 20
"""bytes: the heap's free top is given back to the system above this (glibc's default:
twice the mmap threshold)."""

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's <malloc.h>

USER_SETTINGS = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "GLIBC_TUNABLES")
"""Environment variables by which a user sets glibc's malloc: where one is set, it stands."""


def keep_freed_memory() -> bool:
    """Keep freed blocks up to :data:`MMAP_THRESHOLD` in the process for reuse (see the
    module); True where the setting was made: the C library is glibc's and none of
    :data:`USER_SETTINGS` is set (then the user's settings stand and this returns False).
    Calling it again changes nothing more.

    Example:
        >>> keep_freed_memory() in (True, False)
        True
    """
    if any(os.environ.get(name) for name in USER_SETTINGS):
        return False
    try:
        mallopt = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").mallopt
    except (OSError, AttributeError):  # not glibc (macOS, Windows, musl without it)
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
        mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
