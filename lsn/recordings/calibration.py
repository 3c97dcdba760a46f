"""The calibration a ROS recording holds: its cameras' ``sensor_msgs/CameraInfo`` and its tf
tree (issue 40), read with ``rosbags``' deserialisers.

- :func:`read_recorded_calibration` reads the first ``CameraInfo`` of each camera (the topic
  given, or the one a ROS driver publishes beside the image topic, :func:`camera_info_topic`:
  ``/x/left/image_rect_color`` and ``/x/left/image_rect_color/compressed`` ->
  ``/x/left/camera_info``), the ``frame_id`` of the left image's and the cloud's headers, and
  every transform of ``/tf_static`` and ``/tf`` (``tf2_msgs/TFMessage``, or ROS 1's older
  ``tf/tfMessage``) into a :class:`TransformTree`.
- :class:`TransformTree` chains transforms through the tree as tf2 does: up from one frame to
  the ancestor it shares with the other, down to that one. A ``/tf_static`` transform holds
  at every time; a ``/tf`` one is interpolated between its two samples around the time asked
  (the translation linearly, the rotation along the arc), its nearest sample outside them.
- Optical frames (REP 103, REP 105): an image is in its camera's optical frame, x right,
  y down, z forward, named ``*_optical_frame`` (or ``*_optical``); any other frame is a body
  frame, x forward, y left, z up (``camera_link``). An image stamped with a body frame is in
  the optical frame that body frame carries, rotated by :data:`LINK_TO_OPTICAL` (what a
  driver's ``camera_link -> camera_optical_frame`` transform is): taking the body frame for
  the optical one puts the scan 90 degrees off, and no point lands in the image.
- :func:`rectified_calibration` (rectified images: their CameraInfo's ``P``) and
  :func:`camera_info_rig` (raw images: rectified with the CameraInfo pair, as
  ``stereo_image_proc`` does) turn the two cameras and the Lidar's transform into what
  ``lsn infer`` projects a scan with.

Transforms are (4, 4) float64, metres. ``T_a_from_b`` maps a point of frame b into frame a,
``p_a = T p_b``; a tf transform from ``header.frame_id`` (the parent) to ``child_frame_id`` is
the child's pose in the parent, ``T_parent_from_child``. Stamps are int ns. Frame names are
compared without a leading ``/`` (ROS 1's ``/velodyne`` is ``velodyne``), as tf2 does.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from lsn.errors import InputError

if TYPE_CHECKING:
    from lsn.recordings.bag import OpenBag

CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
TF_TOPICS = ("/tf_static", "/tf")
TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
OPTICAL_SUFFIXES = ("_optical_frame", "_optical")
"""How REP 103 and the ROS drivers name a camera's optical frame."""

LINK_TO_OPTICAL = np.array([[0.0, 0.0, 1.0, 0.0],
                            [-1.0, 0.0, 0.0, 0.0],
                            [0.0, -1.0, 0.0, 0.0],
                            [0.0, 0.0, 0.0, 1.0]])
"""``T_link_from_optical``, (4, 4): a camera's optical frame (x right, y down, z forward) in
its body frame (x forward, y left, z up), REP 103. Its columns are the optical axes in the
body frame: x is the body's -y, y the body's -z, z the body's x (the quaternion x, y, z, w =
-0.5, 0.5, -0.5, 0.5 that ROS drivers publish)."""


def frame_name(frame_id: str) -> str:
    """A tf frame's name as tf2 compares it: without a leading ``/``."""
    return str(frame_id).lstrip("/")


def is_optical(frame_id: str) -> bool:
    """Whether ``frame_id`` names an optical frame (REP 103's ``_optical`` suffix)."""
    return frame_name(frame_id).endswith(OPTICAL_SUFFIXES)


def camera_info_topic(image_topic: str, msgtype: str) -> str:
    """The ``CameraInfo`` topic a ROS driver publishes beside ``image_topic``: the image
    topic's last name replaced by ``camera_info`` (``/x/left/image_rect_color`` ->
    ``/x/left/camera_info``); a ``CompressedImage`` topic (``msgtype``) is image_transport's
    ``BASE/compressed``, beside which nothing is: BASE's."""
    base = image_topic.rstrip("/")
    if msgtype == "sensor_msgs/msg/CompressedImage":
        base = base.rpartition("/")[0]
    return base.rpartition("/")[0] + "/camera_info"


def is_rectified_topic(image_topic: str) -> bool:
    """Whether ``image_topic`` is named as image_proc names rectified images
    (``image_rect``, ``image_rect_color``, ``.../image_rect/compressed``)."""
    return any(name.startswith("image_rect") for name in image_topic.split("/"))


