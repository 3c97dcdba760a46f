"""What ``lsn infer`` writes for a frame (see :mod:`lsn.commands.infer` for the layout), each
file atomically, whether a frame's outputs are complete (to resume a run), and the output
folder of a run (:class:`OutputFolder`: its manifest, camera_info.yaml, the ``--out-bag``
bag, which a resumed run carries the frames done before into: :meth:`OutputFolder.undone`).

``lidar/NAME.npz``, where lsn.fuse had Lidar points (:class:`lsn.pipeline.fusion.FuseResult`'s
``lidar_left``, ``kept_left``): the points as the fusion saw them in the left view, and
whether it kept each, as NumPy arrays (``np.load``; :func:`read_lidar_points` gives them
back exactly as written), one row a point, in row-major pixel order::

    pixels     (N, 2) int32    (u, v): the column and row of the point's pixel, px of the
                               input's size (as disparity/)
    disparity  (N,) float32    px, the Lidar's disparity there
    kept       (N,) bool       kept by lsn.fuse's Verify test against the network's
                               prediction (|D - D_lidar| within the model's filter); False:
                               dropped
    points     (N, 3) float32  where the camera is known: m, in the rectified left camera's
                               frame (x right, y down, z forward; Z = f B / (D + doffs),
                               X = (u - cx) Z / f, Y = (v - cy) Z / f), NaN where
                               D + doffs <= 0
"""

from __future__ import annotations

import argparse
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from lsn.commands import UsageError
from lsn.commands.frames import Frame
from lsn.commands.manifest import Manifest
from lsn.io import MM_PNG_MAX, PNG_MAX, write_depth_mm_png, write_depth_png, write_depth_tiff
from lsn.metrics import MAX_DEPTH

CAMERA_INFO = "camera_info.yaml"
"""The output folder's rectified left camera, ROS's camera_info YAML."""

FILE_FRAME_ID = "lsn_left_rect"
"""The ``frame_id`` of the ``--out-bag`` messages of frames read from files (a recording's
carry its left image's): the rectified left camera's optical frame."""

FILE_PERIOD = 100_000_000
"""ns between the ``--out-bag`` stamps of frames read from files (which have no time): the
frame's index at 10 Hz."""


@dataclass(frozen=True)
class DepthFormat:
    """How ``depth/`` and ``depth_sigma/`` are written (``--depth-format``): the files'
    suffix, the farthest depth they hold (m; None: any), what holds it (for messages) and
    the writer (metres, 0 = no value)."""

    suffix: str
    limit: float | None
    holds: str
    write: Callable[[Path, object], None]


DEPTH_FORMATS = {
    "kitti": DepthFormat(".png", PNG_MAX, "a KITTI depth PNG (m x 256 in 16 bits)",
                         write_depth_png),
    "mm16": DepthFormat(".png", MM_PNG_MAX, "a 16UC1 depth PNG (mm in 16 bits)",
                        write_depth_mm_png),
    "m32": DepthFormat(".tiff", None, "a 32FC1 TIFF (NaN = no value)", write_depth_tiff),
}
"""``--depth-format``: KITTI's m x 256 PNG, ROS's and Open3D's 16UC1 millimetres PNG, ROS's
32FC1 metres (REP 118), :mod:`lsn.io`'s writers."""


@dataclass
class CloudOptions:
    """What the fused points need beside the disparity (the PLY of ``--pointcloud``, the
    PointCloud2 of ``--out-bag``): the left image's colours (uint8 or [0, 1] float
    ``H x W x 3``), the principal point ``(cx, cy)`` px, the farthest depth kept, m (default
    :data:`lsn.metrics.MAX_DEPTH`, as :func:`lsn.pointcloud.disparity_to_camera_points`'s),
    and the frame of the PLY's points (:meth:`lsn.data.calibration.Calibration.points_to`,
    with its calibration; "rectified" needs none; the bag's are in the rectified camera's)."""

    colors: object
    principal: tuple[float, float]
    max_depth: float = MAX_DEPTH
    calibration: object = None
    frame: str = "rectified"


LIDAR_ARRAYS = ("pixels", "disparity", "kept", "points")
"""The arrays of ``lidar/NAME.npz`` (see the module), ``points`` only where the camera is
known."""


