"""``lsn view``: an ``lsn infer`` output folder in Rerun (``rerun-sdk``, ``pip install
'lsn[view]'``): each frame's rectified image, depth, confidence, the Lidar points lsn.fuse
kept and dropped, fused point cloud and disparity preview (:mod:`lsn.viewer.rerun_log`'s
entities), on a timeline.

The frames are those whose ``disparity/NAME.png`` exists (written last: the frame is whole),
each with what the folder holds of it (:mod:`lsn.commands.infer`'s layout): ``rect/NAME.png``,
``depth/NAME.*`` in the folder's ``--depth-format`` (``lsn-run.json`` says which; KITTI's
where it has none), with the pinhole of ``camera_info/NAME.yaml`` or ``camera_info.yaml``
(Rerun back-projects the depth through it), ``confidence/NAME.png`` (absent where lsn.fuse
withheld it), ``lidar/NAME.npz`` (where it had Lidar points: each point's pixel, kept or
dropped, and its 3D point where the camera is known; :mod:`lsn.commands.outputs`),
``pointcloud/NAME.ply`` (with ``--pointcloud``; in ``--points-frame``'s frame) and
``color/NAME.png``. A recording's frames (``--bag``: named by the left image's stamp in
ns) are ordered and timed by their stamp (the ``stamp`` timeline), all frames by their
index (``frame``; files: their names' order). A folder of several recordings (frames named
``RECORDING/NAME``) shows each as a space of its own, ``RECORDING/world/...``.

Without ``--save`` a Rerun viewer is started and the frames are sent to it; ``--save
view.rrd`` writes a recording file instead (a headless machine: open it with ``rerun
view.rrd``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Iterator

import numpy as np

from lsn.commands import UsageError
from lsn.commands.manifest import MANIFEST
from lsn.commands.outputs import CAMERA_INFO, DEPTH_FORMATS, read_lidar_points

NAME = "view"
HELP = ("show an lsn infer output folder in Rerun: images, depth, confidence, Lidar points "
        "and point cloud on a timeline")
EXAMPLE = """lsn view out/
lsn view out/ --save view.rrd --frames 20   # headless: rerun view.rrd elsewhere"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out", metavar="OUT", help="an lsn infer --out folder")
    parser.add_argument("--save", default=None, metavar="FILE.rrd",
                        help="write a Rerun recording file instead of starting the viewer")
    parser.add_argument("--frames", type=int, default=None, metavar="N",
                        help="only the first N frames (default: all)")


def _options(out: Path) -> dict:
    """The options ``lsn infer`` made ``out`` with (its ``lsn-run.json``); {} without one."""
    path = out / MANIFEST
    if not path.is_file():
        return {}
    try:
        return dict(json.loads(path.read_text())["options"])
    except (ValueError, KeyError, TypeError) as error:
        raise UsageError(f"OUT: {str(path)!r} is not an lsn run manifest "
                         f"({type(error).__name__}: {error})") from None


def frame_names(out: Path, recording: bool) -> list[tuple[str, int | None]]:
    """``(name, stamp)`` of the whole frames of ``out`` (those with ``disparity/NAME.png``;
    ``NAME`` may hold a folder, ``BAG/STAMP``), in their timeline's order: with
    ``recording`` (an ``lsn infer --bag`` folder) the stamp, ns, is the name's last part and
    orders them; else the stamp is None and the names' order is the frames'."""
    names = sorted(p.relative_to(out / "disparity").with_suffix("").as_posix()
                   for p in (out / "disparity").rglob("*.png"))
    if not recording:
        return [(name, None) for name in names]
    stamps = [(name, int(name.rsplit("/", 1)[-1])) for name in names
              if name.rsplit("/", 1)[-1].isdigit()]
    return sorted(stamps, key=lambda item: (item[1], item[0]))


def read_camera(path: Path) -> tuple[np.ndarray, tuple[int, int]]:
    """``K`` (3, 3) px and ``(width, height)`` px of a ROS camera_info YAML."""
    from lsn.errors import InputError

    try:
        import yaml
    except ImportError:
        raise InputError(f"{str(path)!r}: reading camera_info needs pyyaml: pip install "
                         "'lsn[view]'") from None
    try:
        info = yaml.safe_load(path.read_text())
        K = np.asarray(info["camera_matrix"]["data"], np.float64).reshape(3, 3)
        return K, (int(info["image_width"]), int(info["image_height"]))
    except (yaml.YAMLError, KeyError, TypeError, ValueError) as error:
        raise InputError(f"{str(path)!r}: expected ROS's camera_info YAML (camera_matrix, "
                         f"image_width, image_height), got {type(error).__name__}: "
                         f"{error}") from None


