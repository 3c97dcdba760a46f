"""The frames of a ROS bag: left and right images and the Lidar scan nearest in time.

:func:`bag_frames` reads the bag's three topics once for their header stamps (the sensor's
time, read from the serialised bytes without decoding the images; the bag's receive time
where a stamp is 0) and pairs them:

- each left image with the right image nearest in time, if within ``pair_tolerance`` (s;
  a hardware-synchronised pair shares its stamp), each right image used once;
- each pair with the scan nearest to the left image's stamp, if within ``scan_tolerance``
  (s; half a sweep of a 10 Hz Lidar by default).

Stamps are integer nanoseconds throughout (``sec * 10**9 + nanosec``, as the header holds
them): a float of seconds since 1970 keeps only about 0.2 us, so the pairing compares
integers and the tolerances are turned into ns once.

Left images without a right partner and pairs without a scan are dropped and counted
(:class:`Pairing`). A :class:`BagFrame` reads and decodes its three messages when
:meth:`BagFrame.load` is called, so a long recording is never held in memory; its ``name`` is
the left stamp in nanoseconds, exactly (sortable, unique: what ``lsn infer`` names its outputs
by, and resumes by).

The bag is opened once (:class:`OpenBag`): the reader that paired the stamps stays open and
every frame of :func:`bag_frames` reads its messages from it (seeking to their bag time), so a
process opens and indexes each bag once; :meth:`OpenBag.close` closes it. What else reads the
bag (its calibration, :func:`lsn.recordings.calibration.read_recorded_calibration`; the
left image's ``frame_id``, :func:`lsn.recordings.writer.header_frame_id`) is given that
:class:`OpenBag` and reads through its reader (:func:`reading`).
"""

from __future__ import annotations

import os
import threading
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, NamedTuple

import numpy as np

from lsn.errors import InputError

PAIR_TOLERANCE = 0.01
"""s: the most a right image's stamp may differ from its left image's."""

SCAN_TOLERANCE = 0.05
"""s: the most a scan's stamp may differ from its pair's (half a 10 Hz sweep)."""

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
CLOUD_TYPES = ("sensor_msgs/msg/PointCloud2",)


def _rosbags():
    try:
        from rosbags.highlevel import AnyReader
    except ImportError:
        raise InputError("bag: reading ROS bags needs rosbags: pip install 'lsn[ros]'") from None
    return AnyReader


@dataclass
class Pairing:
    """What :func:`bag_frames` matched and dropped."""

    left: int = 0             # left images in the bag
    right: int = 0
    scans: int = 0
    no_right: int = 0         # left images without a right one within the tolerance
    no_scan: int = 0          # pairs without a scan within the tolerance

    def __str__(self) -> str:
        text = (f"{self.left} left, {self.right} right images, {self.scans} scans; dropped "
                f"{self.no_right} left images without a right one")
        return text + (f", {self.no_scan} pairs without a scan" if self.scans else "")


class BagImages(NamedTuple):
    """What :meth:`BagFrame.read` gives: the pair as float32 (H, W, 3) RGB in [0, 1], the scan
    (N, 3|4) float32 in the Lidar's frame (None without a Lidar topic), and the bits the
    16-bit images were scaled by (``value / (2**bit_depth - 1)``; None: 8-bit images)."""

    left: np.ndarray
    right: np.ndarray
    scan: np.ndarray | None
    bit_depth: int | None