@dataclass(frozen=True, eq=False)
class CameraInfo:
    """One camera's ``sensor_msgs/CameraInfo`` (:func:`camera_info`).

    Attributes:
        where: how errors name it (``--left-info '/x/left/camera_info'``).
        topic: the topic it was read from.
        size: ``(H, W)`` px of the images it describes.
        model: its ``distortion_model`` (``plumb_bob``, ``rational_polynomial``,
            ``equidistant``, ...).
        K: (3, 3) px, the raw camera's intrinsics.
        D: (n,) the distortion coefficients of ``model``.
        R: (3, 3) the rectification: rotates the camera's optical frame into the rectified
            one (identity where the message's is all 0).
        P: (3, 4) px, the rectified projection, from the rectified frame of the pair's left
            camera (the right camera's ``P[0, 3]`` is ``-f B``, B in m); all 0 where not given.
    """

    where: str
    topic: str
    size: tuple[int, int]
    model: str
    K: np.ndarray
    D: np.ndarray
    R: np.ndarray
    P: np.ndarray

    @property
    def undistorted(self) -> bool:
        """``P`` given and ``D`` all 0: images with no distortion left, rectified."""
        return bool(self.P.any()) and not self.D.any()

    def as_yaml(self) -> dict[str, Any]:
        """The fields in ``camera_calibration``'s YAML layout (what
        :func:`lsn.rig.formats.ros_rig` reads)."""
        return {"image_height": self.size[0], "image_width": self.size[1],
                "distortion_model": self.model,
                "camera_matrix": {"data": self.K.ravel().tolist()},
                "distortion_coefficients": {"data": self.D.tolist()},
                "rectification_matrix": {"data": self.R.ravel().tolist()},
                "projection_matrix": {"data": self.P.ravel().tolist()}}


def _numbers(msg: Any, name: str, count: int | None, where: str) -> np.ndarray:
    """The message's array ``name`` (ROS 2's ``k``; ROS 1's ``K``) as float64; ``count``
    numbers unless None."""
    value = getattr(msg, name) if hasattr(msg, name) else getattr(msg, name.upper())
    array = np.asarray(value, np.float64).ravel()
    if (count is not None and array.size != count) or not np.isfinite(array).all():
        raise InputError(f"{where}: expected {count or 'the'} finite numbers in "
                         f"{name.upper()}, got {array.tolist()}")
    return array


def camera_info(msg: Any, topic: str, where: str) -> CameraInfo:
    """The :class:`CameraInfo` of a deserialised ``sensor_msgs/CameraInfo`` (ROS 1 or 2);
    ``where`` names it in errors. Refused: an uncalibrated camera (K all 0), binning or a
    region of interest (K and P are then of another image than the one recorded), an R
    that is no rotation."""
    height, width = int(msg.height), int(msg.width)
    K = _numbers(msg, "k", 9, where).reshape(3, 3)
    if not K.any() or height <= 0 or width <= 0:
        raise InputError(f"{where}: expected a calibrated camera, got K all 0 or a size of "
                         f"{width} x {height} px (an uncalibrated driver's CameraInfo)")
    binning = (int(msg.binning_x), int(msg.binning_y))
    roi = msg.roi
    crop = (int(roi.x_offset), int(roi.y_offset), int(roi.width), int(roi.height))
    if max(binning) > 1 or (crop[2:] != (0, 0) and crop != (0, 0, width, height)):
        raise InputError(f"{where}: expected full images, got binning {binning} and a region "
                         f"of interest (x, y, W, H) {crop}: not read")
    R = _numbers(msg, "r", 9, where).reshape(3, 3)
    if not R.any():
        R = np.eye(3)
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise InputError(f"{where}: expected R a rotation (orthonormal, det +1), got "
                         f"{R.round(6).tolist()}")
    return CameraInfo(where, topic, (height, width), str(msg.distortion_model), K,
                      _numbers(msg, "d", None, where), R,
                      _numbers(msg, "p", 12, where).reshape(3, 4))


def _pose(translation: Any, rotation: Any, where: str) -> np.ndarray:
    """(4, 4) of a ``geometry_msgs/Transform``'s translation (m) and unit quaternion."""
    from scipy.spatial.transform import Rotation

    quaternion = np.array([rotation.x, rotation.y, rotation.z, rotation.w], np.float64)
    offset = np.array([translation.x, translation.y, translation.z], np.float64)
    if not (np.isfinite(quaternion).all() and np.isfinite(offset).all()
            and abs(np.linalg.norm(quaternion) - 1) < 1e-3):
        raise InputError(f"{where}: expected a unit quaternion and a finite translation, got "
                         f"{quaternion.tolist()}, {offset.tolist()}")
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_quat(quaternion).as_matrix()
    pose[:3, 3] = offset
    return pose