def lidar_points(lidar_left, kept_left, camera=None, principal=None) -> dict:
    """The arrays of ``lidar/NAME.npz`` (see the module) of lsn.fuse's Lidar in the left view,
    ``lidar_left`` (H, W) px (0 = no point), and its Verify test's ``kept_left`` (H, W) bool;
    ``points`` with ``camera`` ``(focal px, baseline m, doffs px)`` and ``principal``
    ``(cx, cy)`` px (:func:`lsn.pointcloud.disparity_to_camera_points`'s geometry)."""
    import numpy as np

    from lsn.pointcloud import disparity_to_camera_points

    lidar = np.asarray(lidar_left, np.float32)
    rows, cols = np.nonzero(lidar > 0)
    arrays = {"pixels": np.stack([cols, rows], axis=1).astype(np.int32),
              "disparity": lidar[rows, cols], "kept": np.asarray(kept_left, bool)[rows, cols]}
    if camera is not None:
        focal, baseline, doffs = camera
        xyz, has_depth = disparity_to_camera_points(lidar, focal, baseline, *principal, doffs,
                                                    max_depth=None, return_mask=True)
        points = np.full((len(rows), 3), np.nan, np.float32)
        points[has_depth[rows, cols]] = xyz  # both in row-major pixel order
        arrays["points"] = points
    return arrays


def write_lidar_points(path: Path, arrays: dict) -> None:
    """Write :func:`lidar_points`' ``arrays`` as ``path`` (an ``.npz``), atomically."""
    import io

    import numpy as np

    from lsn.files import atomic_write_bytes

    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    atomic_write_bytes(path, buffer.getvalue())


def read_lidar_points(path: Path) -> dict:
    """The arrays of a ``lidar/NAME.npz`` (see the module), as they were written; an
    InputError naming the file where it is not one."""
    import numpy as np

    from lsn.errors import InputError

    try:
        with np.load(path) as stored:
            arrays = {name: stored[name] for name in stored.files}
    except (OSError, ValueError) as error:
        raise InputError(f"{str(path)!r}: expected lsn infer's lidar/ arrays (.npz), got "
                         f"{type(error).__name__}: {error}") from None
    missing = [name for name in LIDAR_ARRAYS[:3] if name not in arrays]
    if missing or set(arrays) - set(LIDAR_ARRAYS):
        raise InputError(f"{str(path)!r}: expected the arrays {', '.join(LIDAR_ARRAYS)} "
                         f"(points optional), got {', '.join(sorted(arrays)) or 'none'}")
    return arrays


@dataclass
class Written:
    """What :func:`write_outputs` wrote: ``{kind: path}``, and the pixels with a depth beyond
    what the depth format holds (:attr:`DepthFormat.limit`: 255.996 m in a KITTI depth PNG,
    65.535 m in a 16UC1 one), written as 0 (no value) in the depth and depth sigma files."""

    paths: dict
    too_deep: int = 0


