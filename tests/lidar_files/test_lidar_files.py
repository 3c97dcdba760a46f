"""Lidar files robots record (lsn.lidar_files, issue 31): .pcd (ASCII, binary), .ply (ASCII,
binary of either byte order), .las, each written by its own library here and read back through
lsn.io.read_points; intensities scaled; empty cells dropped; a missing extra named."""

import sys

import numpy as np
import pytest

from lsn.io import read_points
from shared_data import require_module


@pytest.fixture
def scan():
    rng = np.random.default_rng(0)
    xyz = rng.uniform(-20, 20, (200, 3)).astype(np.float32)
    intensity = rng.uniform(0, 1, 200).astype(np.float32)
    return xyz, intensity


@pytest.mark.parametrize("encoding", ["ascii", "binary", "binary_compressed"])
def test_pcd_round_trip(tmp_path, scan, encoding):
    pypcd4 = require_module("pypcd4", "pcd")
    xyz, intensity = scan
    cloud = pypcd4.PointCloud.from_xyzi_points(np.column_stack([xyz, intensity]))
    cloud.save(tmp_path / "scan.pcd", encoding=pypcd4.Encoding(encoding))
    got = read_points(tmp_path / "scan.pcd")
    assert got.shape == (200, 4) and got.dtype == np.float32
    np.testing.assert_allclose(got[:, :3], xyz, atol=1e-4)
    np.testing.assert_allclose(got[:, 3], intensity, atol=1e-4)


@pytest.mark.parametrize("text, order", [(True, "="), (False, "<"), (False, ">")])
def test_ply_round_trip(tmp_path, scan, text, order):
    plyfile = require_module("plyfile", "ply")
    xyz, intensity = scan
    xyz = xyz.copy()
    xyz[5] = np.nan  # an organised cloud's empty cell: dropped
    vertex = np.empty(200, [("x", "f4"), ("y", "f4"), ("z", "f4"), ("intensity", "u1")])
    for i, axis in enumerate("xyz"):
        vertex[axis] = xyz[:, i]
    vertex["intensity"] = np.round(intensity * 255).astype(np.uint8)
    element = plyfile.PlyElement.describe(vertex, "vertex")
    plyfile.PlyData([element], text=text, byte_order=order).write(str(tmp_path / "scan.ply"))
    got = read_points(tmp_path / "scan.ply")
    keep = np.arange(200) != 5
    assert got.shape == (199, 4)
    np.testing.assert_allclose(got[:, :3], xyz[keep], atol=1e-4)
    np.testing.assert_allclose(got[:, 3], np.round(intensity[keep] * 255) / 255, atol=1e-6)


def test_las_round_trip(tmp_path, scan):
    laspy = require_module("laspy", "las")
    xyz, intensity = scan
    header = laspy.LasHeader(point_format=1, version="1.2")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.zeros(3)
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    las.intensity = np.round(intensity * 65535).astype(np.uint16)
    las.write(str(tmp_path / "scan.las"))
    got = read_points(tmp_path / "scan.las")
    np.testing.assert_allclose(got[:, :3], xyz, atol=1e-3)  # the file's 1 mm scale
    np.testing.assert_allclose(got[:, 3], intensity, atol=2e-5)


def test_las_utm_coordinates_keep_their_millimetres(tmp_path):
    """A georeferenced scan (UTM: x ~ 500 km, y ~ 5,400 km, where float32 steps by 0.5 m)
    read with an origin near it: subtracted in float64, so each 1 mm-scaled point survives
    to < 1 mm; without an origin the loss is warned of, with an origin to give."""
    laspy = require_module("laspy", "las")
    from lsn.errors import InputWarning
    from lsn.lidar_files import read_scan

    rng = np.random.default_rng(1)
    local = np.round(rng.uniform(-50, 50, (100, 3)), 3)          # 1 mm steps
    origin = np.array([500000.0, 5400000.0, 300.0])
    xyz = origin + local + [0.123, 0.456, 0.0]                    # x=500000.123, y=5400000.456
    header = laspy.LasHeader(point_format=1, version="1.2")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = origin
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    las.intensity = np.zeros(100, np.uint16)
    las.write(str(tmp_path / "utm.las"))
    got = read_scan(tmp_path / "utm.las", origin=origin)
    assert got.dtype == np.float32
    assert np.abs(got[:, :3].astype(np.float64) - (xyz - origin)).max() < 1e-3
    with pytest.warns(InputWarning, match=r"coordinates reach 54000\d\d m, where float32 steps "
                                          r"by 0.5 m: give an origin .* e.g. \(4999\d\d\.0, "):
        far = read_scan(tmp_path / "utm.las")
    assert np.abs(far[:, :3].astype(np.float64) - xyz).max() > 0.1  # what float32 loses
    with pytest.raises(ValueError, match=r"origin: expected 3 finite numbers \(x, y, z, m\), "
                                         r"got \(1, 2\)"):
        read_scan(tmp_path / "utm.las", origin=(1, 2))


def test_a_missing_library_names_its_extra(tmp_path, monkeypatch):
    (tmp_path / "scan.pcd").write_text("not read")
    monkeypatch.setitem(sys.modules, "pypcd4", None)  # import fails
    with pytest.raises(ValueError, match=r"needs pypcd4: pip install 'lsn\[pcd\]'"):
        read_points(tmp_path / "scan.pcd")


def test_a_ply_without_coordinates_is_named(tmp_path):
    plyfile = require_module("plyfile", "ply")
    vertex = np.zeros(3, [("a", "f4"), ("b", "f4")])
    plyfile.PlyData([plyfile.PlyElement.describe(vertex, "vertex")]).write(
        str(tmp_path / "bad.ply"))
    with pytest.raises(ValueError, match=r"has no x, y, z vertex properties \(it has \['a', 'b'\]"):
        read_points(tmp_path / "bad.ply")