@dataclass
class _Samples:
    """A ``/tf`` transform's samples: its parent, stamps (ns) and poses (4, 4)."""

    parent: str
    stamps: list[int] = field(default_factory=list)
    poses: list[np.ndarray] = field(default_factory=list)
    _sorted: tuple[np.ndarray, list[np.ndarray]] | None = field(default=None, repr=False)

    def at(self, stamp: int) -> np.ndarray:
        """The pose at ``stamp`` (ns): interpolated between the samples around it, the
        nearest one outside them."""
        from scipy.spatial.transform import Rotation

        if self._sorted is None or len(self._sorted[1]) != len(self.poses):  # sorted once
            order = np.argsort(self.stamps, kind="stable")
            self._sorted = (np.asarray(self.stamps, np.int64)[order],
                            [self.poses[i] for i in order])
        stamps, poses = self._sorted
        after = int(np.searchsorted(stamps, stamp))
        if after == 0 or after == len(stamps) or stamps[after] == stamp:
            return poses[min(after, len(stamps) - 1)]
        a, b = poses[after - 1], poses[after]
        weight = (stamp - stamps[after - 1]) / (stamps[after] - stamps[after - 1])
        start = Rotation.from_matrix(a[:3, :3])
        turn = (start.inv() * Rotation.from_matrix(b[:3, :3])).as_rotvec()
        pose = np.eye(4)
        pose[:3, :3] = (start * Rotation.from_rotvec(weight * turn)).as_matrix()
        pose[:3, 3] = a[:3, 3] + weight * (b[:3, 3] - a[:3, 3])
        return pose


class TransformTree:
    """The tf tree of a recording (see the module): each child frame's parent and its pose
    ``T_parent_from_child`` there, from ``/tf_static`` (at every time) or ``/tf`` (sampled)."""

    def __init__(self) -> None:
        self._static: dict[str, tuple[str, np.ndarray]] = {}
        self._dynamic: dict[str, _Samples] = {}

    def add(self, parent: str, child: str, pose: np.ndarray, stamp: int, static: bool) -> None:
        """One transform: ``pose`` (4, 4) of ``child`` in ``parent``, at ``stamp`` (ns) for a
        ``/tf`` one (a child given a new parent keeps only the new parent's samples)."""
        parent, child = frame_name(parent), frame_name(child)
        if static:
            self._static[child] = (parent, pose)
            return
        samples = self._dynamic.get(child)
        if samples is None or samples.parent != parent:
            samples = self._dynamic[child] = _Samples(parent)
        samples.stamps.append(int(stamp))
        samples.poses.append(pose)

    @property
    def frames(self) -> list[str]:
        """Every frame named, sorted."""
        edges = [(c, p) for c, (p, _) in self._static.items()]
        edges += [(c, s.parent) for c, s in self._dynamic.items()]
        return sorted({name for edge in edges for name in edge})

    def _parent(self, frame: str) -> str | None:
        if frame in self._static:
            return self._static[frame][0]
        return self._dynamic[frame].parent if frame in self._dynamic else None

    def _up(self, frame: str) -> list[str]:
        """``frame`` and its ancestors, to the root."""
        path = [frame]
        while (parent := self._parent(path[-1])) is not None:
            if parent in path:
                raise InputError(f"tf: the frames {' -> '.join(path + [parent])} form a loop")
            path.append(parent)
        return path

    def chain(self, target: str, source: str) -> list[str] | None:
        """The frames from ``source`` up to the ancestor it shares with ``target`` and down
        to ``target``; None where the two are in separate trees (or not in any)."""
        target, source = frame_name(target), frame_name(source)
        up_source, up_target = self._up(source), self._up(target)
        common = next((f for f in up_source if f in up_target), None)
        if common is None:
            return None
        return (up_source[:up_source.index(common) + 1]
                + up_target[:up_target.index(common)][::-1])

    def _child(self, a: str, b: str) -> str:
        """The child of the transform between neighbours ``a`` and ``b`` of a chain."""
        return a if self._parent(a) == b else b

    def is_static(self, chain: list[str]) -> bool:
        """Whether every transform along ``chain`` (:meth:`chain`) is a ``/tf_static`` one."""
        return all(self._child(a, b) in self._static for a, b in zip(chain, chain[1:]))

    def _pose(self, child: str, stamp: int) -> np.ndarray:
        if child in self._static:
            return self._static[child][1]
        return self._dynamic[child].at(stamp)

    def transform(self, target: str, source: str, stamp: int = 0) -> np.ndarray:
        """``T_target_from_source`` (4, 4) at ``stamp`` (ns), through :meth:`chain`; an error
        where the frames are not connected."""
        chain = self.chain(target, source)
        if chain is None:
            raise InputError(f"tf: no transform from {source!r} to {target!r}")
        out = np.eye(4)
        for a, b in zip(chain, chain[1:]):  # up: T_b_from_a is a's pose; down: its inverse
            pose = self._pose(self._child(a, b), stamp)
            out = (pose if self._child(a, b) == a else np.linalg.inv(pose)) @ out
        return out


