"""Lidar scans in the files robots record them in: ``.pcd``, ``.ply``, ``.las`` / ``.laz``
(issue 31), beside lsn's own ``.bin`` (KITTI's Velodyne) and ``.npy`` (:func:`lsn.io.read_points`
reads them all).

Each reader returns float32 ``(N, 4)`` (x, y, z metres in the Lidar's frame, and the return's
intensity scaled to [0, 1] where the file has one) or ``(N, 3)``; points with a non-finite
coordinate (an organised cloud's empty cells) are dropped. Coordinates are read in float64 and
``origin`` (x, y, z m, default none) is subtracted before the cast to float32: georeferenced
scans (UTM: x ~ 500 km, y ~ 5,400 km, where float32 steps by 0.5 m) keep their millimetres
relative to an origin near them; without one, coordinates that float32 keeps to worse than
1 mm are warned of. Each format's library is an optional
extra, named in the error where it is missing: ``pip install 'lsn[pcd]'`` (pypcd4),
``'lsn[ply]'`` (plyfile), ``'lsn[las]'`` (laspy; ``.laz`` also needs laspy's ``lazrs``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from lsn.errors import InputError, warn_input

PathLike = str | os.PathLike

INTENSITY_FIELDS = ("intensity", "reflectance", "scalar_intensity", "remission", "i")
"""Field names read as the return's intensity, first found first."""

FLOAT32_MM = 2.0 ** 15
"""m: below it float32 rounds a coordinate by less than 1 mm (half its step, 2**(e - 24) m
for 2**e <= |x| < 2**(e + 1): 2 mm from 2**15 m on, 0.25 m at a UTM northing of 5,400 km)."""


def need(module: str, extra: str, path: Path):
    """``import module``, or an error naming the extra that installs it."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise InputError(f"reading {path.suffix} files ({str(path)!r}) needs {module}: "
                         f"pip install 'lsn[{extra}]'") from None


def _origin(origin) -> np.ndarray | None:
    """``origin`` as float64 (3,), m (None stays None); an error naming it otherwise."""
    if origin is None:
        return None
    try:
        value = np.asarray(origin, np.float64)
    except (TypeError, ValueError):
        value = np.full(0, np.nan)
    if value.shape != (3,) or not np.isfinite(value).all():
        raise InputError(f"origin: expected 3 finite numbers (x, y, z, m), got {origin!r}")
    return value


def assemble(where: str | Path, xyz: np.ndarray, intensity: np.ndarray | None,
             origin=None) -> np.ndarray:
    """(N, 3|4) float32 of the finite points less ``origin`` ((3,) m, subtracted in float64;
    None: none), the intensity scaled by its type's range (``where``, a file or a topic, names
    the source in errors and in the warning for coordinates float32 cannot keep to 1 mm)."""
    origin = _origin(origin)
    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    if xyz.shape[0] == 0:
        raise InputError(f"lidar: {str(where)!r} holds no points")
    keep = np.isfinite(xyz).all(axis=1)
    if origin is not None:
        xyz = xyz - origin
    elif keep.any() and np.abs(xyz[keep]).max() >= FLOAT32_MM:
        far = float(np.abs(xyz[keep]).max())
        warn_input(f"lidar: {str(where)!r}: coordinates reach {far:.0f} m, where float32 steps "
                   f"by {float(np.spacing(np.float32(far))):g} m: give an origin near the "
                   f"points (lsn.lidar_files.read_scan(path, origin=(x, y, z)), m, "
                   f"subtracted in float64), e.g. "
                   f"{tuple(float(v) for v in np.floor(xyz[keep].min(axis=0)))}")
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


def read_scan(path: PathLike, origin=None) -> np.ndarray:
    """A ``.pcd``, ``.ply``, ``.las`` or ``.laz`` scan as float32 (N, 3|4), less ``origin``
    ((3,) x, y, z m, subtracted in float64 before the cast; None: the file's coordinates)
    (see the module)."""
    from lsn.lidar_files import las, pcd, ply

    path = Path(path)
    readers = {".pcd": pcd.read_pcd, ".ply": ply.read_ply_points, ".las": las.read_las,
               ".laz": las.read_las}
    reader = readers.get(path.suffix.lower())
    if reader is None:
        raise InputError(f"lidar: expected a {', '.join(SUFFIXES)} file, got {str(path)!r}")
    return reader(path, origin)


SUFFIXES = (".pcd", ".ply", ".las", ".laz")
"""The suffixes :func:`read_scan` reads."""
