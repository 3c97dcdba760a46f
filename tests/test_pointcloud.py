"""lsn.pointcloud: back-projection into the left camera, its inverse, PLY files."""

import numpy as np
import pytest
import torch

from lsn.errors import InputError, InputTypeError
from lsn.metrics import MAX_DEPTH
from lsn.pointcloud import (camera_points_to_disparity, disparity_to_camera_points, read_ply,
                            write_ply)
from shared_data import require_module

CAMERA = {"focal": 721.5377, "baseline": 0.5327, "cx": 609.5593, "cy": 172.854}


def cloud(n=50, seed=0, confidence=True):
    rng = np.random.default_rng(seed)
    out = {"points": (rng.standard_normal((n, 3)) * [5, 2, 20]).astype(np.float32),
           "colors": rng.integers(0, 256, (n, 3), dtype=np.uint8)}
    if confidence:
        out["confidence"] = rng.random(n).astype(np.float32)
    return out


# -- PLY --------------------------------------------------------------------------------------
@pytest.mark.parametrize("confidence", [True, False])
def test_write_read_round_trip_is_exact(tmp_path, confidence):
    require_module("plyfile", "ply")  # the reader; the writer needs no extra
    data = cloud(confidence=confidence)
    write_ply(tmp_path / "a.ply", **data)
    back = read_ply(tmp_path / "a.ply")
    assert sorted(back) == sorted(data)
    for key, value in data.items():
        assert back[key].dtype == value.dtype and back[key].shape == value.shape, key
        assert np.array_equal(back[key], value), key
    header = (tmp_path / "a.ply").read_bytes().split(b"end_header\n")[0].decode()
    assert "format binary_little_endian 1.0" in header
    assert "property uchar red" in header and "property float x" in header
    assert ("property float confidence" in header) == confidence
    size = 15 + 4 * confidence
    assert (tmp_path / "a.ply").stat().st_size == len(header) + len("end_header\n") + 50 * size
    # no temporary file left beside it
    assert [p.name for p in tmp_path.iterdir()] == ["a.ply"]


def test_write_ply_converts_inputs(tmp_path):
    require_module("plyfile", "ply")
    points = torch.tensor([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], dtype=torch.float64)
    write_ply(tmp_path / "b.ply", points, np.array([[0.0, 0.5, 1.0], [1.0, 1.0, 1.0]]))
    back = read_ply(tmp_path / "b.ply")
    assert back["points"].dtype == np.float32
    assert back["points"].tolist() == points.tolist()
    assert back["colors"].tolist() == [[0, 128, 255], [255, 255, 255]]
    assert "confidence" not in back
    write_ply(tmp_path / "empty.ply", np.zeros((0, 3)), np.zeros((0, 3), np.uint8))
    assert read_ply(tmp_path / "empty.ply")["points"].shape == (0, 3)


def test_write_ply_bad_input_names_the_argument(tmp_path):
    path = tmp_path / "x.ply"
    data = cloud(4)
    with pytest.raises(InputError, match="points: expected shape"):
        write_ply(path, data["points"][:, :2], data["colors"])
    with pytest.raises(InputError, match=r"colors: expected shape \(4, 3\)"):
        write_ply(path, data["points"], data["colors"][:3])
    with pytest.raises(InputError, match=r"confidence: expected shape \(4,\)"):
        write_ply(path, data["points"], data["colors"], data["confidence"][:, None])
    with pytest.raises(InputError, match="points: expected finite"):
        write_ply(path, np.full((4, 3), np.nan), data["colors"])
    with pytest.raises(InputError, match="colors: expected integers in 0..255"):
        write_ply(path, data["points"], np.full((4, 3), 300))
    with pytest.raises(InputTypeError, match="points"):
        write_ply(path, "points", data["colors"])
    assert not path.exists()


