"""lsn's results as ROS data: a ROS 2 bag in one mcap file, and the camera_info YAML.

:class:`BagWriter` writes each frame's results, every message stamped with the frame's
header (``stamp`` ns, ``frame_id``), on the topics of :data:`TOPICS`:

- ``/lsn/image_rect``: ``sensor_msgs/Image`` ``rgb8``, the rectified left image;
- ``/lsn/camera_info``: ``sensor_msgs/CameraInfo`` of the rectified left camera
  (:class:`RectifiedCamera`);
- ``/lsn/depth``: ``sensor_msgs/Image`` ``32FC1``, the depth Z in m, NaN = no value (REP 118);
- ``/lsn/disparity``: ``stereo_msgs/DisparityImage``, ``32FC1`` px in ROS's convention
  ``d = D + doffs`` (the principal points' offset taken in, so that ``Z = f t / d``) with lsn's
  disparity D, -1 = no value (below its ``min_disparity`` 0); ``f`` px, ``t`` the baseline m,
  ``max_disparity`` the map's largest;
- ``/lsn/confidence``: ``sensor_msgs/Image`` ``32FC1`` in [0, 1], the probability that the
  disparity is within 3 px (``lsn.fuse``'s); absent where lsn.fuse withholds it;
- ``/lsn/points``: ``sensor_msgs/PointCloud2`` of the fused points, in the rectified left
  camera's frame (x right, y down, z forward, m; as ``stereo_image_proc`` publishes its
  points under the left image's ``frame_id``): float32 ``x, y, z``, ``rgb`` (a float32 holding
  ``0x00RRGGBB``, PCL's packing that RViz and Foxglove colour by) and, where given, float32
  ``confidence``.

The types are ROS 2 Humble's (rosbags' typestore, CDR), the schemas are in the file (``ros2msg``),
so Foxglove opens it as it is and ``ros2 bag play -s mcap OUT.mcap`` plays it (Humble wants
``-s mcap`` for a file without its ``metadata.yaml``; later distributions tell it by the
suffix). Written with ``rosbags`` (``pip install 'lsn[ros]'``) into a temporary bag folder
beside the file, whose mcap is renamed into place when the writer is closed: a reader never
sees half a bag; a killed run's temporary folder is removed by the next run writing that
file (:func:`remove_stale_bags`).

A resumed run keeps the frames of the bag an earlier run left at its file (:class:`EarlierBag`
reads it): :class:`BagWriter` carries the messages of those frames into the new bag as they
are (``earlier``: their serialised bytes, each written among the new frames by its time),
so the bag holds every frame once without the earlier ones being made again; the new bag
replaces the earlier one only when it is whole.

:func:`write_camera_info` writes :class:`RectifiedCamera` as ROS's camera_info YAML (what
``camera_calibration`` writes and ``camera_info_manager`` reads).
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Iterator

import numpy as np

from lsn.errors import InputError

if TYPE_CHECKING:
    from lsn.recordings.bag import OpenBag

TOPICS = {"image": "/lsn/image_rect", "camera_info": "/lsn/camera_info", "depth": "/lsn/depth",
          "disparity": "/lsn/disparity", "confidence": "/lsn/confidence",
          "points": "/lsn/points"}
"""The output bag's topics."""

MSGTYPES = {"image": "sensor_msgs/msg/Image", "camera_info": "sensor_msgs/msg/CameraInfo",
            "depth": "sensor_msgs/msg/Image", "disparity": "stereo_msgs/msg/DisparityImage",
            "confidence": "sensor_msgs/msg/Image", "points": "sensor_msgs/msg/PointCloud2"}
"""The message type on each of :data:`TOPICS`."""

Message = tuple[str, str, int, bytes]
"""A serialised message of a bag: ``(topic, msgtype, bag time ns, CDR bytes)``."""

NO_DISPARITY = -1.0
"""px: a pixel without a disparity in the DisparityImage (below its ``min_disparity``, 0)."""

_SUFFIX = ".bag-tmp"  # the temporary bag folder: .NAME.PID.N.bag-tmp beside the file


def _rosbags_writer():
    """rosbags' ROS 2 writer and Humble's typestore; an error naming the extra without it."""
    try:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise InputError("--out-bag: writing a ROS bag needs rosbags: pip install "
                         "'lsn[ros]'") from None
    return Writer, StoragePlugin.MCAP, get_typestore(Stores.ROS2_HUMBLE)


def check_writable() -> None:
    """Raise the error of :func:`_rosbags_writer` now, before any frame, where rosbags is
    missing."""
    _rosbags_writer()


