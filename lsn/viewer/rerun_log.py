"""Log frames of depth, confidence, Lidar points and fused points to Rerun (``rerun-sdk``,
the ``view`` extra), on a timeline.

The entities (:data:`ENTITIES`), in the rectified left camera's frame (x right, y down, z
forward, metres: ``world`` is logged as Rerun's ``RDF``)::

    world/camera/image             rr.Pinhole: K (3, 3) px and the images' size
    world/camera/image/rgb         rr.Image: the rectified left image, H x W x 3 uint8
    world/camera/image/depth       rr.DepthImage, meter=1: H x W float32 m, 0 = no value
                                   (Rerun back-projects it through the pinhole)
    world/camera/image/confidence  rr.Image, grey: H x W float32 in [0, 1]
    world/camera/image/lidar/kept  rr.Points2D: the Lidar points lsn.fuse kept, green, at
                                   their pixels' centres (Rerun's image coordinates: a
                                   pixel (u, v) spans [u, u + 1) x [v, v + 1))
    world/camera/image/lidar/dropped  rr.Points2D: those it dropped, red
    world/lidar/kept               rr.Points3D: the kept Lidar points, N x 3 m, green
    world/lidar/dropped            rr.Points3D: the dropped ones, red
    world/points                   rr.Points3D: the fused points, N x 3 m, their colours
                                   N x 3 uint8 (in another frame than the rectified camera's,
                                   --points-frame camera|lidar: FRAME/points, a 3D space of
                                   its own)
    previews/disparity             rr.Image: the colour preview of the disparity

Every frame is logged at its index on the ``frame`` timeline and, where it has one (a
recording's left image stamp), at its time on ``stamp``. A frame's missing parts (no
camera, no confidence, no cloud, no Lidar) are not logged; a frame with Lidar points logs
both sets, an empty one too (so that the last frame's do not stay in view), in 3D where the
file holds the points (:func:`lidar_logs` gathers them). The frames of one of several
recordings (:attr:`ViewFrame.recording`) have their entities under ``RECORDING/``
(``RECORDING/world/...``), a 3D space each: recordings at the same times do not overwrite
each other.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from lsn.errors import InputError

ENTITIES = {
    "pinhole": "world/camera/image",
    "rgb": "world/camera/image/rgb",
    "depth": "world/camera/image/depth",
    "confidence": "world/camera/image/confidence",
    "lidar_kept_image": "world/camera/image/lidar/kept",
    "lidar_dropped_image": "world/camera/image/lidar/dropped",
    "lidar_kept": "world/lidar/kept",
    "lidar_dropped": "world/lidar/dropped",
    "points": "world/points",
    "disparity_color": "previews/disparity",
}
"""What each part of a frame is logged as (see the module)."""

INSTALL = "pip install 'lsn[view]'"

KEPT_COLOR = (0, 200, 0)
"""uint8 RGB of the Lidar points lsn.fuse kept: green."""

DROPPED_COLOR = (230, 0, 0)
"""uint8 RGB of the Lidar points it dropped: red."""


@dataclass
class ViewFrame:
    """One frame to log; every part after ``index`` may be None (not logged).

    ``name``: the frame's name; ``index``: its place on the ``frame`` timeline;
    ``recording``: the recording it is of where a folder holds several (its entities'
    root), else None; ``stamp``: its time, ns since the epoch (a recording's frames);
    ``image``: the rectified left image, H x W x 3 uint8; ``K``: (3, 3) px and ``size``
    ``(width, height)`` px of its camera; ``depth``: H x W float32 m (0 or NaN = no value);
    ``confidence``: H x W float32 in [0, 1]; ``points``: N x 3 float m and ``colors``:
    N x 3 uint8; ``points_frame``: the points' frame (``"rectified"``: the camera's);
    ``disparity_color``: the preview, any size x 3 uint8; ``lidar``: the Lidar points of
    ``lidar/NAME.npz`` (:mod:`lsn.commands.outputs`: ``pixels`` M x 2 int (u, v) px,
    ``kept`` M bool, ``points`` M x 3 m or absent)."""

    name: str
    index: int
    recording: str | None = None
    stamp: int | None = None
    image: np.ndarray | None = None
    K: np.ndarray | None = None
    size: tuple[int, int] | None = None
    depth: np.ndarray | None = None
    confidence: np.ndarray | None = None
    points: np.ndarray | None = None
    colors: np.ndarray | None = None
    points_frame: str = "rectified"
    disparity_color: np.ndarray | None = None
    lidar: dict[str, np.ndarray] | None = None


def lidar_logs(frame: ViewFrame) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """What is logged of ``frame``'s Lidar points, ``{part of ENTITIES: (positions,
    colours)}``: the points lsn.fuse kept (green, :data:`KEPT_COLOR`) and dropped (red,
    :data:`DROPPED_COLOR`) in the image, positions (N, 2) float32 px at their pixels'
    centres (u + 0.5, v + 0.5), and, where the file holds the points, in 3D, (N, 3) float32
    m in the rectified camera's frame (a point without a depth, NaN, left out); colours
    (N, 3) uint8. Each set is there even when empty; {} without Lidar points."""
    if frame.lidar is None:
        return {}
    kept = np.asarray(frame.lidar["kept"], bool)
    pixels = np.asarray(frame.lidar["pixels"], np.float32) + np.float32(0.5)
    points = frame.lidar.get("points")
    out = {}
    for name, chosen, color in (("kept", kept, KEPT_COLOR), ("dropped", ~kept, DROPPED_COLOR)):
        out[f"lidar_{name}_image"] = _coloured(pixels[chosen], color)
        if points is not None:
            placed = chosen & np.isfinite(points).all(axis=1)
            out[f"lidar_{name}"] = _coloured(np.asarray(points, np.float32)[placed], color)
    return out


def _coloured(positions: np.ndarray, color: tuple[int, int, int]
              ) -> tuple[np.ndarray, np.ndarray]:
    """``positions`` (N, 2|3) with ``color`` for each, (N, 3) uint8."""
    return positions, np.tile(np.array(color, np.uint8), (len(positions), 1))


def import_rerun() -> Any:
    """The ``rerun`` module, else an InputError saying how to install it."""
    try:
        import rerun
    except ImportError:
        raise InputError(f"showing frames in Rerun needs rerun-sdk: {INSTALL}") from None
    return rerun


def recording(save: str | Path | None, app_id: str = "lsn") -> Any:
    """A Rerun recording stream: written to the ``.rrd`` file ``save``, or, with None, sent
    to a Rerun viewer it starts (``rerun``, installed with rerun-sdk); on Linux without a
    display (neither ``DISPLAY`` nor ``WAYLAND_DISPLAY`` set) that is refused, naming
    ``--save``."""
    rr = import_rerun()
    if (save is None and sys.platform.startswith("linux")
            and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))):
        raise InputError("--save: no display here (DISPLAY and WAYLAND_DISPLAY unset) for the "
                         "Rerun viewer: give --save FILE.rrd and open it with rerun elsewhere")
    stream = rr.RecordingStream(app_id)
    if save is not None:
        stream.save(str(save))
    else:
        stream.spawn()
    return stream


def _root(rr: Any, frame: ViewFrame) -> str:
    """The prefix of ``frame``'s entity paths: ``RECORDING/`` (escaped), or none."""
    return "" if frame.recording is None else rr.escape_entity_path_part(frame.recording) + "/"


