import os

import numpy as np
import pytest
import torch
from PIL import Image

from lsn.io import (read_depth_png, read_disparity_png, read_image, read_pfm, read_points,
                    read_raw_image, write_depth_png, write_disparity_png, write_image, write_pfm,
                    write_points)
from shared_data import DATA, needs_shared_data

needs_data = needs_shared_data()


def sparse(shape=(12, 20), seed=0, high=200.0):
    rng = np.random.default_rng(seed)
    return (rng.uniform(0, high, shape) * (rng.uniform(size=shape) < 0.5)).astype(np.float32)


# -- disparity and depth PNGs ----------------------------------------------------------------------
def test_disparity_png_round_trip(tmp_path):
    disparity = sparse()
    disparity[0, 0] = 1e-4  # positive but below 1/512: must stay valid
    write_disparity_png(tmp_path / "d.png", disparity)
    raw = np.asarray(Image.open(tmp_path / "d.png"))
    assert raw.dtype == np.uint16 and raw.shape == disparity.shape
    np.testing.assert_array_equal(raw, np.maximum(np.round(disparity * 256), disparity > 0))
    again = read_disparity_png(tmp_path / "d.png")
    assert again.dtype == np.float32
    np.testing.assert_array_equal(again > 0, disparity > 0)
    np.testing.assert_allclose(again[1:], disparity[1:], atol=0.5 / 256)


def test_disparity_png_accepts_tensors(tmp_path):
    disparity = torch.from_numpy(sparse())[None, None]
    write_disparity_png(tmp_path / "t.png", disparity)
    np.testing.assert_allclose(read_disparity_png(tmp_path / "t.png"), disparity[0, 0].numpy(),
                               atol=0.5 / 256)