def test_read_ply_refuses_what_it_cannot_read(tmp_path):
    require_module("plyfile", "ply")
    good = tmp_path / "good.ply"
    write_ply(good, **cloud(10))
    data = good.read_bytes()
    (tmp_path / "cut.ply").write_bytes(data[:-7])
    with pytest.raises(InputError, match=r"cut.ply': cannot read it as a PLY file with a "
                                         r"vertex element \(PlyElementParseError: .*end-of-file"):
        read_ply(tmp_path / "cut.ply")
    (tmp_path / "header.ply").write_bytes(data[:60])
    with pytest.raises(InputError, match=r"header.ply': cannot read .*PlyHeaderParseError"):
        read_ply(tmp_path / "header.ply")
    (tmp_path / "noblue.ply").write_bytes(data.replace(b"property uchar blue\n",
                                                       b"property uchar alpha\n"))
    with pytest.raises(InputError, match=r"lacks the properties \['blue'\]"):
        read_ply(tmp_path / "noblue.ply")
    (tmp_path / "int.ply").write_bytes(data.replace(b"property float x", b"property int x"))
    with pytest.raises(InputError, match="'x' is int32; expected float"):
        read_ply(tmp_path / "int.ply")
    (tmp_path / "mesh.ply").write_bytes(
        b"ply\nformat binary_little_endian 1.0\nelement face 0\n"
        b"property list uchar int vertex_indices\nend_header\n")
    with pytest.raises(InputError, match=r"mesh.ply': cannot read it as a PLY file with a "
                                         r"vertex element \(KeyError"):
        read_ply(tmp_path / "mesh.ply")
    (tmp_path / "image.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(30))
    with pytest.raises(InputError, match="image.png': cannot read it as a PLY file"):
        read_ply(tmp_path / "image.png")
    with pytest.raises(FileNotFoundError, match="none.ply"):
        read_ply(tmp_path / "none.ply")


@pytest.mark.parametrize("text, order", [(True, "="), (False, ">")])
def test_read_ply_reads_ascii_and_big_endian_files(tmp_path, text, order):
    """One PLY parser for lsn (plyfile): what another tool writes as ASCII or big-endian,
    which lsn's own parser refused, is read, in the machine's byte order."""
    plyfile = require_module("plyfile", "ply")
    data = cloud(7)
    rows = np.empty(7, [("x", "f4"), ("y", "f4"), ("z", "f4"), ("red", "u1"),
                        ("green", "u1"), ("blue", "u1"), ("confidence", "f4")])
    for i, axis in enumerate("xyz"):
        rows[axis] = data["points"][:, i]
    for i, channel in enumerate(("red", "green", "blue")):
        rows[channel] = data["colors"][:, i]
    rows["confidence"] = data["confidence"]
    plyfile.PlyData([plyfile.PlyElement.describe(rows, "vertex")], text=text,
                    byte_order=order).write(str(tmp_path / "other.ply"))
    back = read_ply(tmp_path / "other.ply")
    for key, value in data.items():
        assert back[key].dtype == value.dtype and back[key].dtype.isnative, key
        np.testing.assert_array_equal(back[key], value)


def test_read_ply_ignores_extra_properties_and_elements(tmp_path):
    require_module("plyfile", "ply")
    rows = np.array([(1.0, 2.0, 3.0, 7.0, 10, 20, 30)],
                    dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("nx", "<f4"),
                           ("red", "u1"), ("green", "u1"), ("blue", "u1")])
    header = (b"ply\r\nformat binary_little_endian 1.0\r\ncomment other writer\r\n"
              b"element vertex 1\r\nproperty double x\r\nproperty double y\r\n"
              b"property double z\r\nproperty float nx\r\nproperty uchar red\r\n"
              b"property uchar green\r\nproperty uchar blue\r\nelement face 0\r\n"
              b"property list uchar int vertex_indices\r\nend_header\r\n")
    (tmp_path / "other.ply").write_bytes(header + rows.tobytes())
    back = read_ply(tmp_path / "other.ply")
    assert back["points"].dtype == np.float64 and back["points"].tolist() == [[1, 2, 3]]
    assert back["colors"].tolist() == [[10, 20, 30]]