@dataclass(frozen=True)
class RectifiedCamera:
    """The rectified left camera of a frame: ``height`` x ``width`` px images and ``K``
    (3, 3) px (``fx``, ``fy``, ``cx``, ``cy``). Rectified, it has no distortion (``D`` zero,
    ``plumb_bob``) nor rectifying rotation (``R`` identity), and as the pair's left camera
    its projection ``P`` is ``[K | 0]`` (``Tx = 0``: ROS's left camera; lsn's points are in
    this camera's own frame, KITTI's ``P2`` 4th column, camera 2's offset from camera 0,
    left out)."""

    width: int
    height: int
    K: tuple[tuple[float, float, float], ...]
    name: str = "left"

    @property
    def P(self) -> np.ndarray:
        """(3, 4) px: ``[K | 0]``."""
        return np.hstack([np.asarray(self.K, np.float64), np.zeros((3, 1))])

    def yaml(self) -> str:
        """ROS's camera_info YAML of the camera (``camera_calibration_parsers``' keys)."""
        def matrix(key: str, values, rows: int, cols: int) -> str:
            data = ", ".join(repr(float(v)) for v in np.asarray(values, np.float64).ravel())
            return f"{key}:\n  rows: {rows}\n  cols: {cols}\n  data: [{data}]\n"

        return (f"image_width: {self.width}\nimage_height: {self.height}\n"
                f"camera_name: {self.name}\n" + matrix("camera_matrix", self.K, 3, 3)
                + "distortion_model: plumb_bob\n" + matrix("distortion_coefficients",
                                                           np.zeros(5), 1, 5)
                + matrix("rectification_matrix", np.eye(3), 3, 3)
                + matrix("projection_matrix", self.P, 3, 4))


def write_camera_info(path: str | os.PathLike, camera: RectifiedCamera) -> None:
    """Write ``camera`` as ROS's camera_info YAML (:meth:`RectifiedCamera.yaml`), atomically."""
    from lsn.files import atomic_write_bytes

    atomic_write_bytes(path, camera.yaml().encode())


def header_frame_id(bag: str | os.PathLike | OpenBag, topic: str) -> str:
    """The ``frame_id`` of the first message on ``topic`` in ``bag`` (the left image's: what
    the output bag's messages are stamped with): an :class:`lsn.recordings.bag.OpenBag`
    (read through its reader), or a path."""
    from lsn.recordings.bag import reading
    from lsn.recordings.calibration import first_message, frame_name

    with reading(bag) as reader:
        return frame_name(first_message(reader, topic).header.frame_id)


def remove_stale_bags(path: str | os.PathLike) -> list[Path]:
    """Remove the temporary bag folders that a :class:`BagWriter` for ``path`` left when its
    process was killed (``.NAME.PID.N.bag-tmp`` beside it, ``PID`` gone); return them."""
    from lsn.files import process_alive

    path = Path(path)
    removed = []
    for folder in path.parent.glob(f".{path.name}.*{_SUFFIX}"):
        pid = folder.name[len(path.name) + 2:-len(_SUFFIX)].split(".")[0]
        if folder.is_dir() and pid.isdigit() and not process_alive(int(pid)):
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
    return removed


