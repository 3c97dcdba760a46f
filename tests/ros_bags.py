"""Small ROS bags the recording tests write themselves, with rosbags' own writers and
serialisers: ROS 1 (.bag), ROS 2 sqlite3 (.db3) and ROS 2 mcap. A stamp is an int of ns
(exact: ``1_700_000_000_123_456_789``) or a float of s (``10.002``, rounded to the ns)."""

import cv2
import numpy as np

from shared_data import require_module

KINDS = ("ros1", "ros2-sqlite3", "ros2-mcap")


def ns(stamp) -> int:
    """A stamp as int ns: an int is ns already, a float is s."""
    return stamp if isinstance(stamp, int) else round(stamp * 1e9)


def header(ts, stamp, frame_id="cam"):
    t = ts.types
    sec, nanosec = divmod(ns(stamp), 1_000_000_000)
    time = t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
    if "seq" in [f for f in t["std_msgs/msg/Header"].__dataclass_fields__]:
        return t["std_msgs/msg/Header"](seq=0, stamp=time, frame_id=frame_id)
    return t["std_msgs/msg/Header"](stamp=time, frame_id=frame_id)


def image_msg(ts, stamp, rgb, encoding="rgb8", pad=0):
    """A sensor_msgs/Image of uint8 (H, W, 3) RGB (rgb8, bgr8) or of (H, W) grey (uint8
    mono8, uint16 mono16, written little-endian), rows padded by ``pad`` bytes."""
    pixels = rgb[..., ::-1] if encoding == "bgr8" else rgb
    height, width = rgb.shape[:2]
    raw = np.ascontiguousarray(pixels, pixels.dtype.newbyteorder("<")).view(np.uint8)
    raw = raw.reshape(height, -1)
    rows = np.zeros((height, raw.shape[1] + pad), np.uint8)
    rows[:, :raw.shape[1]] = raw
    return ts.types["sensor_msgs/msg/Image"](
        header=header(ts, stamp), height=height, width=width, encoding=encoding,
        is_bigendian=0, step=rows.shape[1], data=rows.ravel())


def compressed_msg(ts, stamp, rgb):
    ok, png = cv2.imencode(".png", rgb[..., ::-1])
    assert ok
    return ts.types["sensor_msgs/msg/CompressedImage"](header=header(ts, stamp), format="png",
                                                        data=png.ravel())


def cloud_msg(ts, stamp, points, pad=4):
    """A sensor_msgs/PointCloud2 of (N, 4) float32 x, y, z, intensity, each point padded."""
    field = ts.types["sensor_msgs/msg/PointField"]
    step = 16 + pad
    rows = np.zeros((len(points), step), np.uint8)
    rows[:, :16] = np.ascontiguousarray(points, "<f4").view(np.uint8).reshape(-1, 16)
    fields = [field(name=n, offset=4 * i, datatype=7, count=1)
              for i, n in enumerate(("x", "y", "z", "intensity"))]
    return ts.types["sensor_msgs/msg/PointCloud2"](
        header=header(ts, stamp, "velodyne"), height=1, width=len(points), fields=fields,
        is_bigendian=False, point_step=step, row_step=step * len(points), data=rows.ravel(),
        is_dense=False)


def write_bag(path, kind, messages):
    """Write ``messages`` [(topic, msgtype, stamp, msg-maker(ts))] as a bag of ``kind``;
    the bag time of each is its stamp + 3 ms (received after it was taken)."""
    require_module("rosbags", "ros")
    from rosbags.typesys import Stores, get_typestore

    if kind == "ros1":
        from rosbags.rosbag1 import Writer

        ts = get_typestore(Stores.ROS1_NOETIC)
        writer, serialise = Writer(path), ts.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        ts = get_typestore(Stores.ROS2_HUMBLE)
        plugin = StoragePlugin.MCAP if kind == "ros2-mcap" else StoragePlugin.SQLITE3
        writer, serialise = Writer(path, version=9, storage_plugin=plugin), ts.serialize_cdr
    with writer:
        connections = {}
        for topic, msgtype, stamp, make in sorted(messages, key=lambda m: ns(m[2])):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(connections[topic], ns(stamp) + 3_000_000,
                         serialise(make(ts), msgtype))
    return path
