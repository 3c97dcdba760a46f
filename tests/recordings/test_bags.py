"""ROS bags (lsn.recordings, issue 31): the messages decoded against what was written, the
pairing by nearest stamp with its tolerances and counts, for a ROS 1, a ROS 2 sqlite3 and a
ROS 2 mcap bag written here."""

import sys

import numpy as np
import pytest

from ros_bags import KINDS, cloud_msg, compressed_msg, image_msg, write_bag
from shared_data import require_module
from lsn.recordings import bag_frames
from lsn.recordings.messages import decode_image, decode_pointcloud2

LEFT, RIGHT, LIDAR = "/left/image_raw", "/right/image_raw/compressed", "/velodyne_points"
IMAGE, COMPRESSED, CLOUD = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage",
                            "sensor_msgs/msg/PointCloud2")


def scene(seed):
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (12, 20, 3), dtype=np.uint8)
    points = rng.uniform(-5, 5, (30, 4)).astype(np.float32)
    points[7, 1] = np.nan  # an empty cell
    return rgb, points


def messages():
    """Lefts at 1.0, 1.1, 1.2, 1.3 s; rights near 1.0, 1.1, 1.3 (none near 1.2); scans at
    1.02 and 1.31: frames 1.0 and 1.3 are whole, 1.2 lacks a right image, 1.1 a scan. Stamps
    in int ns."""
    out = []
    for i, stamp in enumerate((1_000_000_000, 1_100_000_000, 1_200_000_000, 1_300_000_000)):
        rgb, _ = scene(i)
        out.append((LEFT, IMAGE, stamp, lambda ts, s=stamp, r=rgb: image_msg(ts, s, r, pad=3)))
    for i, stamp in ((0, 1_001_000_000), (1, 1_100_500_000), (3, 1_300_200_000)):
        rgb, _ = scene(i)
        out.append((RIGHT, COMPRESSED, stamp,
                    lambda ts, s=stamp, r=rgb: compressed_msg(ts, s, r[:, ::-1])))
    for i, stamp in ((0, 1_020_000_000), (3, 1_310_000_000)):
        _, points = scene(i)
        out.append((LIDAR, CLOUD, stamp, lambda ts, s=stamp, p=points: cloud_msg(ts, s, p)))
    return out


@pytest.mark.parametrize("kind", KINDS)
def test_bag_frames_pair_by_stamp_and_decode(tmp_path, kind):
    path = write_bag(tmp_path / ("rec.bag" if kind == "ros1" else "rec"), kind, messages())
    frames, pairing = bag_frames(path, LEFT, RIGHT, LIDAR)
    assert [f.name for f in frames] == ["1000000000", "1300000000"]
    assert (pairing.left, pairing.right, pairing.scans) == (4, 3, 2)
    assert (pairing.no_right, pairing.no_scan) == (1, 1)
    assert "dropped 1 left images without a right one, 1 pairs without a scan" in str(pairing)
    for frame, i in zip(frames, (0, 3)):
        rgb, points = scene(i)
        left, right, scan, bits = frame.read()
        assert bits is None  # 8-bit images
        for got, want in zip(frame.load(), (left, right, scan), strict=True):  # Frame.source's
            np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(left, rgb / np.float32(255))
        np.testing.assert_array_equal(right, rgb[:, ::-1] / np.float32(255))  # PNG: lossless
        keep = np.isfinite(points).all(axis=1)
        np.testing.assert_array_equal(scan, points[keep])
    # without a Lidar topic every pair is a frame; a tighter tolerance drops more
    frames, pairing = bag_frames(path, LEFT, RIGHT)
    assert len(frames) == 3 and pairing.no_right == 1
    frames, _ = bag_frames(path, LEFT, RIGHT, pair_tolerance=0.0003)
    assert [f.name for f in frames] == ["1300000000"]  # 0.2 ms off; 1 and 0.5 ms are out