def test_disparity_png_rejects_what_it_cannot_hold(tmp_path):
    with pytest.raises(ValueError, match=r"holds 0 to 255.996 px, got \[-2, -1\]"):
        write_disparity_png(tmp_path / "d.png", np.eye(3) - 2)
    with pytest.raises(ValueError, match=r"got \[0, 300\]"):
        write_disparity_png(tmp_path / "d.png", np.eye(3) * 300)
    with pytest.raises(ValueError, match="disparity: expected finite values"):
        write_disparity_png(tmp_path / "d.png", np.full((2, 2), np.nan))
    with pytest.raises(ValueError, match=r"disparity: expected a map of shape \(H, W\)"):
        write_disparity_png(tmp_path / "d.png", np.zeros((2, 2, 3)))
    write_image(tmp_path / "rgb.png", np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(ValueError, match="16-bit single-channel PNG .* got uint8 with 3"):
        read_disparity_png(tmp_path / "rgb.png")
    assert not (tmp_path / "d.png").exists()


def test_depth_png_round_trip(tmp_path):
    depth = sparse(high=90.0)
    write_depth_png(tmp_path / "depth.png", depth)
    np.testing.assert_allclose(read_depth_png(tmp_path / "depth.png"), depth, atol=0.5 / 256)


@needs_data
def test_real_kitti2015_ground_truth_range():
    gt = read_disparity_png(DATA / "kitti2015/training/disp_occ_0/000046_10.png")
    assert gt.shape == (375, 1242)
    assert gt[gt > 0].min() == pytest.approx(4.9, abs=0.1)
    assert gt.max() == pytest.approx(65.7, abs=0.1)
    assert (gt > 0).mean() == pytest.approx(0.12, abs=0.01)


# -- PFM ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("shape", [(5, 7), (5, 7, 3)])
def test_pfm_round_trip_keeps_inf(tmp_path, shape):
    values = np.random.default_rng(0).normal(size=shape).astype(np.float32)
    values[0, 1] = np.inf
    write_pfm(tmp_path / "a.pfm", values)
    assert (tmp_path / "a.pfm").read_bytes().startswith(b"PF\n" if len(shape) == 3 else b"Pf\n")
    np.testing.assert_array_equal(read_pfm(tmp_path / "a.pfm"), values)


def test_pfm_reads_big_endian_bottom_to_top(tmp_path):
    rows = np.array([[1.0, 2.0], [3.0, 4.0]], dtype=">f4")  # file order: bottom row first
    (tmp_path / "b.pfm").write_bytes(b"Pf\n2 2\n1.0\n" + rows.tobytes())
    np.testing.assert_array_equal(read_pfm(tmp_path / "b.pfm"), [[3.0, 4.0], [1.0, 2.0]])
    (tmp_path / "c.pfm").write_bytes(b"P6\n2 2\n255\n")
    with pytest.raises(ValueError, match="expected a PFM file starting with 'PF' or 'Pf'"):
        read_pfm(tmp_path / "c.pfm")
    (tmp_path / "d.pfm").write_bytes(b"Pf\n2 2\n-1.0\n" + b"\0" * 8)
    with pytest.raises(ValueError, match="expected 16 bytes of PFM data"):
        read_pfm(tmp_path / "d.pfm")


@needs_data
def test_real_middlebury_pfm():
    gt = read_pfm(DATA / "middlebury2014/trainingQ/Motorcycle/disp0GT.pfm")
    assert gt.shape == (497, 741) and gt.dtype == np.float32
    finite = np.isfinite(gt)
    assert 0.9 < finite.mean() < 1.0
    assert 5 < gt[finite].min() and gt[finite].max() < 70


# -- images ---------------------------------------------------------------------------------------
def test_image_round_trip_uint8_and_float(tmp_path):
    rgb = np.random.default_rng(0).integers(0, 256, (6, 9, 3), dtype=np.uint8)
    write_image(tmp_path / "a.png", rgb)
    image = read_image(tmp_path / "a.png")
    assert image.dtype == np.float32 and image.shape == (6, 9, 3)
    np.testing.assert_array_equal(np.round(image * 255).astype(np.uint8), rgb)
    write_image(tmp_path / "b.png", torch.from_numpy(image).permute(2, 0, 1))  # (3, H, W)
    np.testing.assert_array_equal(read_image(tmp_path / "b.png"), image)
    with pytest.raises(ValueError, match=r"image: expected uint8 or floats in \[0, 1\]"):
        write_image(tmp_path / "c.png", image * 2)


@pytest.mark.parametrize("shape, dtype, mode", [((5, 7), np.uint8, "L"),
                                               ((5, 7), np.uint16, "I;16"),
                                               ((5, 7, 3), np.uint8, "RGB"),
                                               ((5, 7, 4), np.uint8, "RGBA")])
def test_pngs_are_written_as_another_decoder_reads_them(shape, dtype, mode):
    from io import BytesIO
    from pathlib import Path

    from lsn.io import _encode

    high = 65536 if dtype == np.uint16 else 256
    array = np.random.default_rng(1).integers(0, high, shape).astype(dtype)
    data = _encode(array, Path("x.png"))
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(BytesIO(data)) as image:  # Pillow: not the encoder, not lsn's reader
        assert image.mode == mode
        np.testing.assert_array_equal(np.asarray(image), array)  # channels in RGB order


def test_read_image_handles_16_bit_grey_alpha_and_palette(tmp_path):
    import kornia_rs

    deep = np.random.default_rng(1).integers(0, 65536, (4, 5, 3)).astype(np.uint16)
    kornia_rs.io.write_image_png_u16(str(tmp_path / "deep.png"), deep, "rgb")
    np.testing.assert_array_equal(read_raw_image(tmp_path / "deep.png"), deep)  # all 16 bits
    np.testing.assert_allclose(read_image(tmp_path / "deep.png"), deep / 65535.0, rtol=1e-6)
    grey = np.arange(20, dtype=np.uint8).reshape(4, 5)
    write_image(tmp_path / "grey.png", grey)
    assert read_image(tmp_path / "grey.png").shape == (4, 5, 3)
    rgba = np.random.default_rng(2).integers(0, 256, (4, 5, 4), dtype=np.uint8)
    Image.fromarray(rgba).save(tmp_path / "rgba.png")
    np.testing.assert_allclose(read_image(tmp_path / "rgba.png"), rgba[..., :3] / 255.0, rtol=1e-6)
    Image.fromarray(rgba[..., :3]).convert("P").save(tmp_path / "palette.png")
    expected = np.asarray(Image.open(tmp_path / "palette.png").convert("RGB")) / 255.0
    np.testing.assert_allclose(read_image(tmp_path / "palette.png"), expected, rtol=1e-6)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        read_image(tmp_path / "missing.png")


def test_writes_are_atomic(tmp_path, monkeypatch):
    write_disparity_png(tmp_path / "d.png", np.ones((3, 3)))
    before = (tmp_path / "d.png").read_bytes()

    def crash(*args):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="disk full"):
        write_disparity_png(tmp_path / "d.png", np.full((3, 3), 2.0))
    assert (tmp_path / "d.png").read_bytes() == before  # the old file is intact
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.png"]  # no temporary left