class EarlierBag:
    """A bag that :class:`BagWriter` wrote (an earlier run's, at the file a resumed run
    writes again), read to carry its frames into the new one (see the module): a context
    manager, or :meth:`close`. Each message's bag time is its frame's stamp, ns.

    Raises:
        InputError: the file is not a bag rosbags reads, or has a topic that is not one of
            :data:`TOPICS` with its type (:data:`MSGTYPES`).
    """

    def __init__(self, path: str | os.PathLike) -> None:
        from lsn.recordings.bag import _rosbags

        self.path = Path(path)
        self._reader = None
        try:
            reader = _rosbags()([self.path])
            reader.open()
        except InputError:
            raise
        except Exception as error:  # rosbags' own, for a file that is not a bag
            raise InputError(f"{str(self.path)!r} is not a ROS 2 bag ({type(error).__name__}: "
                             f"{error})") from None
        self._reader = reader
        wanted = {TOPICS[part]: MSGTYPES[part] for part in TOPICS}
        foreign = [f"{c.topic} ({c.msgtype})" for c in self._reader.connections
                   if wanted.get(c.topic) != c.msgtype]
        if foreign:
            self.close()
            raise InputError(f"{str(self.path)!r} is not a bag of lsn infer --out-bag: it has "
                             + ", ".join(foreign))

    def images(self) -> Iterator[tuple[int, np.ndarray]]:
        """``(stamp ns, H x W x 3 uint8)`` of each rectified left image (the image topic's
        ``rgb8``, one a frame), in the order of their stamps."""
        connections = [c for c in self._reader.connections if c.topic == TOPICS["image"]]
        for connection, stamp, raw in self._reader.messages(connections) if connections else ():
            msg = self._reader.deserialize(raw, connection.msgtype)
            if msg.encoding != "rgb8" or msg.step != 3 * msg.width:
                raise InputError(f"{str(self.path)!r}: the image at stamp {stamp} ns is "
                                 f"{msg.encoding} of {msg.step} bytes a row, not lsn's rgb8")
            yield stamp, np.asarray(msg.data, np.uint8).reshape(msg.height, msg.width, 3)

    def messages(self, stamps: set[int]) -> Iterator[Message]:
        """The messages of the frames stamped ``stamps`` (ns), every topic's, in the order of
        their bag times (what :class:`BagWriter`'s ``earlier`` takes); the bag is closed once
        they are all read, or this generator is."""
        try:
            for connection, time, raw in self._reader.messages():
                if time in stamps:
                    yield connection.topic, connection.msgtype, time, bytes(raw)
        finally:
            self.close()

    def close(self) -> None:
        """Close the bag (again: nothing)."""
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def __enter__(self) -> "EarlierBag":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _rgb(colors: np.ndarray) -> np.ndarray:
    """uint8 ``(N, 3)`` RGB as PCL's packed ``rgb``: uint32 ``(N,)`` of ``0x00RRGGBB``, the
    bits of the float32 field."""
    c = colors.astype(np.uint32)
    return (c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]


