"""Small ROS bags the recording tests write themselves, with rosbags' own writers and
serialisers: ROS 1 (.bag), ROS 2 sqlite3 (.db3) and ROS 2 mcap. A stamp is an int of ns
(exact: ``1_700_000_000_123_456_789``) or a float of s (``10.002``, rounded to the ns).
Besides images and clouds: ``sensor_msgs/CameraInfo``, ``tf2_msgs/TFMessage``, and KITTI
raw's calibration as a ROS driver publishes it (:func:`kitti_ros_calibration`)."""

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


def image_msg(ts, stamp, rgb, encoding="rgb8", pad=0, frame_id="cam"):
    """A sensor_msgs/Image of uint8 (H, W, 3) RGB (rgb8, bgr8) or of (H, W) grey (uint8
    mono8, uint16 mono16, written little-endian), rows padded by ``pad`` bytes."""
    pixels = rgb[..., ::-1] if encoding == "bgr8" else rgb
    height, width = rgb.shape[:2]
    raw = np.ascontiguousarray(pixels, pixels.dtype.newbyteorder("<")).view(np.uint8)
    raw = raw.reshape(height, -1)
    rows = np.zeros((height, raw.shape[1] + pad), np.uint8)
    rows[:, :raw.shape[1]] = raw
    return ts.types["sensor_msgs/msg/Image"](
        header=header(ts, stamp, frame_id), height=height, width=width, encoding=encoding,
        is_bigendian=0, step=rows.shape[1], data=rows.ravel())


def compressed_msg(ts, stamp, rgb, frame_id="cam"):
    ok, png = cv2.imencode(".png", rgb[..., ::-1])
    assert ok
    return ts.types["sensor_msgs/msg/CompressedImage"](header=header(ts, stamp, frame_id),
                                                        format="png", data=png.ravel())


def cloud_msg(ts, stamp, points, pad=4, frame_id="velodyne"):
    """A sensor_msgs/PointCloud2 of (N, 4) float32 x, y, z, intensity, each point padded."""
    field = ts.types["sensor_msgs/msg/PointField"]
    step = 16 + pad
    rows = np.zeros((len(points), step), np.uint8)
    rows[:, :16] = np.ascontiguousarray(points, "<f4").view(np.uint8).reshape(-1, 16)
    fields = [field(name=n, offset=4 * i, datatype=7, count=1)
              for i, n in enumerate(("x", "y", "z", "intensity"))]
    return ts.types["sensor_msgs/msg/PointCloud2"](
        header=header(ts, stamp, frame_id), height=1, width=len(points), fields=fields,
        is_bigendian=False, point_step=step, row_step=step * len(points), data=rows.ravel(),
        is_dense=False)


def camera_info_msg(ts, stamp, size, K, D, R, P, frame_id="cam", model="plumb_bob"):
    """A sensor_msgs/CameraInfo of images ``size`` (H, W) px: K (3, 3) px, D the distortion
    coefficients of ``model``, R (3, 3), P (3, 4) px (ROS 1's fields are D K R P, ROS 2's
    d k r p)."""
    t = ts.types
    ros1 = "D" in t["sensor_msgs/msg/CameraInfo"].__dataclass_fields__
    arrays = {name.upper() if ros1 else name: np.asarray(value, np.float64).ravel()
              for name, value in (("d", D), ("k", K), ("r", R), ("p", P))}
    roi = t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                do_rectify=False)
    return t["sensor_msgs/msg/CameraInfo"](
        header=header(ts, stamp, frame_id), height=size[0], width=size[1],
        distortion_model=model, binning_x=0, binning_y=0, roi=roi, **arrays)