# -- points -------------------------------------------------------------------------------------
def test_points_round_trip(tmp_path):
    points = np.random.default_rng(0).normal(size=(50, 4)).astype(np.float32)
    write_points(tmp_path / "p.bin", points)
    assert (tmp_path / "p.bin").stat().st_size == 50 * 4 * 4
    np.testing.assert_array_equal(read_points(tmp_path / "p.bin"), points)
    write_points(tmp_path / "p.npy", points[:, :3])
    np.testing.assert_array_equal(read_points(tmp_path / "p.npy"), points[:, :3])
    with pytest.raises(ValueError, match=r"a KITTI .bin file holds \(N, 4\) rows"):
        write_points(tmp_path / "q.bin", points[:, :3])
    (tmp_path / "bad.bin").write_bytes(b"\0" * 12)
    with pytest.raises(ValueError, match="expected KITTI Velodyne float32 rows of 4"):
        read_points(tmp_path / "bad.bin")


def test_confidence_png_round_trip_and_errors(tmp_path):
    from lsn.io import read_confidence_png, write_confidence_png

    c = np.array([[0.0, 0.5, 1.0], [1 / 65535, 0.25, 0.999]], np.float32)
    write_confidence_png(tmp_path / "c.png", c)
    raw = read_raw_image(tmp_path / "c.png")
    assert raw.dtype == np.uint16 and raw.tolist() == [[0, 32768, 65535], [1, 16384, 65469]]
    assert np.abs(read_confidence_png(tmp_path / "c.png") - c).max() <= 0.5 / 65535
    write_confidence_png(tmp_path / "t.png", torch.from_numpy(c)[None, None])
    assert np.array_equal(read_raw_image(tmp_path / "t.png"), raw)
    for bad in (np.full((2, 2), 1.5), np.full((2, 2), np.nan), np.full((2, 2), -0.1)):
        with pytest.raises(ValueError, match=r"confidence: expected finite values in \[0, 1\]"):
            write_confidence_png(tmp_path / "bad.png", bad)
    write_image(tmp_path / "rgb.png", np.zeros((2, 2, 3), np.uint8))
    with pytest.raises(ValueError, match="expected a 16-bit single-channel confidence PNG"):
        read_confidence_png(tmp_path / "rgb.png")


def test_points_as_text_rows_are_parsed(tmp_path):
    """Issue 43, item 9: a .txt scan (KITTI raw's text export) was read as binary."""
    points = np.array([[1.5, -2.0, 0.25, 0.5], [10.0, 3.0, -1.0, 0.0]], np.float32)
    np.savetxt(tmp_path / "scan.txt", points)
    np.testing.assert_array_equal(read_points(tmp_path / "scan.txt"), points)
    (tmp_path / "bad.txt").write_text("1 2 three\n")
    with pytest.raises(ValueError, match=r"bad.txt': expected text rows of 3 or 4 numbers"):
        read_points(tmp_path / "bad.txt")


@needs_shared_data("kitti_object")
def test_a_scan_in_another_layout_is_refused_naming_it(tmp_path):
    """Issue 43, item 9: float64 rows, or x, y, z float32 rows whose byte count divides by 16,
    were read as float32 rows of 4 of garbage; a real scan, and one with 0-255 intensities,
    are read as they are."""
    points = read_points(DATA / "kitti_object" / "training" / "velodyne" / "000000.bin")
    intensities = points * np.float32([1, 1, 1, 255])
    intensities.tofile(tmp_path / "intensities.bin")
    np.testing.assert_array_equal(read_points(tmp_path / "intensities.bin"), intensities)
    points.astype(np.float64).tofile(tmp_path / "float64.bin")
    with pytest.raises(ValueError, match=r"41% of the points beyond 1000 m read that way; it "
                                         r"reads as a scan in float64 rows of 4"):
        read_points(tmp_path / "float64.bin")
    points[: len(points) // 4 * 4, :3].tofile(tmp_path / "xyz.bin")
    with pytest.raises(ValueError, match=r"56% of the points with a negative reflectance read "
                                         r"that way; it reads as a scan in float32 rows of 3"):
        read_points(tmp_path / "xyz.bin")
    nans = points.copy()
    nans[::3, :3] = np.nan
    nans.tofile(tmp_path / "nans.bin")
    with pytest.raises(ValueError, match=r"33% of the points NaN or inf read that way; it is "
                                         r"probably no Lidar scan"):
        read_points(tmp_path / "nans.bin")