def _log_frame(stream: Any, rr: Any, frame: ViewFrame) -> None:
    root = _root(rr, frame)
    stream.set_time("frame", sequence=frame.index)
    if frame.stamp is not None:
        stream.set_time("stamp", timestamp=np.datetime64(frame.stamp, "ns"))
    if frame.K is not None and frame.size is not None:
        stream.log(root + ENTITIES["pinhole"],
                   rr.Pinhole(image_from_camera=np.asarray(frame.K), resolution=list(frame.size)))
    if frame.image is not None:
        stream.log(root + ENTITIES["rgb"], rr.Image(frame.image))
    if frame.depth is not None:
        depth = np.nan_to_num(np.asarray(frame.depth, np.float32), nan=0.0)
        stream.log(root + ENTITIES["depth"], rr.DepthImage(depth, meter=1.0))
    if frame.confidence is not None:
        stream.log(root + ENTITIES["confidence"],
                   rr.Image(np.asarray(frame.confidence, np.float32), color_model="L"))
    for part, (positions, colors) in lidar_logs(frame).items():
        points = rr.Points2D if positions.shape[1] == 2 else rr.Points3D
        stream.log(root + ENTITIES[part], points(positions, colors=colors))
    if frame.points is not None:
        entity = (ENTITIES["points"] if frame.points_frame == "rectified"
                  else f"{frame.points_frame}/points")
        stream.log(root + entity, rr.Points3D(frame.points, colors=frame.colors))
    if frame.disparity_color is not None:
        stream.log(root + ENTITIES["disparity_color"], rr.Image(frame.disparity_color))


def log_frames(frames: Iterable[ViewFrame], save: str | Path | None = None) -> int:
    """Log ``frames`` (:class:`ViewFrame`, in their timeline's order) to a new Rerun
    recording (:func:`recording`: the file ``save``, or a viewer it starts); return how many
    were logged. The file is whole when this returns."""
    rr = import_rerun()
    stream = recording(save)
    roots: set[str] = set()
    count = 0
    for frame in frames:
        root = _root(rr, frame)
        if root not in roots:
            stream.log(root + "world", rr.ViewCoordinates.RDF, static=True)
            roots.add(root)
        _log_frame(stream, rr, frame)
        count += 1
    try:
        stream.flush()
    except RuntimeError as error:  # rerun's: the viewer it started did not answer
        raise InputError(f"the Rerun viewer did not take the frames ({error}); --save "
                         "FILE.rrd writes them to a file instead") from None
    if save is not None:
        stream.disconnect()  # closes the file
    return count