@dataclass
class RecordedCalibration:
    """What a bag holds of its calibration (:func:`read_recorded_calibration`).

    Attributes:
        left, right: the cameras' :class:`CameraInfo`; None where the bag has none on the
            topic looked for (``info_topics``).
        info_topics: the two CameraInfo topics read, or looked for.
        info_in_bag: every CameraInfo topic of the bag (for messages).
        image_frame: the left image's header ``frame_id``.
        cloud_frame: the cloud's header ``frame_id``; None without a Lidar topic.
        tree: the transforms of ``/tf_static`` and ``/tf``.
    """

    left: CameraInfo | None
    right: CameraInfo | None
    info_topics: tuple[str, str]
    info_in_bag: list[str]
    image_frame: str
    cloud_frame: str | None
    tree: TransformTree

    def lidar_chain(self) -> list[str]:
        """The frames from the cloud's to the left image's (:meth:`TransformTree.chain`; to
        the body frame where the image's is one, :data:`LINK_TO_OPTICAL` the last step); a
        one-line error naming what is missing."""
        for what, frame in (("cloud's", self.cloud_frame), ("left image's", self.image_frame)):
            if not frame:
                raise InputError(f"--lidar: the {what} header has no frame_id, so tf cannot "
                                 "tell the Lidar -> camera transform; give --lidar-extrinsic "
                                 "FILE")
        chain = self.tree.chain(self.image_frame, self.cloud_frame)
        if chain is None:
            frames = self.tree.frames
            missing = [f for f in (self.cloud_frame, self.image_frame) if f not in frames]
            raise InputError(
                f"--lidar: no transform from the cloud's frame {self.cloud_frame!r} to the "
                f"left image's frame {self.image_frame!r} in the bag's {' or '.join(TF_TOPICS)} "
                + (f"({' and '.join(map(repr, missing))} in none of its transforms; "
                   if missing else "(the two in separate trees; ")
                + (f"its frames: {', '.join(frames[:12])}{', ...' if len(frames) > 12 else ''})"
                   if frames else "it has none)")
                + "; give --lidar-extrinsic FILE (the Lidar -> left camera transform)")
        return chain

    def lidar_to_camera(self, stamp: int) -> np.ndarray:
        """``T_optical_from_cloud`` (4, 4) m at ``stamp`` (ns): the Lidar's points in the left
        camera's optical frame (x right, y down, z forward), along :meth:`lidar_chain` (which
        names what is missing where this would only say that)."""
        transform = self.tree.transform(self.image_frame, self.cloud_frame, stamp)
        if is_optical(self.image_frame):
            return transform
        return np.linalg.inv(LINK_TO_OPTICAL) @ transform


def first_message(reader: Any, topic: str) -> Any:
    """The first message on ``topic``, deserialised."""
    connections = [c for c in reader.connections if c.topic == topic]
    for connection, _, raw in reader.messages(connections) if connections else ():
        return reader.deserialize(raw, connection.msgtype)
    raise InputError(f"bag: topic {topic!r} has no message")


def read_recorded_calibration(bag: str | os.PathLike | OpenBag, left: str, right: str,
                              lidar: str | None = None, *, left_info: str | None = None,
                              right_info: str | None = None,
                              cameras: bool = True) -> RecordedCalibration:
    """The calibration in ``bag`` (see the module) for the image topics ``left``, ``right``
    and the PointCloud2 topic ``lidar``: the CameraInfo on ``left_info`` / ``right_info``
    (None: beside the image topics, :func:`camera_info_topic`; a topic given must hold
    CameraInfo, one looked for may be absent; ``cameras`` False: none read, the cameras'
    calibration is known) and the tf tree. ``bag``: the :class:`lsn.recordings.bag.OpenBag`
    its frames read from (read through its reader: the bag is not opened again), or a
    path (opened for this, then closed)."""
    from lsn.recordings.bag import reading

    try:
        with reading(bag) as reader:
            return _read(reader, left, right, lidar, (left_info, right_info), cameras)
    except InputError:
        raise
    except Exception as error:  # rosbags' own, for a message its definition does not read
        path = getattr(bag, "path", bag)
        raise InputError(f"bag: cannot read the calibration in {str(path)!r} "
                         f"({type(error).__name__}: {error})") from None