def write_outputs(out: Path, name: str, disparity, camera, max_disparity=None, *,
                  confidence=None, min_confidence: float = 0.0,
                  cloud: CloudOptions | None = None, ply: bool = True,
                  depth_format: str = "kitti", image=None, camera_info=None,
                  bag=None, lidar: dict | None = None) -> Written:
    """Write the outputs of one frame (see the module); return what was written
    (:class:`Written`).

    Args:
        disparity: ``(H, W)`` px (NumPy, as :func:`lsn.fuse` gives it) or a tensor
            ``(1, 1, H, W)``.
        camera: ``(focal px, baseline m, doffs px)`` or None (no depth, no points).
        max_disparity: the preview's last colour, px (None: the map's largest).
        confidence: ``(H, W)`` in [0, 1], or None: no confidence PNG, nothing masked.
        min_confidence: pixels whose confidence is below it are written as no value.
        cloud: the fused points' options (needs ``camera``), or None: no points.
        ply: with ``cloud``, write its PLY (``pointcloud/``).
        depth_format: a key of :data:`DEPTH_FORMATS`, how ``depth/`` and ``depth_sigma/``
            are written.
        image: the rectified left image (uint8 or [0, 1] float ``(H, W, 3)``) for ``rect/``,
            or None.
        camera_info: the rectified left camera
            (:class:`lsn.recordings.writer.RectifiedCamera`), for ``bag``.
        bag: ``(lsn.recordings.writer.BagWriter, stamp ns)``: the frame is written into
            the bag too (needs ``camera``, ``cloud``, ``image`` and ``camera_info``), or None.
        lidar: the arrays of ``lidar/NAME.npz`` (:func:`lidar_points`), or None: none.
    """
    import numpy as np
    import torch

    from lsn.data.geometry import depth_sigma, disparity_to_depth
    from lsn.merging.calibration import disparity_sigma
    from lsn.io import (as_map, to_uint8, write_confidence_png, write_disparity_png,
                        write_image)
    from lsn.pointcloud import disparity_to_camera_points, write_ply
    from lsn.viz import add_disparity_bar, add_title, colorize_disparity

    if depth_format not in DEPTH_FORMATS:
        raise UsageError(f"--depth-format: expected one of {', '.join(DEPTH_FORMATS)}, got "
                         f"{depth_format!r}")
    form = DEPTH_FORMATS[depth_format]
    d = np.clip(np.nan_to_num(as_map(disparity, "disparity")), 0.0, PNG_MAX).astype(np.float32)
    c = None if confidence is None else as_map(confidence, "confidence").astype(np.float32)
    if c is None and min_confidence > 0:
        raise UsageError(f"--min-confidence {min_confidence:g}: frame {name!r} has no "
                         "confidence to keep pixels by (lsn.fuse withheld it)")
    if c is not None and min_confidence > 0:
        d = np.where(c >= min_confidence, d, np.float32(0.0))
    paths = {}
    rect = None
    if image is not None:
        rect = to_uint8(image, "image")
        paths["rect"] = out / "rect" / f"{name}.png"
        write_image(paths["rect"], rect)
    depth = None
    too_deep = 0
    if camera is not None:
        focal, baseline, doffs = camera
        depth = disparity_to_depth(torch.from_numpy(d).to(torch.float64), focal, baseline,
                                   doffs).numpy()
        held = depth <= (np.inf if form.limit is None else form.limit)
        too_deep = int((~held).sum())
        paths["depth"] = out / "depth" / f"{name}{form.suffix}"
        form.write(paths["depth"], np.where(held, depth, 0.0))
    if c is not None:
        paths["confidence"] = out / "confidence" / f"{name}.png"
        write_confidence_png(paths["confidence"], c)
    if c is not None and depth is not None:
        sigma = depth_sigma(torch.from_numpy(d).to(torch.float64),
                            torch.from_numpy(disparity_sigma(c)).to(torch.float64),
                            focal, baseline, doffs).numpy()
        paths["depth_sigma"] = out / "depth_sigma" / f"{name}{form.suffix}"
        form.write(paths["depth_sigma"], np.where(held, sigma if form.limit is None else
                                                  np.minimum(sigma, form.limit), 0.0))
    paths["color"] = out / "color" / f"{name}.png"
    top = max(float(d.max()), 1.0) if max_disparity is None else float(max_disparity)
    kept = "" if c is None or min_confidence <= 0 else f", confidence >= {min_confidence:g}"
    write_image(paths["color"], add_title(add_disparity_bar(colorize_disparity(d, top), top),
                                          f"{name}: disparity (lsn){kept}"))
    points = colors = point_confidence = None
    if cloud is not None:
        if camera is None or depth is None:
            raise UsageError(f"{'--pointcloud' if ply else '--out-bag'}: frame {name!r} needs "
                             "the camera's focal length and baseline (--calib, or --focal and "
                             "--baseline)")
        points, keep = disparity_to_camera_points(d, focal, baseline, *cloud.principal, doffs,
                                                  max_depth=cloud.max_depth, return_mask=True)
        colors = to_uint8(cloud.colors)[keep]
        point_confidence = None if c is None else c[keep]
    if cloud is not None and ply:
        paths["pointcloud"] = out / "pointcloud" / f"{name}.ply"
        write_ply(paths["pointcloud"], points if cloud.frame == "rectified" else
                  cloud.calibration.points_to(points, cloud.frame), colors, point_confidence,
                  frame=cloud.frame)
    if bag is not None:
        if points is None or rect is None or camera_info is None:
            raise UsageError(f"--out-bag: frame {name!r} needs the camera's focal length and "
                             "baseline (--calib, or --focal and --baseline) and its image")
        writer, stamp = bag
        writer.write_frame(stamp, camera_info, image=rect, depth=depth, disparity=d,
                           focal=focal, baseline=baseline, doffs=doffs, confidence=c,
                           points=points, colors=colors, point_confidence=point_confidence)
    if lidar is not None:
        paths["lidar"] = out / "lidar" / f"{name}.npz"
        write_lidar_points(paths["lidar"], lidar)
    paths["disparity"] = out / "disparity" / f"{name}.png"  # last: it marks the frame whole
    write_disparity_png(paths["disparity"], d)
    return Written(paths, too_deep)


