"""``.pcd`` (the Point Cloud Library's format: ASCII, binary, binary_compressed) through pypcd4."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lsn.errors import InputError
from lsn.lidar_files import assemble, intensity_field, need


def read_pcd(path: Path, origin=None) -> np.ndarray:
    """(N, 3|4) float32 of a PCD file's x, y, z less ``origin`` ((3,) m or None) (and
    intensity)."""
    pypcd4 = need("pypcd4", "pcd", path)
    try:
        cloud = pypcd4.PointCloud.from_path(path)
    except Exception as error:
        raise InputError(f"lidar: cannot read {str(path)!r} as a PCD file ({error})") from None
    fields = list(cloud.fields)
    if not {"x", "y", "z"} <= set(fields):
        raise InputError(f"lidar: {str(path)!r} has no x, y, z fields (it has {fields})")
    intensity = intensity_field(fields)
    xyz = cloud.numpy(("x", "y", "z"))
    return assemble(path, xyz, None if intensity is None else cloud.numpy((intensity,))[:, 0],
                    origin)
