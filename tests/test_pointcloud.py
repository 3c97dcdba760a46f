"""lsn.pointcloud: back-projection into the left camera, its inverse, PLY files."""

import numpy as np
import pytest
import torch

from lsn.errors import InputError, InputTypeError
from lsn.pointcloud import (camera_points_to_disparity, disparity_to_camera_points, read_ply,
                            write_ply)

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
    good = tmp_path / "good.ply"
    write_ply(good, **cloud(10))
    data = good.read_bytes()
    (tmp_path / "cut.ply").write_bytes(data[:-7])
    with pytest.raises(InputError, match="truncated PLY file: expected 190 bytes"):
        read_ply(tmp_path / "cut.ply")
    (tmp_path / "header.ply").write_bytes(data[:60])
    with pytest.raises(InputError, match="without 'end_header'"):
        read_ply(tmp_path / "header.ply")
    (tmp_path / "ascii.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
        "property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
        "end_header\n1 2 3 4 5 6\n")
    with pytest.raises(InputError, match="ASCII PLY"):
        read_ply(tmp_path / "ascii.ply")
    (tmp_path / "big.ply").write_bytes(data.replace(b"binary_little_endian", b"binary_big_endian"))
    with pytest.raises(InputError, match="binary_big_endian"):
        read_ply(tmp_path / "big.ply")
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
    with pytest.raises(InputError, match="first element to be 'vertex'"):
        read_ply(tmp_path / "mesh.ply")
    (tmp_path / "image.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(30))
    with pytest.raises(InputError, match="not a PLY file"):
        read_ply(tmp_path / "image.png")
    with pytest.raises(FileNotFoundError, match="none.ply"):
        read_ply(tmp_path / "none.ply")


def test_read_ply_ignores_extra_properties_and_elements(tmp_path):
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
    points = disparity_to_camera_points(d, f, b, cx, cy, doffs)
    assert points.dtype == np.float64 and points.shape == (len(expected), 3)
    np.testing.assert_allclose(points, expected, rtol=1e-14, atol=1e-14)
    # a mask keeps the same points in the same (row-major) order; tensors are accepted
    mask = np.zeros(d.shape, bool)
    mask[2:] = True
    kept = disparity_to_camera_points(torch.from_numpy(d)[None, None], f, b, cx, cy, doffs,
                                      mask=mask)
    np.testing.assert_allclose(kept, points[np.nonzero(d > 0)[0] >= 2], rtol=1e-14)


@pytest.mark.parametrize("doffs", [0.0, 32.778])
def test_projecting_back_gives_the_disparity(doffs):
    d = tiny_map(1)
    d[d < 0] = 0
    size = d.shape
    points = disparity_to_camera_points(d, **CAMERA, doffs=doffs)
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
    with pytest.raises(InputError, match=r"points: expected shape \(N, 3\)"):
        camera_points_to_disparity(np.zeros((4, 4)), 1.0, 1.0, 0, 0, (2, 2))
    with pytest.raises(InputError, match="size"):
        camera_points_to_disparity(np.zeros((4, 3)), 1.0, 1.0, 0, 0, (0, 2))
    with pytest.raises(InputTypeError, match="cx: expected a number"):
        camera_points_to_disparity(np.zeros((4, 3)), 1.0, 1.0, "a", 0, (2, 2))