@pytest.mark.parametrize("kind", KINDS)
def test_stamps_stay_integer_nanoseconds(tmp_path, kind):
    """A stamp of 1.7e9 s is 1700000000.123456789 s to the ns, which a float of s cannot hold
    (it rounds to ...768 ns): names, stamps and the tolerances' edges are exact."""
    first, second = 1_700_000_000_123_456_789, 1_700_000_000_223_456_789
    rgb, points = scene(0)
    image = lambda s: (lambda ts: image_msg(ts, s, rgb))  # noqa: E731
    path = write_bag(tmp_path / ("rec.bag" if kind == "ros1" else "rec"), kind, [
        (LEFT, IMAGE, first, image(first)),
        (RIGHT, IMAGE, first + 10_000_000, image(first + 10_000_000)),  # 10 ms: the tolerance
        (LIDAR, CLOUD, first - 50_000_000,
         lambda ts: cloud_msg(ts, first - 50_000_000, points)),          # 50 ms: the tolerance
        (LEFT, IMAGE, second, image(second)),
        (RIGHT, IMAGE, second + 10_000_001, image(second + 10_000_001)),  # 1 ns too far
    ])
    frames, pairing = bag_frames(path, LEFT, RIGHT, LIDAR)
    assert [f.name for f in frames] == ["1700000000123456789"]
    assert frames[0].stamps == {"left": first, "right": first + 10_000_000,
                                "lidar": first - 50_000_000}
    assert all(type(v) is int for v in frames[0].stamps.values())
    assert pairing.no_right == 1
    with pytest.raises(ValueError, match=r"pair_tolerance: expected a tolerance >= 0 in s, "
                                         r"got -0.1"):
        bag_frames(path, LEFT, RIGHT, pair_tolerance=-0.1)


def grey_bag(tmp_path, greys):
    """A ROS 1 bag of mono16 left and right images, one pair a stamp of ``greys``."""
    out = []
    for i, (left, right) in enumerate(greys):
        stamp = 1_000_000_000 + i * 100_000_000
        out += [(LEFT, IMAGE, stamp, lambda ts, s=stamp, g=left: image_msg(ts, s, g, "mono16")),
                (RIGHT, IMAGE, stamp, lambda ts, s=stamp, g=right: image_msg(ts, s, g, "mono16",
                                                                          pad=2))]
    return write_bag(tmp_path / "grey.bag", "ros1", out)


def test_16_bit_images_are_scaled_by_their_bit_depth(tmp_path):
    """A 12-bit camera's mono16 (0..4095) fills [0, 1] with 4096 levels, not [0, 1/16] with
    16 levels of 8 bits; one scale for the pair; --bit-depth fixes it or refuses values over."""
    require_module("rosbags.image", "ros")
    ramp = np.arange(12 * 20, dtype=np.uint16).reshape(12, 20) * 17  # 0..4063
    ramp[0, 0] = 4095
    dark = ramp // 2                                                  # the right: darker
    frames, _ = bag_frames(grey_bag(tmp_path, [(ramp, dark)]), LEFT, RIGHT)
    left, right, scan, bits = frames[0].read()
    assert bits == 12 and scan is None
    assert left.dtype == np.float32 and left.shape == (12, 20, 3) and left.max() == 1.0
    np.testing.assert_array_equal(left[..., 1], ramp / np.float32(4095))
    np.testing.assert_array_equal(right[..., 0], dark / np.float32(4095))  # the pair's scale
    assert len(np.unique(np.round(left * 255))) > 200                    # 8-bit levels kept
    left16, _, _, bits = frames[0].read(bit_depth=16)
    assert bits == 16 and left16.max() == np.float32(4095) / np.float32(65535)
    with pytest.raises(ValueError, match=r"bit_depth: 10-bit images hold 0 to 1023, got 4095 "
                                         r"in /left/image_raw, 2047 in /right/image_raw/"):
        frames[0].read(bit_depth=10)
    with pytest.raises(ValueError, match=r"bit_depth: expected the camera's bits, 1 to 16, "
                                         r"got 17"):
        frames[0].read(bit_depth=17)