class BagWriter:
    """A ROS 2 bag being written (see the module): :meth:`write_frame` for each frame, in
    the order of their stamps, then :meth:`close` puts the file at ``path`` (a ``.mcap``).

    Args:
        path: the mcap file to write (one there is replaced when the writer is closed).
        frame_id: the ``frame_id`` of every message's header (the rectified left camera's).
        earlier: messages to carry into the bag as they are (:data:`Message`, in the order
            of their bag times: :meth:`EarlierBag.messages`), each written before the first
            frame stamped after it, those left when the writer is closed.

    Attributes:
        frames: the frames in the bag so far (messages on :data:`TOPICS`' image topic, one
            a frame), those carried included; ``topics``: its topics so far.
    """

    def __init__(self, path: str | os.PathLike, frame_id: str,
                 earlier: Iterable[Message] = ()) -> None:
        Writer, mcap, self._types = _rosbags_writer()
        self.path = Path(path)
        self.frame_id = frame_id
        self.frames = 0
        self.topics: set[str] = set()
        self._earlier = iter(earlier)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for n in range(1000):  # a free name: a failed writer of this process keeps its own
            self._folder = self.path.parent / f".{self.path.name}.{os.getpid()}.{n}{_SUFFIX}"
            if not self._folder.exists():
                break
        self._writer = Writer(self._folder, version=9, storage_plugin=mcap)
        self._writer.open()
        self._connections: dict[str, Any] = {}
        self._next: Message | None = next(self._earlier, None)  # the earlier one to write next

    def _put(self, topic: str, msgtype: str, stamp: int, data: bytes) -> None:
        """Write one serialised message at bag time ``stamp`` ns."""
        if topic not in self._connections:
            self._connections[topic] = self._writer.add_connection(topic, msgtype,
                                                                   typestore=self._types)
            self.topics.add(topic)
        self._writer.write(self._connections[topic], stamp, data)
        if topic == TOPICS["image"]:
            self.frames += 1

    def _write(self, part: str, stamp: int, message: Any) -> None:
        """Write ``message`` on the topic of ``part`` (a key of :data:`TOPICS`)."""
        self._put(TOPICS[part], MSGTYPES[part], stamp,
                  self._types.serialize_cdr(message, MSGTYPES[part]))

    def _carry(self, before: int | None) -> None:
        """Write the earlier messages whose bag time is before ``before`` ns (None: all)."""
        while self._next is not None and (before is None or self._next[2] < before):
            self._put(*self._next)
            self._next = next(self._earlier, None)

    def _image(self, header: Any, pixels: np.ndarray, encoding: str) -> Any:
        """A ``sensor_msgs/Image`` of ``(H, W)`` float32 (``32FC1``) or ``(H, W, 3)`` uint8
        (``rgb8``), little-endian, rows unpadded."""
        height, width = pixels.shape[:2]
        data = np.ascontiguousarray(pixels, pixels.dtype.newbyteorder("<")).view(np.uint8)
        return self._types.types["sensor_msgs/msg/Image"](
            header=header, height=height, width=width, encoding=encoding, is_bigendian=0,
            step=data.size // height, data=data.reshape(-1))

    def write_frame(self, stamp: int, camera: RectifiedCamera, *, image: np.ndarray,
                    depth: np.ndarray, disparity: np.ndarray, focal: float, baseline: float,
                    doffs: float, confidence: np.ndarray | None, points: np.ndarray,
                    colors: np.ndarray, point_confidence: np.ndarray | None) -> None:
        """Write one frame's messages (see the module), stamped ``stamp`` (ns).

        Args:
            camera: the rectified left camera, of the maps' size.
            image: uint8 ``(H, W, 3)``, the rectified left image.
            depth: ``(H, W)`` m, 0 = no value.
            disparity: ``(H, W)`` px, lsn's D (``x_left - x_right``), 0 = no value.
            focal, baseline, doffs: px, m, px (``Z = f B / (D + doffs)``).
            confidence: ``(H, W)`` in [0, 1] of the disparity, or None (no confidence topic).
            points: ``(N, 3)`` m in the rectified left camera's frame; ``colors`` uint8
                ``(N, 3)`` RGB and ``point_confidence`` ``(N,)`` (or None: no such field)
                of each.
        """
        self._carry(stamp)
        t = self._types.types
        sec, nanosec = divmod(int(stamp), 1_000_000_000)
        header = t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
            frame_id=self.frame_id)
        height, width = depth.shape
        roi = t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=height,
                                                     width=width, do_rectify=False)
        self._write("image", stamp, self._image(header, image, "rgb8"))
        self._write("camera_info", stamp, t["sensor_msgs/msg/CameraInfo"](
            header=header, height=camera.height, width=camera.width,
            distortion_model="plumb_bob", d=np.zeros(5),
            k=np.asarray(camera.K, np.float64).ravel(), r=np.eye(3).ravel(),
            p=camera.P.ravel(), binning_x=0, binning_y=0, roi=roi))
        self._write("depth", stamp, self._image(
            header, np.where(depth > 0, depth, np.nan).astype(np.float32), "32FC1"))
        valid = (disparity > 0) & (depth > 0)
        shifted = np.where(valid, disparity + doffs, NO_DISPARITY).astype(np.float32)
        self._write("disparity", stamp, t["stereo_msgs/msg/DisparityImage"](
            header=header, image=self._image(header, shifted, "32FC1"), f=float(focal),
            t=float(baseline), valid_window=roi, min_disparity=0.0,
            max_disparity=float(shifted.max(initial=0.0)), delta_d=0.0))
        if confidence is not None:
            self._write("confidence", stamp,
                        self._image(header, confidence.astype(np.float32), "32FC1"))
        self._write("points", stamp, self._cloud(header, points, colors, point_confidence))

    def _cloud(self, header: Any, points: np.ndarray, colors: np.ndarray,
               confidence: np.ndarray | None) -> Any:
        """A ``sensor_msgs/PointCloud2`` (unorganised, dense) of the points (see the module)."""
        t = self._types.types
        names = ["x", "y", "z", "rgb"] + ([] if confidence is None else ["confidence"])
        rows = np.zeros(len(points), [(n, "<u4" if n == "rgb" else "<f4") for n in names])
        for axis, name in enumerate("xyz"):
            rows[name] = points[:, axis]
        rows["rgb"] = _rgb(colors)
        if confidence is not None:
            rows["confidence"] = confidence
        fields = [t["sensor_msgs/msg/PointField"](name=name, offset=4 * i, datatype=7, count=1)
                  for i, name in enumerate(names)]  # datatype 7: FLOAT32, rgb's bits too
        step = rows.dtype.itemsize
        return t["sensor_msgs/msg/PointCloud2"](
            header=header, height=1, width=len(rows), fields=fields, is_bigendian=False,
            point_step=step, row_step=step * len(rows), data=rows.view(np.uint8),
            is_dense=True)

    def close(self) -> None:
        """Write the earlier messages left, finish the bag and rename its mcap to ``path``
        (fsynced first: whole or absent)."""
        self._carry(None)
        self._writer.close()
        written = self._folder / f"{self._folder.name}.mcap"
        with open(written, "rb+") as handle:
            os.fsync(handle.fileno())
        os.replace(written, self.path)
        shutil.rmtree(self._folder, ignore_errors=True)