OUTPUT_KINDS = ("disparity", "depth", "depth_sigma", "confidence", "color", "rect", "pointcloud",
                "lidar")
"""The folders of a frame's outputs under ``--out``."""


def output_path(out: Path, kind: str, name: str, args: argparse.Namespace) -> Path:
    """The file of frame ``name``'s output ``kind`` (of :data:`OUTPUT_KINDS`) under ``out``:
    ``KIND/NAME.png``, but ``depth/`` and ``depth_sigma/`` in ``--depth-format``'s suffix,
    ``pointcloud/NAME.ply`` and ``lidar/NAME.npz``."""
    depth = DEPTH_FORMATS[args.depth_format].suffix
    suffix = {"depth": depth, "depth_sigma": depth, "pointcloud": ".ply", "lidar": ".npz"}
    return out / kind / f"{name}{suffix.get(kind, '.png')}"


def outputs_complete(out: Path, frame: Frame, args: argparse.Namespace) -> bool:
    """Whether every output this run would write for ``frame`` is there (each file is
    written atomically, so one that exists is whole): disparity, colour and the rectified
    image, depth (in ``--depth-format``'s file) where the camera is known (a calibration,
    the recording's, --rig or --focal), the point cloud with --pointcloud. The confidence
    and the depth's sigma are written where lsn.fuse gives a confidence (it withholds it
    outside the settings where it was measured), ``lidar/`` where it had Lidar points (an
    empty scan has none), each before the disparity, which :func:`write_outputs` writes
    last: a frame whose disparity exists has them all."""
    kinds = ["disparity", "color", "rect"]
    if (frame.calib is not None or frame.calibration is not None or frame.rig is not None
            or args.focal is not None or getattr(args, "rig", None)):
        kinds.append("depth")
    if args.pointcloud:
        kinds.append("pointcloud")
    return all(output_path(out, kind, frame.name, args).is_file() for kind in kinds)


def rectified_camera(loaded) -> object:
    """The rectified left camera (:class:`lsn.recordings.writer.RectifiedCamera`) of a
    :class:`lsn.commands.frames.LoadedFrame`, of its images' size: ``K`` of its
    calibration's ``P_left`` (fx, fy, cx, cy px), or of ``--focal`` and its principal
    point; None where the camera is not known."""
    from lsn.recordings.writer import RectifiedCamera

    if loaded.camera is None:
        return None
    height, width = loaded.left.shape[:2]
    if loaded.calibration is not None:
        K = loaded.calibration.P_left[:, :3]
    else:
        focal, (cx, cy) = loaded.camera[0], loaded.principal
        K = [[focal, 0.0, cx], [0.0, focal, cy], [0.0, 0.0, 1.0]]
    return RectifiedCamera(width, height, tuple(tuple(float(v) for v in row) for row in K))