def test_infer_says_how_it_scaled_16_bit_images(tmp_path, capsys):
    """``lsn infer --bag``: the bits used, said once while they stay, and ``--bit-depth``."""
    import argparse

    from lsn.commands import infer

    require_module("rosbags.image", "ros")
    ramp = np.arange(12 * 20, dtype=np.uint16).reshape(12, 20) * 17
    path = grey_bag(tmp_path, [(ramp, ramp), (ramp, ramp), (ramp // 16, ramp // 16)])
    parser = argparse.ArgumentParser()
    infer.add_arguments(parser)
    for extra, said in (([], "(12 bits: the fewest that hold the pair's largest value"),
                        (["--bit-depth", "14"], "(14 bits: --bit-depth 14)")):
        args = parser.parse_args(["--bag", str(path), "--left", LEFT, "--right", RIGHT, *extra])
        frames = infer._bag_frames(args)
        capsys.readouterr()
        images = [frame.source() for frame in frames]
        out = capsys.readouterr().out
        bits = 14 if extra else 12
        assert out.count("16-bit images divided by") == (1 if extra else 2), out
        assert f"frame '1000000000': 16-bit images divided by {(1 << bits) - 1} {said}" in out
        if not extra:  # the dark frame's 8 bits are said too
            assert "frame '1200000000': 16-bit images divided by 255 (8 bits" in out
        np.testing.assert_array_equal(images[0][0][..., 0], ramp / np.float32((1 << bits) - 1))


def test_bad_topics_are_named(tmp_path):
    path = write_bag(tmp_path / "rec.bag", "ros1", messages())
    with pytest.raises(ValueError, match=r"--right: topic '/nope' is not in the bag; expected"):
        bag_frames(path, LEFT, "/nope", LIDAR)
    with pytest.raises(ValueError, match=r"--lidar: topic '/left/image_raw' is "
                                         r"sensor_msgs/msg/Image; expected sensor_msgs/msg/Point"):
        bag_frames(path, LEFT, RIGHT, LEFT)
    (tmp_path / "junk.bag").write_bytes(b"not a bag")
    with pytest.raises(ValueError, match="bag: cannot read .* as a ROS bag"):
        bag_frames(tmp_path / "junk.bag", LEFT, RIGHT)


class Msg:
    def __init__(self, **kw):
        self.__dict__.update(kw)


def image(encoding, rows, width, bigendian=False, pad=0):
    """A sensor_msgs/Image stand-in of ``rows`` (H, bytes of a row), each padded by ``pad``."""
    rows = np.ascontiguousarray(rows).view(np.uint8).reshape(rows.shape[0], -1)
    data = np.zeros((rows.shape[0], rows.shape[1] + pad), np.uint8)
    data[:, :rows.shape[1]] = rows
    return Msg(encoding=encoding, height=rows.shape[0], width=width, step=data.shape[1],
               is_bigendian=bigendian, data=data.ravel())


def mosaic(colour, dtype):
    """A flat ``colour`` as an RGGB Bayer mosaic, (8, 10)."""
    out = np.zeros((8, 10), dtype)
    out[0::2, 0::2], out[0::2, 1::2] = colour[0], colour[1]
    out[1::2, 0::2], out[1::2, 1::2] = colour[1], colour[2]
    return out


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "8UC3", "mono8", "mono16", "16UC1",
                                      "rgb16", "bayer_rggb8", "bayer_rggb16", "yuv422"])
def test_image_encodings(encoding):
    """Each encoding decoded to (H, W, 3) RGB of its own depth, from padded rows (step >
    width: rosbags-image alone would read them as unpadded) and either byte order."""
    require_module("rosbags.image", "ros")
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (8, 10, 3), dtype=np.uint8)
    wide = rng.integers(0, 65536, (8, 10, 3), dtype=np.uint16)
    if encoding in ("rgb8", "bgr8", "8UC3"):
        msg = image(encoding, (rgb if encoding == "rgb8" else rgb[..., ::-1]).reshape(8, -1), 10,
                    pad=3)
        want = rgb
    elif encoding == "mono8":
        msg, want = image(encoding, rgb[..., 0], 10, pad=1), np.repeat(rgb[..., :1], 3, 2)
    elif encoding in ("mono16", "16UC1"):
        msg = image(encoding, wide[..., 0].astype(">u2"), 10, bigendian=True, pad=2)
        want = np.repeat(wide[..., :1], 3, 2)
    elif encoding == "rgb16":
        msg, want = image(encoding, wide.astype("<u2").reshape(8, -1), 10, pad=4), wide
    elif encoding.startswith("bayer"):  # a flat colour mosaicked as R G / G B: demosaicked
        colour = (200, 100, 50) if encoding.endswith("8") else (4000, 2000, 1000)
        dtype = np.uint8 if encoding.endswith("8") else np.uint16
        msg = image(encoding, mosaic(colour, dtype), 10, pad=2)
        want = np.broadcast_to(np.array(colour, dtype), (8, 10, 3))
    else:  # yuv422 (UYVY), grey: U = V = 128; Y in video range 16..235 -> 0..255
        luma = rng.integers(0, 256, (8, 10)).astype(np.uint8)
        uyvy = np.stack([np.full((8, 10), 128, np.uint8), luma], axis=2)
        msg = image(encoding, uyvy.reshape(8, -1), 10, pad=5)
        grey = np.clip(np.round((luma - 16.0) * 255 / 219), 0, 255).astype(np.uint8)
        want = np.repeat(grey[..., None], 3, 2)
    got = decode_image(msg)
    assert got.shape == (8, 10, 3) and got.dtype == want.dtype
    if encoding == "yuv422":
        np.testing.assert_allclose(got.astype(int), want, atol=1)  # OpenCV's rounding
    else:
        np.testing.assert_array_equal(got[1:-1, 1:-1], want[1:-1, 1:-1])


