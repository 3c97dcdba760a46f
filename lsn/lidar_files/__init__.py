"""Lidar scans in the files robots record them in: ``.pcd``, ``.ply``, ``.las`` / ``.laz``
(issue 31), beside lsn's own ``.bin`` (KITTI's Velodyne) and ``.npy`` (:func:`lsn.io.read_points`
reads them all).

Each reader returns float32 ``(N, 4)`` (x, y, z metres in the Lidar's frame, and the return's
intensity scaled to [0, 1] where the file has one) or ``(N, 3)``; points with a non-finite
coordinate (an organised cloud's empty cells) are dropped. Each format's library is an optional
extra, named in the error where it is missing: ``pip install 'lsn[pcd]'`` (pypcd4),
``'lsn[ply]'`` (plyfile), ``'lsn[las]'`` (laspy; ``.laz`` also needs laspy's ``lazrs``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from lsn.errors import InputError

PathLike = str | os.PathLike

INTENSITY_FIELDS = ("intensity", "reflectance", "scalar_intensity", "remission", "i")
"""Field names read as the return's intensity, first found first."""


def need(module: str, extra: str, path: Path):
    """``import module``, or an error naming the extra that installs it."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise InputError(f"lidar: reading {path.suffix} files ({str(path)!r}) needs {module}: "
                         f"pip install 'lsn[{extra}]'") from None


def assemble(where: str | Path, xyz: np.ndarray, intensity: np.ndarray | None) -> np.ndarray:
    """(N, 3|4) float32 of the finite points, the intensity scaled by its type's range
    (``where``, a file or a topic, names the source in the error for none)."""
    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    if xyz.shape[0] == 0:
        raise InputError(f"lidar: {str(where)!r} holds no points")
    keep = np.isfinite(xyz).all(axis=1)
    if intensity is None:
        return np.ascontiguousarray(xyz[keep], np.float32)
    values = np.asarray(intensity).ravel()
    if np.issubdtype(values.dtype, np.integer):
        values = values.astype(np.float64) / np.iinfo(values.dtype).max
    values = np.nan_to_num(values.astype(np.float64), nan=0.0)
    return np.ascontiguousarray(np.column_stack([xyz[keep], values[keep]]), np.float32)


def intensity_field(names) -> str | None:
    """The first of :data:`INTENSITY_FIELDS` among ``names`` (case-insensitive), or None."""
    lower = {name.lower(): name for name in names}
    return next((lower[f] for f in INTENSITY_FIELDS if f in lower), None)


def read_scan(path: PathLike) -> np.ndarray:
    """A ``.pcd``, ``.ply``, ``.las`` or ``.laz`` scan (see the module)."""
    from lsn.lidar_files import las, pcd, ply

    path = Path(path)
    readers = {".pcd": pcd.read_pcd, ".ply": ply.read_ply_points, ".las": las.read_las,
               ".laz": las.read_las}
    reader = readers.get(path.suffix.lower())
    if reader is None:
        raise InputError(f"lidar: expected a {', '.join(SUFFIXES)} file, got {str(path)!r}")
    return reader(path)


SUFFIXES = (".pcd", ".ply", ".las", ".laz")
"""The suffixes :func:`read_scan` reads."""
