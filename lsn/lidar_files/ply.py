"""``.ply`` files (ASCII or binary, either byte order) through plyfile: lsn's one PLY parser,
for the scans here and for :func:`lsn.pointcloud.read_ply`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lsn.errors import InputError
from lsn.lidar_files import assemble, intensity_field, need


def read_vertices(path: Path) -> np.ndarray:
    """A PLY file's ``vertex`` element as a structured array (N,), one field a property, in
    the machine's byte order; other elements (faces) are not returned."""
    plyfile = need("plyfile", "ply", path)
    try:
        vertex = plyfile.PlyData.read(str(path))["vertex"].data
    except Exception as error:  # plyfile's errors for a damaged file; KeyError: no vertex
        raise InputError(f"{str(path)!r}: cannot read it as a PLY file with a vertex element "
                         f"({type(error).__name__}: {error})") from None
    return vertex.astype(vertex.dtype.newbyteorder("="))


def read_ply_points(path: Path, origin=None) -> np.ndarray:
    """(N, 3|4) float32 of a PLY file's ``vertex`` x, y, z less ``origin`` ((3,) m or None)
    (and intensity)."""
    vertex = read_vertices(path)
    names = vertex.dtype.names or ()
    if not {"x", "y", "z"} <= set(names):
        raise InputError(f"lidar: {str(path)!r} has no x, y, z vertex properties (it has "
                         f"{list(names)})")
    intensity = intensity_field(names)
    xyz = np.column_stack([vertex[a] for a in "xyz"])
    return assemble(path, xyz, None if intensity is None else vertex[intensity], origin)