def read_depth(path: Path, depth_format: str) -> np.ndarray:
    """A depth file of ``lsn infer --depth-format`` ``depth_format`` as H x W float32 m
    (0 or NaN = no value)."""
    from lsn.io import MM_SCALE, read_depth_png, read_raw_image

    if depth_format == "kitti":
        return read_depth_png(path)
    stored = read_raw_image(path)
    if depth_format == "mm16":
        return (stored.astype(np.float32) / MM_SCALE).astype(np.float32)
    return stored.astype(np.float32)


def read_frames(out: Path, names: list[tuple[str, int | None]], options: dict) -> Iterator:
    """The :class:`lsn.viewer.ViewFrame` of each ``(name, stamp)`` of ``out``, read as it
    is logged."""
    from lsn.io import read_confidence_png, read_raw_image, to_uint8
    from lsn.pointcloud import read_ply
    from lsn.viewer import ViewFrame

    depth_format = options.get("--depth-format") or "kitti"
    if depth_format not in DEPTH_FORMATS:
        raise UsageError(f"OUT: its {MANIFEST} names --depth-format {depth_format!r}; lsn "
                         f"view reads {', '.join(DEPTH_FORMATS)}")
    suffix = DEPTH_FORMATS[depth_format].suffix
    shared = read_camera(out / CAMERA_INFO) if (out / CAMERA_INFO).is_file() else None
    for index, (name, stamp) in enumerate(names):
        frame = ViewFrame(name, index, name.rsplit("/", 1)[0] if "/" in name else None, stamp,
                          points_frame=options.get("--points-frame") or "rectified")
        own = out / "camera_info" / f"{name}.yaml"
        frame.K, frame.size = read_camera(own) if own.is_file() else (shared or (None, None))
        paths = {kind: out / kind / f"{name}{ext}" for kind, ext in (
            ("rect", ".png"), ("depth", suffix), ("confidence", ".png"), ("lidar", ".npz"),
            ("pointcloud", ".ply"), ("color", ".png"))}
        if paths["rect"].is_file():
            frame.image = to_uint8(read_raw_image(paths["rect"]), "rect")
        if paths["depth"].is_file():
            frame.depth = read_depth(paths["depth"], depth_format)
        if paths["confidence"].is_file():
            frame.confidence = read_confidence_png(paths["confidence"])
        if paths["lidar"].is_file():
            frame.lidar = read_lidar_points(paths["lidar"])
        if paths["pointcloud"].is_file():
            cloud = read_ply(paths["pointcloud"])
            frame.points, frame.colors = cloud["points"], cloud["colors"]
        if paths["color"].is_file():
            frame.disparity_color = to_uint8(read_raw_image(paths["color"]), "color")
        yield frame


def run(args: argparse.Namespace) -> int:
    from lsn.viewer.rerun_log import import_rerun, log_frames

    out = Path(args.out)
    if not out.is_dir():
        raise UsageError(f"OUT: expected an lsn infer output folder, got {args.out!r} (no "
                         "such folder)")
    if args.frames is not None and args.frames < 1:
        raise UsageError(f"--frames: expected a positive number of frames, got {args.frames}")
    import_rerun()  # refuse before reading anything
    options = _options(out)
    recording = bool(options.get("--bag"))
    names = frame_names(out, recording)
    if not names:
        raise UsageError(f"OUT: {args.out!r} holds no frame of lsn infer (no disparity/"
                         f"{'STAMP' if recording else 'NAME'}.png)")
    names = names[:args.frames]
    if not options:
        print(f"lsn view: {str(out)!r} has no {MANIFEST}: depth/ read as KITTI's m x 256 PNGs",
              flush=True)
    parts = [kind for kind in ("rect", "depth", "confidence", "lidar", "pointcloud", "color")
             if (out / kind).is_dir()]
    count = log_frames(read_frames(out, names, options), args.save)
    print(f"lsn view: {count} frames of {str(out)!r} ({', '.join(parts) or 'disparity only'}"
          + ("" if (out / "confidence").is_dir() else "; no confidence/: lsn.fuse withheld it")
          + f") on the {'stamp and ' if recording else ''}frame timeline"
          + (f" -> {args.save!r}" if args.save else " sent to the Rerun viewer"), flush=True)
    return 0