def quaternion(rotation):
    """(x, y, z, w) of a (3, 3) rotation (the nearest one where it is not quite one)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(rotation, np.float64)).as_quat()


def tf_msg(ts, stamp, transforms):
    """A tf2_msgs/TFMessage of ``transforms`` [(parent, child, pose)], each pose the child's
    in the parent: a (4, 4) matrix (m), or (translation (3,) m, quaternion x y z w)."""
    t = ts.types
    out = []
    for parent, child, pose in transforms:
        offset, turn = ((pose[:3, 3], quaternion(pose[:3, :3])) if isinstance(pose, np.ndarray)
                        else pose)
        transform = t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](*map(float, offset)),
            rotation=t["geometry_msgs/msg/Quaternion"](*map(float, turn)))
        out.append(t["geometry_msgs/msg/TransformStamped"](
            header=header(ts, stamp, parent), child_frame_id=child, transform=transform))
    return t["tf2_msgs/msg/TFMessage"](transforms=out)


REP103_LINK_TO_OPTICAL = ((0.0, 0.0, 0.0), (-0.5, 0.5, -0.5, 0.5))
"""A camera link -> optical frame transform as ROS drivers publish it (translation,
quaternion x y z w: static_transform_publisher's yaw -pi/2, pitch 0, roll -pi/2)."""


def kitti_ros_calibration(link=True):
    """KITTI raw's calibration (the shared drive's) as a ROS driver publishes it for the
    rectified images of cameras 2 and 3: ``(left, right, tf)``, each camera's CameraInfo
    fields ``dict(size, K, D, R, P)`` and the ``/tf_static`` transforms [(parent, child,
    pose)], what ``lsn infer --calib`` of the date folder projects the scan with.

    The left image's frame ``stereo_left_optical_frame`` is camera 2 as lsn's KITTI rig
    has it (tests/kitti_rig.py: the rectified camera 2 rotated by R1^T, R1 = R_rect_00
    R_02^T), so R = R1 and P = [K_rect | 0]; the right P holds the rest of KITTI's P_rect_03
    (P_rect_03 - P_rect_02 in its last column: its baseline, and KITTI's small y and z
    offsets). The tree: base_link (KITTI's IMU, calib_imu_to_velo.txt) -> velodyne, and
    base_link -> stereo_left_link -> stereo_left_optical_frame (REP 103) with ``link``, else
    base_link -> stereo_left_optical_frame."""
    from kitti_rig import kitti_raw
    from lsn.data.calibration import parse_calibration_text

    root, _, (R1, R2), kitti = kitti_raw()
    c = parse_calibration_text(root / "calib_cam_to_cam.txt")
    P2, P3 = kitti.P_left, kitti.P_right
    K_rect = P2[:, :3]
    to_rect2 = np.eye(4)  # rectified camera 0 -> rectified camera 2
    to_rect2[:3, 3] = np.linalg.solve(K_rect, P2[:, 3])
    to_camera2 = np.eye(4)
    to_camera2[:3, :3] = R1.T
    camera_from_velo = to_camera2 @ to_rect2 @ kitti.velo_to_rect
    imu = parse_calibration_text(root / "calib_imu_to_velo.txt")
    velo_from_imu = np.eye(4)
    velo_from_imu[:3, :3], velo_from_imu[:3, 3] = imu["R"].reshape(3, 3), imu["T"]
    base_from_velo = np.linalg.inv(velo_from_imu)
    base_from_camera = base_from_velo @ np.linalg.inv(camera_from_velo)
    size = tuple(int(v) for v in c["S_rect_02"][::-1])  # (H, W) of the rectified images
    right_P = np.hstack([K_rect, (P3[:, 3] - P2[:, 3])[:, None]])
    left = dict(size=size, K=c["K_02"].reshape(3, 3), D=c["D_02"], R=R1,
                P=np.hstack([K_rect, np.zeros((3, 1))]))
    right = dict(size=size, K=c["K_03"].reshape(3, 3), D=c["D_03"], R=R2, P=right_P)
    tf = [("base_link", "velodyne", base_from_velo)]
    if link:
        from scipy.spatial.transform import Rotation

        link_from_optical = np.eye(4)
        link_from_optical[:3, :3] = Rotation.from_quat(REP103_LINK_TO_OPTICAL[1]).as_matrix()
        tf += [("base_link", "stereo_left_link",
                base_from_camera @ np.linalg.inv(link_from_optical)),
               ("stereo_left_link", "stereo_left_optical_frame", REP103_LINK_TO_OPTICAL)]
    else:
        tf += [("base_link", "stereo_left_optical_frame", base_from_camera)]
    return left, right, tf


def write_bag(path, kind, messages):
    """Write ``messages`` [(topic, msgtype, stamp, msg-maker(ts))] as a bag of ``kind``;
    the bag time of each is its stamp + 3 ms (received after it was taken)."""
    require_module("rosbags", "ros")
    from rosbags.typesys import Stores, get_typestore

    if kind == "ros1":
        from rosbags.rosbag1 import Writer

        ts = get_typestore(Stores.ROS1_NOETIC)
        if "tf2_msgs/msg/TFMessage" not in ts.types:  # not in rosbags' ROS 1 store
            from rosbags.typesys import get_types_from_msg

            ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                           "tf2_msgs/msg/TFMessage"))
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