# -- geometry ---------------------------------------------------------------------------------
def tiny_map(seed=0, doffs=0.0):
    rng = np.random.default_rng(seed)
    d = rng.uniform(1.0, 90.0, (5, 7))
    d[rng.random(d.shape) < 0.3] = 0.0
    d[0, 0] = -3.0          # no value
    return d


@pytest.mark.parametrize("doffs", [0.0, 32.778])
def test_back_projection_matches_a_per_pixel_loop(doffs):
    d = tiny_map()
    f, b, cx, cy = 700.0, 0.2, 3.2, 1.7
    expected = []
    for v in range(d.shape[0]):
        for u in range(d.shape[1]):
            if d[v, u] > 0:
                z = f * b / (d[v, u] + doffs)
                expected.append([(u - cx) * z / f, (v - cy) * z / f, z])
    points = disparity_to_camera_points(d, f, b, cx, cy, doffs, max_depth=None)
    assert points.dtype == np.float64 and points.shape == (len(expected), 3)
    np.testing.assert_allclose(points, expected, rtol=1e-14, atol=1e-14)
    # a mask keeps the same points in the same (row-major) order; tensors are accepted
    mask = np.zeros(d.shape, bool)
    mask[2:] = True
    kept = disparity_to_camera_points(torch.from_numpy(d)[None, None], f, b, cx, cy, doffs,
                                      mask=mask, max_depth=None)
    np.testing.assert_allclose(kept, points[np.nonzero(d > 0)[0] >= 2], rtol=1e-14)
    # max_depth leaves out the farther points, and only those
    limit = float(np.median(points[:, 2]))
    near = disparity_to_camera_points(d, f, b, cx, cy, doffs, max_depth=limit)
    np.testing.assert_array_equal(near, points[points[:, 2] <= limit])
    assert 0 < len(near) < len(points)


@pytest.mark.parametrize("doffs", [0.0, 32.778])
def test_projecting_back_gives_the_disparity(doffs):
    d = tiny_map(1)
    d[d < 0] = 0
    size = d.shape
    points = disparity_to_camera_points(d, **CAMERA, doffs=doffs, max_depth=None)
    back = camera_points_to_disparity(points, **CAMERA, size=size, doffs=doffs)
    assert back.shape == size and back.dtype == np.float64
    assert np.array_equal(back > 0, d > 0)
    np.testing.assert_allclose(back, d, rtol=1e-12, atol=1e-12)
    # from float32 points (what a PLY holds): within float32 rounding
    back32 = camera_points_to_disparity(points.astype(np.float32), **CAMERA, size=size,
                                        doffs=doffs)
    np.testing.assert_allclose(back32, d, rtol=1e-6)


def test_projection_keeps_the_nearest_point_and_drops_the_rest():
    f, b = 100.0, 0.5
    points = np.array([[0.0, 0.0, 10.0],     # pixel (0, 0), D = 5
                       [0.0, 0.0, 5.0],      # the same pixel, nearer: D = 10 wins
                       [0.0, 0.0, -5.0],     # behind the camera
                       [1.0, 0.0, 1.0],      # u = 100: outside
                       [np.nan, 0.0, 1.0]])
    d = camera_points_to_disparity(points, f, b, 0.0, 0.0, (2, 3))
    assert d.tolist() == [[10.0, 0.0, 0.0], [0.0, 0.0, 0.0]]