@dataclass
class BagFrame:
    """One frame of a bag: its messages' (topic, bag time ns) and its header stamps, ns."""

    name: str
    path: Path
    left: tuple[str, int]
    right: tuple[str, int]
    scan: tuple[str, int] | None = None
    stamps: dict[str, int] = field(default_factory=dict)
    opened: "OpenBag | None" = field(default=None, repr=False, compare=False)
    """The open bag it reads from (:func:`bag_frames`' own); None: opened for each read."""

    def load(self, bit_depth: int | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``(left, right, scan)`` of :meth:`read` (what ``lsn.commands.frames.Frame.source``
        gives)."""
        return self.read(bit_depth)[:3]

    def read(self, bit_depth: int | None = None) -> BagImages:
        """Read and decode the frame's messages (:class:`BagImages`). 16-bit images (mono16,
        rgb16, 16-bit Bayer, 16-bit PNG) are divided by ``2**bit_depth - 1``; ``bit_depth``
        None: the fewest bits (8 at least) that hold the pair's largest value, the same for
        both images (a 12-bit camera's 4095: 12) (:func:`lsn.recordings.messages.to_unit`)."""
        from lsn.recordings.messages import (decode_compressed, decode_image,
                                             decode_pointcloud2, to_unit)

        wanted = [self.left, self.right] + ([self.scan] if self.scan else [])
        if self.opened is not None:
            found = self.opened.read(wanted)
        else:
            with OpenBag(self.path) as bag:
                found = bag.read(wanted)
        out = []
        for topic, time in wanted:
            msgtype, msg = found[(topic, time)]
            if msgtype == "sensor_msgs/msg/CompressedImage":
                out.append(decode_compressed(msg, topic))
            elif msgtype == "sensor_msgs/msg/Image":
                out.append(decode_image(msg, topic))
            else:
                out.append(decode_pointcloud2(msg, topic))
        (left, right), bits = to_unit(out[:2], bit_depth, (self.left[0], self.right[0]))
        return BagImages(left, right, out[2] if self.scan else None, bits)


class OpenBag:
    """The bag at ``path``, opened once (on first use) and kept open for the messages its
    frames read, from any thread (one read at a time: a lock guards the reader, which holds
    one file handle or database connection); a context manager, or :meth:`close`."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self._reader = None
        self.lock = threading.Lock()
        """Held while the reader is used (:meth:`read`, :meth:`close`, a caller of
        :meth:`reader`)."""

    def reader(self):
        """The open ``rosbags.highlevel.AnyReader`` (opened here the first time); use it
        holding :attr:`lock`."""
        if self._reader is None:
            reader = _rosbags()([self.path])
            reader.open()
            self._reader = reader
        return self._reader

    def read(self, wanted: list[tuple[str, int]]) -> dict:
        """(topic, bag time ns) -> (msgtype, deserialised message) of the ``wanted``
        messages; an InputError naming those that are not in the bag."""
        out = {}
        with self.lock:
            reader = self.reader()
            for topic, time in wanted:
                connections = [c for c in reader.connections if c.topic == topic]
                for connection, stamp, raw in reader.messages(connections, start=time,
                                                              stop=time + 1):
                    out[(topic, stamp)] = (connection.msgtype,
                                           reader.deserialize(raw, connection.msgtype))
        missing = [w for w in wanted if w not in out]
        if missing:
            raise InputError(f"bag: {str(self.path)!r}: messages {missing} (topic, time ns) "
                             "are gone")
        return out

    def close(self) -> None:
        """Close the reader (a later read opens it again)."""
        with self.lock:
            if self._reader is not None:
                self._reader.close()
                self._reader = None

    def __enter__(self) -> "OpenBag":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@contextmanager
def reading(bag: str | os.PathLike | OpenBag) -> Iterator[Any]:
    """The open ``rosbags.highlevel.AnyReader`` of ``bag``: an :class:`OpenBag`'s own, used
    holding its lock and left open, or that of a path, opened here and closed after."""
    opened = bag if isinstance(bag, OpenBag) else OpenBag(bag)
    try:
        with opened.lock:
            yield opened.reader()
    finally:
        if opened is not bag:
            opened.close()


def _stamp(raw: bytes | memoryview, ros2: bool, bag_time: int) -> int:
    """The header stamp in integer ns, read from the serialised message without decoding it
    (every message read here starts with a ``std_msgs/Header``: ROS 2's CDR, after its 4-byte
    encapsulation header, holds ``int32 sec, uint32 nanosec``, in the byte order its second
    byte names; ROS 1 holds ``uint32 seq, uint32 secs, uint32 nsecs``, little-endian), or the
    bag's receive time (ns) where the stamp is not positive."""
    raw = memoryview(raw)
    order = ("<" if raw[1] & 1 else ">") if ros2 else "<"
    sec = int(np.frombuffer(raw[4:8], np.dtype(order + ("i4" if ros2 else "u4")))[0])
    nanosec = int(np.frombuffer(raw[8:12], np.dtype(order + "u4"))[0])
    stamp = sec * 1_000_000_000 + nanosec
    return stamp if stamp > 0 else int(bag_time)


def _nanoseconds(seconds: float, name: str) -> int:
    """A tolerance in s as integer ns (an error naming it unless finite and >= 0)."""
    try:
        value = float(seconds)
    except (TypeError, ValueError):
        value = float("nan")
    if not (np.isfinite(value) and value >= 0):
        raise InputError(f"{name}: expected a tolerance >= 0 in s, got {seconds!r}")
    return round(value * 1e9)


def bag_frames(path: str | os.PathLike, left: str, right: str, lidar: str | None = None, *,
               pair_tolerance: float = PAIR_TOLERANCE, scan_tolerance: float = SCAN_TOLERANCE
               ) -> tuple[list[BagFrame], Pairing]:
    """The frames of the bag at ``path`` (a ROS 1 ``.bag`` file or a ROS 2 bag folder, sqlite3
    or mcap) on the topics ``left``, ``right`` (Image or CompressedImage) and ``lidar``
    (PointCloud2; None: no Lidar), and what was dropped (see the module). ``pair_tolerance``
    and ``scan_tolerance`` are in s (compared as integer ns). The frames read from the bag
    opened here, left open (:attr:`BagFrame.opened`: close it when done)."""
    pair_ns = _nanoseconds(pair_tolerance, "pair_tolerance")
    scan_ns = _nanoseconds(scan_tolerance, "scan_tolerance")
    path = Path(path)
    if not path.exists():
        raise InputError(f"bag: expected a ROS bag (a .bag file or a ROS 2 bag folder), got "
                         f"{str(path)!r} (not found)")
    topics = {"left": left, "right": right, **({"lidar": lidar} if lidar else {})}
    times: dict[str, list[tuple[int, int]]] = {role: [] for role in topics}  # (stamp, bag) ns
    opened = OpenBag(path)
    try:
        with opened.lock:
            reader = opened.reader()
            available = {c.topic: c.msgtype for c in reader.connections}
            for role, topic in topics.items():
                kinds = CLOUD_TYPES if role == "lidar" else IMAGE_TYPES
                if available.get(topic) not in kinds:
                    raise InputError(
                        f"--{role}: topic {topic!r} " + (
                            f"is {available[topic]}" if topic in available else "is not in the bag")
                        + f"; expected {' or '.join(kinds)}. The bag has: "
                        + ", ".join(f"{t} ({m})" for t, m in sorted(available.items())))
            wanted = [c for c in reader.connections if c.topic in topics.values()]
            role_of = {topic: role for role, topic in topics.items()}
            for connection, bag_time, raw in reader.messages(wanted):
                times[role_of[connection.topic]].append((_stamp(raw, reader.is2, bag_time),
                                                         bag_time))
    except InputError:
        opened.close()
        raise
    except Exception as error:  # rosbags' own errors for a damaged or foreign file
        opened.close()
        raise InputError(f"bag: cannot read {str(path)!r} as a ROS bag ({type(error).__name__}: "
                         f"{error})") from None
    report = Pairing(len(times["left"]), len(times["right"]), len(times.get("lidar", [])))
    rights = sorted(times["right"])
    used = np.zeros(len(rights), bool)
    right_stamps = np.array([s for s, _ in rights], np.int64)
    scans = sorted(times.get("lidar", []))
    scan_stamps = np.array([s for s, _ in scans], np.int64)
    unusable = np.iinfo(np.int64).max
    frames = []
    for stamp, bag_time in sorted(times["left"]):
        gaps = np.where(used, unusable, np.abs(right_stamps - stamp))
        if not gaps.size or gaps.min() > pair_ns:
            report.no_right += 1
            continue
        index = int(gaps.argmin())
        used[index] = True
        frame = BagFrame(str(stamp), path, (left, bag_time), (right, rights[index][1]),
                         stamps={"left": stamp, "right": rights[index][0]}, opened=opened)
        if lidar:
            gaps = np.abs(scan_stamps - stamp)
            if not gaps.size or gaps.min() > scan_ns:
                report.no_scan += 1
                continue
            nearest = int(gaps.argmin())
            frame.scan = (lidar, scans[nearest][1])
            frame.stamps["lidar"] = scans[nearest][0]
        frames.append(frame)
    return frames, report
