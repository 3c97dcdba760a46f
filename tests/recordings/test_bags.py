"""ROS bags (lsn.recordings, issue 31): the messages decoded against what was written, the
pairing by nearest stamp with its tolerances and counts, for a ROS 1, a ROS 2 sqlite3 and a
ROS 2 mcap bag written here."""

import numpy as np
import pytest

from ros_bags import KINDS, cloud_msg, compressed_msg, image_msg, write_bag
from lsn.recordings import bag_frames
from lsn.recordings.messages import decode_image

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
    1.02 and 1.31: frames 1.0 and 1.3 are whole, 1.2 lacks a right image, 1.1 a scan."""
    out = []
    for i, stamp in enumerate((1.0, 1.1, 1.2, 1.3)):
        rgb, _ = scene(i)
        out.append((LEFT, IMAGE, stamp, lambda ts, s=stamp, r=rgb: image_msg(ts, s, r, pad=3)))
    for i, stamp in ((0, 1.001), (1, 1.1005), (3, 1.3002)):
        rgb, _ = scene(i)
        out.append((RIGHT, COMPRESSED, stamp,
                    lambda ts, s=stamp, r=rgb: compressed_msg(ts, s, r[:, ::-1])))
    for i, stamp in ((0, 1.02), (3, 1.31)):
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
        left, right, scan = frame.load()
        np.testing.assert_array_equal(left, rgb / np.float32(255))
        np.testing.assert_array_equal(right, rgb[:, ::-1] / np.float32(255))  # PNG: lossless
        keep = np.isfinite(points).all(axis=1)
        np.testing.assert_array_equal(scan, points[keep])
    # without a Lidar topic every pair is a frame; a tighter tolerance drops more
    frames, pairing = bag_frames(path, LEFT, RIGHT)
    assert len(frames) == 3 and pairing.no_right == 1
    frames, _ = bag_frames(path, LEFT, RIGHT, pair_tolerance=0.0003)
    assert [f.name for f in frames] == ["1300000000"]  # 0.2 ms off; 1 and 0.5 ms are out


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


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "mono8", "mono16", "bayer_rggb8"])
def test_image_encodings(encoding):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (8, 10, 3), dtype=np.uint8)
    if encoding in ("rgb8", "bgr8"):
        data = (rgb if encoding == "rgb8" else rgb[..., ::-1]).reshape(8, -1)
        want = rgb / np.float32(255)
    elif encoding == "mono8":
        data, want = rgb[..., 0], np.repeat(rgb[..., :1], 3, 2) / np.float32(255)
    elif encoding == "mono16":
        grey = (rgb[..., 0].astype(np.uint16) * 257)
        data = grey.astype(">u2").view(np.uint8).reshape(8, -1)
        want = np.repeat(grey[..., None], 3, 2) / np.float32(65535)
    else:  # a flat colour mosaicked as R G / G B: demosaicked back to that colour
        rgb = np.broadcast_to(np.array([200, 100, 50], np.uint8), (8, 10, 3))
        mosaic = np.zeros((8, 10), np.uint8)
        mosaic[0::2, 0::2], mosaic[0::2, 1::2] = 200, 100
        mosaic[1::2, 0::2], mosaic[1::2, 1::2] = 100, 50
        data, want = mosaic, rgb / np.float32(255)
    data = np.ascontiguousarray(data)
    msg = Msg(encoding=encoding, height=8, width=10, step=data.shape[1],
              is_bigendian=encoding == "mono16", data=data.ravel())
    got = decode_image(msg)
    assert got.shape == (8, 10, 3) and got.dtype == np.float32
    np.testing.assert_allclose(got[1:-1, 1:-1], want[1:-1, 1:-1], atol=1e-6)
    with pytest.raises(ValueError, match="image encoding 'yuv422' is not read"):
        decode_image(Msg(encoding="yuv422", height=1, width=1, step=2, is_bigendian=0,
                         data=np.zeros(2, np.uint8)))