def _read(reader: Any, left: str, right: str, lidar: str | None,
          given: tuple[str | None, str | None], cameras: bool) -> RecordedCalibration:
    """:func:`read_recorded_calibration` from an open ``AnyReader``."""
    from lsn.recordings.bag import IMAGE_TYPES

    types = {c.topic: c.msgtype for c in reader.connections}
    in_bag = sorted(t for t, m in types.items() if m == CAMERA_INFO)
    infos, topics = [], []
    for option, image, topic in (("--left-info", left, given[0]),
                                 ("--right-info", right, given[1])):
        looked_for = topic is None
        topic = topic or camera_info_topic(image, types.get(image, IMAGE_TYPES[0]))
        if (not looked_for and topic not in types) or types.get(topic, CAMERA_INFO) != CAMERA_INFO:
            raise InputError(
                f"{option}: topic {topic!r} "
                + (f"is {types[topic]}" if topic in types else "is not in the bag")
                + f"; expected {CAMERA_INFO}. The bag's CameraInfo topics: "
                + (", ".join(in_bag) or "none"))
        topics.append(topic)
        infos.append(camera_info(first_message(reader, topic), topic, f"{option} {topic!r}")
                     if cameras and topic in types else None)
    tree = TransformTree()
    tf = [c for c in reader.connections if c.topic in TF_TOPICS and c.msgtype in TF_TYPES]
    # (rosbags reads every topic when given no connection: hence "if tf")
    for connection, bag_time, raw in reader.messages(tf) if tf else ():
        for t in reader.deserialize(raw, connection.msgtype).transforms:
            stamp = int(t.header.stamp.sec) * 1_000_000_000 + int(t.header.stamp.nanosec)
            where = f"{connection.topic}: {t.header.frame_id!r} -> {t.child_frame_id!r}"
            tree.add(t.header.frame_id, t.child_frame_id,
                     _pose(t.transform.translation, t.transform.rotation, where),
                     stamp if stamp > 0 else bag_time, connection.topic == "/tf_static")
    return RecordedCalibration(
        infos[0], infos[1], (topics[0], topics[1]), in_bag,
        frame_name(first_message(reader, left).header.frame_id),
        None if lidar is None else frame_name(first_message(reader, lidar).header.frame_id), tree)


def rectified_calibration(left: CameraInfo, right: CameraInfo,
                          T_lidar_to_left: np.ndarray | None = None):
    """The :class:`~lsn.data.calibration.Calibration` of rectified images: ``P_left``,
    ``P_right`` their CameraInfo's ``P`` (px), ``R_rect`` the left camera's ``R`` and
    ``T_velo_to_cam`` ``T_lidar_to_left`` (4, 4) m, to the left camera's optical frame
    (identity: no Lidar), ``image_size`` the left CameraInfo's (H, W)."""
    from lsn.data.calibration import Calibration

    for camera in (left, right):
        if not camera.P.any():
            raise InputError(f"{camera.where}: rectified images need the camera's projection "
                             "P, got all 0 (raw images' CameraInfo? then without --rectified "
                             "they are rectified with it)")
    try:
        return Calibration(P_left=left.P, P_right=right.P, R_rect=left.R,
                           T_velo_to_cam=np.eye(4) if T_lidar_to_left is None
                           else T_lidar_to_left, image_size=left.size)
    except InputError as error:
        raise InputError(f"{left.where}, {right.where}: {error}") from None


def camera_info_rig(left: CameraInfo, right: CameraInfo,
                    T_lidar_to_left: np.ndarray | None = None):
    """The :class:`~lsn.rig.Rig` that rectifies raw images with their CameraInfo pair
    (:func:`lsn.rig.formats.ros_rig`: ROS's own rectification ``R``, ``P``), its Lidar at
    ``T_lidar_to_left`` (4, 4) m, to the left camera's optical frame (None: no Lidar)."""
    from lsn.rig.formats import ros_rig

    return ros_rig(left.as_yaml(), right.as_yaml(), left.where, right.where,
                   T_lidar_to_left=T_lidar_to_left)
