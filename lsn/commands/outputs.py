"""What ``lsn infer`` writes for a frame (see :mod:`lsn.commands.infer` for the layout), each
file atomically, whether a frame's outputs are complete (to resume a run), and the output
folder of a run (:class:`OutputFolder`: its manifest, camera_info.yaml, the ``--out-bag``
bag)."""

from __future__ import annotations

import argparse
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
                  bag=None) -> Written:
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
    paths["disparity"] = out / "disparity" / f"{name}.png"  # last: it marks the frame whole
    write_disparity_png(paths["disparity"], d)
    return Written(paths, too_deep)


OUTPUT_KINDS = ("disparity", "depth", "depth_sigma", "confidence", "color", "rect", "pointcloud")
"""The folders of a frame's outputs under ``--out``."""


def outputs_complete(out: Path, frame: Frame, args: argparse.Namespace) -> bool:
    """Whether every output this run would write for ``frame`` is there (each file is
    written atomically, so one that exists is whole): disparity, colour and the rectified
    image, depth (in ``--depth-format``'s file) where the camera is known (a calibration,
    the recording's, --rig or --focal), the point cloud with --pointcloud. The confidence
    and the depth's sigma are written where lsn.fuse gives a confidence (it withholds it
    outside the settings where it was measured) and before the disparity, which
    :func:`write_outputs` writes last: a frame whose disparity exists has them all."""
    suffix = {"depth": DEPTH_FORMATS[args.depth_format].suffix, "pointcloud": ".ply"}
    kinds = ["disparity", "color", "rect"]
    if (frame.calib is not None or frame.calibration is not None or frame.rig is not None
            or args.focal is not None or getattr(args, "rig", None)):
        kinds.append("depth")
    if args.pointcloud:
        kinds.append("pointcloud")
    return all((out / kind / f"{frame.name}{suffix.get(kind, '.png')}").is_file()
               for kind in kinds)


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
    (:data:`FILE_PERIOD`).
    """

    def __init__(self, args: argparse.Namespace, frames: list[Frame]) -> None:
        self.path = Path(args.out)
        self.args = args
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
        self._camera: str | None = None  # the text of camera_info.yaml, once read or written

    def temporary_folders(self) -> list[Path]:
        """The folders where a killed run may have left temporary files: the output folder,
        its kinds' folders and (several recordings) their subfolders, one per recording."""
        kinds = [self.path / k for k in ("camera_info",) + OUTPUT_KINDS]
        return [self.path] + kinds + [sub for kind in kinds if kind.is_dir()
                                      for sub in sorted(kind.iterdir()) if sub.is_dir()]

    def undone(self, frames: list[Frame]) -> list[Frame]:
        """The frames to make (the others' outputs are all there, made with this run's
        options: the manifest says so), said on a line; with ``--out-bag`` all of them."""
        todo = [f for f in frames if not outputs_complete(self.path, f, self.args)]
        done = len(frames) - len(todo)
        if done and self.args.out_bag:
            print(f"lsn infer: --out-bag: the {done} of {len(frames)} frames done before are "
                  "made again (a bag holds the frames its run makes)", flush=True)
            return frames
        if done:
            print(f"lsn infer: {done} of {len(frames)} frames already have all their outputs "
                  f"under {str(self.path)!r}: skipped (--overwrite to redo them)", flush=True)
        return todo

    def begin(self, net) -> None:
        """At the run's first frame: write the manifest with the network's digest (refusing
        other weights than the folder's frames were made with), open the bag."""
        from lsn.pipeline.confidence_domain import network_digest

        self.manifest.write(network_digest(net))
        if self.args.out_bag:
            from lsn.recordings.writer import BagWriter, header_frame_id, remove_stale_bags

            remove_stale_bags(self.args.out_bag)
            frame_id = (FILE_FRAME_ID if self.args.bag is None else
                        header_frame_id(self.args.bag[0], self.args.left_topic))
            self.bag = BagWriter(self.args.out_bag, frame_id)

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
        :class:`lsn.pipeline.fusion.FuseResult`): files, camera_info, the bag's messages."""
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
                                                                self.stamps[frame.name]))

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