class OutputFolder:
    """The output folder of an ``lsn infer`` run (``--out``): its frames' files
    (:func:`write_outputs`), its manifest (:class:`lsn.commands.manifest.Manifest`: a
    folder made with other options is refused when this is made, before any frame),
    ``camera_info.yaml`` and, with ``--out-bag``, the bag the frames go into too
    (:class:`lsn.recordings.writer.BagWriter`).

    ``frames``: the run's frames, in their order; where the folder holds several recordings
    (the manifest's :attr:`~lsn.commands.manifest.Manifest.nested`) each frame's ``name``
    becomes ``RECORDING/NAME`` here (:func:`lsn.commands.frames.recording_name`), its outputs
    in a subfolder per recording. In the bag each is stamped with its left image's header
    stamp where it comes from a bag (:attr:`Frame.stamp`, ns), else with its index at 10 Hz
    (:data:`FILE_PERIOD`), under the first recording's left image ``frame_id`` (read through
    ``bags``: the :class:`lsn.recordings.bag.OpenBag` of each ``--bag``, in the run's order,
    the one its frames read from) or :data:`FILE_FRAME_ID`.
    """

    def __init__(self, args: argparse.Namespace, frames: list[Frame], bags: list = ()) -> None:
        self.path = Path(args.out)
        self.args = args
        self.bags = list(bags)
        self.depth_format = DEPTH_FORMATS[args.depth_format]
        self.manifest = Manifest(self.path, args)
        self.manifest.check(has_outputs=any(
            p.is_file() for kind in OUTPUT_KINDS for p in (self.path / kind).rglob("*")))
        if self.manifest.nested:
            from lsn.commands.frames import recording_name

            for frame in frames:
                frame.name = f"{recording_name(frame.recording)}/{frame.name}"
        self.stamps = {frame.name: i * FILE_PERIOD if frame.stamp is None else frame.stamp
                       for i, frame in enumerate(frames)}
        self.bag = None
        self.carried: set[int] = set()
        """The stamps (ns) of the frames the --out-bag bag there holds and this run does not
        make again (:meth:`undone`): carried into the new bag."""
        self._camera: str | None = None  # the text of camera_info.yaml, once read or written

    def temporary_folders(self) -> list[Path]:
        """The folders where a killed run may have left temporary files: the output folder,
        its kinds' folders and (several recordings) their subfolders, one per recording."""
        kinds = [self.path / k for k in ("camera_info",) + OUTPUT_KINDS]
        return [self.path] + kinds + [sub for kind in kinds if kind.is_dir()
                                      for sub in sorted(kind.iterdir()) if sub.is_dir()]

    def undone(self, frames: list[Frame]) -> list[Frame]:
        """The frames to make (the others' outputs are all there, made with this run's
        options: the manifest says so), said on a line; with ``--out-bag`` those too whose
        messages the bag at its file lacks (:meth:`_resume_bag`)."""
        todo = [f for f in frames if not outputs_complete(self.path, f, self.args)]
        if self.args.out_bag:
            todo = self._resume_bag(frames, todo)
        done = len(frames) - len(todo)
        if done:
            print(f"lsn infer: {done} of {len(frames)} frames already have all their outputs "
                  f"under {str(self.path)!r}: skipped (--overwrite to redo them)", flush=True)
        return todo

    def _resume_bag(self, frames: list[Frame], todo: list[Frame]) -> list[Frame]:
        """``--out-bag`` of a resumed run: the bag at its file (an earlier run's into this
        folder, :class:`lsn.recordings.writer.EarlierBag`) must hold only frames of this run,
        each done before as its ``rect/`` image: those of the frames done (``frames`` not in
        ``todo``) are carried into the new bag (:attr:`carried`), the frames done that it
        lacks are made again, said on a line; return the frames to make. A frame sharing its
        stamp with another of the run's (two recordings' at one time) is made again."""
        import numpy as np

        from lsn.errors import InputError
        from lsn.io import read_raw_image
        from lsn.recordings.writer import EarlierBag

        path = Path(self.args.out_bag)
        making = {id(frame) for frame in todo}
        frames_at = Counter(self.stamps.values())  # how many of the run's frames a stamp has
        done = {self.stamps[f.name]: f.name for f in frames
                if id(f) not in making and frames_at[self.stamps[f.name]] == 1}
        if path.is_file():
            try:
                with EarlierBag(path) as earlier:
                    held: Counter = Counter()
                    for stamp, image in earlier.images():
                        held[stamp] += 1
                        if held[stamp] > frames_at[stamp]:
                            raise InputError(f"{str(path)!r} is not this run's earlier bag: it "
                                             f"holds {held[stamp]} frames at stamp {stamp} ns, "
                                             f"this run makes {frames_at[stamp]}")
                        name = done.get(stamp)
                        if name is None:  # made again: its messages are left out
                            continue
                        if not np.array_equal(image, read_raw_image(
                                self.path / "rect" / f"{name}.png")):
                            raise InputError(f"{str(path)!r} is not this run's earlier bag: its "
                                             f"image at stamp {stamp} ns is not frame "
                                             f"{name!r}'s rect/{name}.png")
                        self.carried.add(stamp)
            except InputError as error:
                raise UsageError(f"--out-bag: {error}; --overwrite replaces it (making every "
                                 "frame again), or give another file") from None
        again = {id(f) for f in frames if id(f) not in making
                 and self.stamps[f.name] not in self.carried}
        if again:
            print(f"lsn infer: --out-bag: {len(again)} of the {len(frames) - len(todo)} frames "
                  f"done before are not in {str(path)!r}: made again", flush=True)
        making |= again
        return [frame for frame in frames if id(frame) in making]

    def begin(self, net) -> None:
        """At the run's first frame: write the manifest with the network's digest (refusing
        other weights than the folder's frames were made with), open the bag."""
        from lsn.pipeline.confidence_domain import network_digest

        self.manifest.write(network_digest(net))
        if self.args.out_bag:
            from lsn.recordings.writer import (BagWriter, EarlierBag, header_frame_id,
                                               remove_stale_bags)

            remove_stale_bags(self.args.out_bag)
            frame_id = (FILE_FRAME_ID if self.args.bag is None else header_frame_id(
                self.bags[0] if self.bags else self.args.bag[0], self.args.left_topic))
            earlier = (EarlierBag(self.args.out_bag).messages(self.carried) if self.carried
                       else ())
            self.bag = BagWriter(self.args.out_bag, frame_id, earlier)

    def _camera_info(self, name: str, camera) -> None:
        """``OUT/camera_info.yaml``: written by the run's first frame with a camera where
        there is none (or with --overwrite); a frame whose camera differs from it (a folder
        with a calibration per frame) gets its own, ``OUT/camera_info/NAME.yaml``."""
        from lsn.recordings.writer import write_camera_info

        text = camera.yaml()
        shared = self.path / CAMERA_INFO
        if self._camera is None and (self.args.overwrite or not shared.is_file()):
            write_camera_info(shared, camera)
            self._camera = text
        elif self._camera is None:
            self._camera = shared.read_text()
        if text != self._camera:
            write_camera_info(self.path / "camera_info" / f"{name}.yaml", camera)

    def write(self, frame: Frame, loaded, result) -> Written:
        """Write one fused frame (a :class:`lsn.commands.frames.LoadedFrame` and its
        :class:`lsn.pipeline.fusion.FuseResult`): files (``lidar/`` where it had Lidar
        points), camera_info, the bag's messages."""
        args = self.args
        camera = rectified_camera(loaded)
        if camera is not None:
            self._camera_info(frame.name, camera)
        cloud = None
        if loaded.camera is not None and (args.pointcloud or self.bag is not None):
            cloud = CloudOptions(loaded.left, loaded.principal, args.max_depth,
                                 loaded.calibration, args.points_frame)
        return write_outputs(self.path, frame.name, result.disparity, loaded.camera,
                             args.color_max, confidence=result.confidence,
                             min_confidence=args.min_confidence, cloud=cloud,
                             ply=args.pointcloud, depth_format=args.depth_format,
                             image=loaded.left, camera_info=camera,
                             bag=None if self.bag is None else (self.bag,
                                                                self.stamps[frame.name]),
                             lidar=None if result.lidar_left is None else lidar_points(
                                 result.lidar_left, result.kept_left, loaded.camera,
                                 loaded.principal))

    def finish(self) -> None:
        """At the run's end: put the bag in place, said on a line."""
        if self.bag is None:
            return
        from lsn.recordings.writer import TOPICS

        self.bag.close()
        withheld = TOPICS["confidence"] not in self.bag.topics
        print(f"lsn infer: {str(self.bag.path)!r}: {self.bag.frames} frames on "
              + ", ".join(sorted(self.bag.topics))
              + (" (no confidence topic nor the points' confidence field: lsn.fuse withheld "
                 "it)" if withheld else "")
              + ("; stamped with each frame's left image header" if self.args.bag else
                 "; stamped with each frame's index at 10 Hz (files carry no time), frame_id "
                 f"{FILE_FRAME_ID!r}"), flush=True)
