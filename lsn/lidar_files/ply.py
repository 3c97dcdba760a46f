"""``.ply`` scans (ASCII or binary, either byte order) through plyfile."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lsn.errors import InputError
from lsn.lidar_files import assemble, intensity_field, need


def read_ply_points(path: Path) -> np.ndarray:
    """(N, 3|4) float32 of a PLY file's ``vertex`` x, y, z (and intensity)."""
    plyfile = need("plyfile", "ply", path)
    try:
        data = plyfile.PlyData.read(str(path))
        vertex = data["vertex"].data
    except Exception as error:
        raise InputError(f"lidar: cannot read {str(path)!r} as a PLY point cloud with a vertex "
                         f"element ({error})") from None
    names = vertex.dtype.names or ()
    if not {"x", "y", "z"} <= set(names):
        raise InputError(f"lidar: {str(path)!r} has no x, y, z vertex properties (it has "
                         f"{list(names)})")
    intensity = intensity_field(names)
    xyz = np.column_stack([vertex[a] for a in "xyz"])
    return assemble(path, xyz, None if intensity is None else vertex[intensity])
