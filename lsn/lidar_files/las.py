"""``.las`` / ``.laz`` (ASPRS LAS, as airborne and mobile mappers write it) through laspy."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lsn.errors import InputError
from lsn.lidar_files import assemble, need


def read_las(path: Path, origin=None) -> np.ndarray:
    """(N, 4) float32 of a LAS file's x, y, z (its integers times the scale plus the offset,
    float64) less ``origin`` ((3,) m, in float64: :func:`lsn.lidar_files.assemble`), and its
    16-bit intensity / 65535."""
    laspy = need("laspy", "las", path)
    try:
        las = laspy.read(str(path))
    except Exception as error:
        hint = " (.laz needs a backend: pip install 'laspy[lazrs]')" if (
            path.suffix.lower() == ".laz") else ""
        raise InputError(f"lidar: cannot read {str(path)!r} as a LAS file ({error}){hint}"
                         ) from None
    xyz = np.column_stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)])
    return assemble(path, xyz, np.asarray(las.intensity, np.uint16), origin)