def test_unread_encodings_and_a_missing_decoder_are_named(monkeypatch):
    require_module("rosbags.image", "ros")
    with pytest.raises(ValueError, match="image encoding '32FC1' is not read; expected one of "
                                         ".*bayer_rggb16.*yuv422.*16UC1"):
        decode_image(image("32FC1", np.zeros((1, 4), np.uint8), 1))
    with pytest.raises(ValueError, match=r"image data of 11 bytes, expected 2 rows of step 6 "
                                         r">= 6 bytes \(2 px of rgb8\)"):
        decode_image(Msg(encoding="rgb8", height=2, width=2, step=6, is_bigendian=0,
                         data=np.zeros(11, np.uint8)))
    monkeypatch.setitem(sys.modules, "rosbags.image", None)
    monkeypatch.setitem(sys.modules, "rosbags.image.image", None)
    with pytest.raises(ValueError, match=r"needs rosbags-image: pip install 'lsn\[ros\]'"):
        decode_image(image("rgb8", np.zeros((1, 3), np.uint8), 1))


def test_pointcloud2_of_either_byte_order_with_padded_rows():
    """What pypcd4.PointCloud.from_msg gets wrong: a big-endian cloud, rows padded past
    width x point_step, fields listed out of offset order (intensity first)."""
    points = np.random.default_rng(1).uniform(-5, 5, (6, 4))
    field = lambda name, offset: Msg(name=name, offset=offset, datatype=8, count=1)  # noqa
    fields = [field("intensity", 24)] + [field(a, 8 * i) for i, a in enumerate("xyz")]
    rows = np.zeros((2, 3 * 32 + 7), np.uint8)  # 2 rows of 3 points of 32 bytes, 7 over
    rows[:, :96].reshape(2, 3, 32)[..., :32] = points.astype(">f8").view(np.uint8).reshape(
        2, 3, 32)
    msg = Msg(fields=fields, is_bigendian=True, height=2, width=3, point_step=32, row_step=103,
              data=rows.ravel())
    got = decode_pointcloud2(msg)
    assert got.shape == (6, 4)
    np.testing.assert_allclose(got, points.astype(np.float32))