def test_geometry_errors_name_the_argument():
    d = tiny_map()
    with pytest.raises(InputError, match="disparity: expected a map"):
        disparity_to_camera_points(np.zeros((2, 3, 4)), 1.0, 1.0, 0, 0)
    with pytest.raises(InputError, match="focal: expected a positive"):
        disparity_to_camera_points(d, 0.0, 1.0, 0, 0)
    with pytest.raises(InputError, match="baseline"):
        disparity_to_camera_points(d, 1.0, -1.0, 0, 0)
    with pytest.raises(InputError, match="mask: expected the disparity's shape"):
        disparity_to_camera_points(d, 1.0, 1.0, 0, 0, mask=np.ones((2, 2), bool))
    with pytest.raises(InputTypeError, match="mask: expected bool"):
        disparity_to_camera_points(d, 1.0, 1.0, 0, 0, mask=np.ones(d.shape))
    with pytest.raises(InputError, match="max_depth: expected a positive number, got 0"):
        disparity_to_camera_points(d, 1.0, 1.0, 0, 0, max_depth=0)
    with pytest.raises(InputError, match=r"points: expected shape \(N, 3\)"):
        camera_points_to_disparity(np.zeros((4, 4)), 1.0, 1.0, 0, 0, (2, 2))
    with pytest.raises(InputError, match="size"):
        camera_points_to_disparity(np.zeros((4, 3)), 1.0, 1.0, 0, 0, (0, 2))
    with pytest.raises(InputTypeError, match="cx: expected a number"):
        camera_points_to_disparity(np.zeros((4, 3)), 1.0, 1.0, "a", 0, (2, 2))


def test_one_max_depth_for_the_library_and_lsn_infer():
    """The sky (D = 0.605 px on KITTI: 635 m) is left out by disparity_to_camera_points as
    by ``lsn infer --pointcloud``: one default, lsn.metrics.MAX_DEPTH (80 m)."""
    import argparse

    from lsn.commands import infer
    from lsn.commands.outputs import CloudOptions

    f, b = CAMERA["focal"], CAMERA["baseline"]
    d = np.array([[0.605, f * b / MAX_DEPTH, 10.0]])            # 635 m, 80 m exactly, 38 m
    points, keep = disparity_to_camera_points(d, **CAMERA, return_mask=True)
    assert keep.tolist() == [[False, True, True]]
    np.testing.assert_allclose(points[:, 2], [MAX_DEPTH, f * b / 10.0])
    sky = disparity_to_camera_points(d, **CAMERA, max_depth=None)[0, 2]
    assert 634 < sky < 636
    parser = argparse.ArgumentParser()
    infer.add_arguments(parser)
    assert parser.parse_args([]).max_depth == MAX_DEPTH == CloudOptions(None, (0, 0)).max_depth


def test_depths_beyond_a_kitti_png_are_counted_and_said(tmp_path, capsys):
    """A depth beyond 255.996 m (a KITTI depth PNG's most, m x 256 in 16 bits) is written as
    0: write_outputs counts the pixels and lsn infer's last lines say how many."""
    from lsn.commands.infer import _summary
    from lsn.commands.outputs import write_outputs
    from lsn.io import PNG_MAX, read_depth_png

    focal, baseline = 100.0, 0.5                                 # f B = 50: D < 0.195 px
    d = np.full((4, 6), 10.0, np.float32)
    d[0, :3] = 0.1                                               # 500 m
    d[1, 0] = 0.19                                               # 263 m
    d[2, 0] = 0.0                                                # no value: not counted
    written = write_outputs(tmp_path, "a", d, (focal, baseline, 0.0))
    assert written.too_deep == 4
    depth = read_depth_png(written.paths["depth"])
    assert (depth[0, :3] == 0).all() and depth[1, 0] == 0 and depth[1, 1] == 5.0
    assert PNG_MAX < focal * baseline / 0.19
    capsys.readouterr()
    assert _summary([], 3, [4, 0, 2]) == 0
    err = capsys.readouterr().err
    assert "warning: 6 pixels in 2 of 3 frames had a depth beyond 255.996 m" in err
    assert "written as 0 (no value) in depth/" in err
    assert _summary([], 1, [0]) == 0 and capsys.readouterr().err == ""
