"""What ``lsn infer`` writes for a frame (see :mod:`lsn.commands.infer` for the layout), each
file atomically, and whether a frame's outputs are complete (to resume a run)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from lsn.commands import UsageError
from lsn.commands.frames import Frame
from lsn.metrics import MAX_DEPTH


@dataclass
class CloudOptions:
    """What ``--pointcloud`` needs beside the disparity: the left image's colours (uint8
    ``H x W x 3``), the principal point ``(cx, cy)`` px, the farthest depth kept, m (default
    :data:`lsn.metrics.MAX_DEPTH`, as :func:`lsn.pointcloud.disparity_to_camera_points`'s),
    and the frame of the points (:meth:`lsn.data.calibration.Calibration.points_to`, with its
    calibration; "rectified" needs none)."""

    colors: object
    principal: tuple[float, float]
    max_depth: float = MAX_DEPTH
    calibration: object = None
    frame: str = "rectified"


@dataclass
class Written:
    """What :func:`write_outputs` wrote: ``{kind: path}``, and the pixels with a depth beyond
    :data:`lsn.io.PNG_MAX` (255.996 m, the most a KITTI depth PNG holds: m x 256 in 16 bits),
    written as 0 (no value) in the depth and depth sigma PNGs."""

    paths: dict
    too_deep: int = 0


def write_outputs(out: Path, name: str, disparity, camera, max_disparity=None, *,
                  confidence=None, min_confidence: float = 0.0,
                  cloud: CloudOptions | None = None) -> Written:
    """Write the outputs of one frame (see the module); return what was written
    (:class:`Written`).

    Args:
        disparity: ``(H, W)`` px (NumPy, as :func:`lsn.fuse` gives it) or a tensor
            ``(1, 1, H, W)``.
        camera: ``(focal px, baseline m, doffs px)`` or None (no depth, no point cloud).
        max_disparity: the preview's last colour, px (None: the map's largest).
        confidence: ``(H, W)`` in [0, 1], or None: no confidence PNG, nothing masked.
        min_confidence: pixels whose confidence is below it are written as no value.
        cloud: write the point cloud (needs ``camera``), or None.
    """
    import numpy as np
    import torch

    from lsn.data.geometry import depth_sigma, disparity_to_depth
    from lsn.merging.calibration import disparity_sigma
    from lsn.io import (PNG_MAX, as_map, to_uint8, write_confidence_png, write_depth_png,
                        write_disparity_png, write_image)
    from lsn.pointcloud import disparity_to_camera_points, write_ply
    from lsn.viz import add_disparity_bar, add_title, colorize_disparity

    d = np.clip(np.nan_to_num(as_map(disparity, "disparity")), 0.0, PNG_MAX).astype(np.float32)
    c = None if confidence is None else as_map(confidence, "confidence").astype(np.float32)
    if c is None and min_confidence > 0:
        raise UsageError(f"--min-confidence {min_confidence:g}: frame {name!r} has no "
                         "confidence to keep pixels by (lsn.fuse withheld it)")
    if c is not None and min_confidence > 0:
        d = np.where(c >= min_confidence, d, np.float32(0.0))
    paths = {}
    depth = None
    too_deep = 0
    if camera is not None:
        focal, baseline, doffs = camera
        depth = disparity_to_depth(torch.from_numpy(d).to(torch.float64), focal, baseline,
                                   doffs).numpy()
        too_deep = int((depth > PNG_MAX).sum())
        paths["depth"] = out / "depth" / f"{name}.png"
        write_depth_png(paths["depth"], np.where(depth <= PNG_MAX, depth, 0.0))
    if c is not None:
        paths["confidence"] = out / "confidence" / f"{name}.png"
        write_confidence_png(paths["confidence"], c)
    if c is not None and depth is not None:
        sigma = depth_sigma(torch.from_numpy(d).to(torch.float64),
                            torch.from_numpy(disparity_sigma(c)).to(torch.float64),
                            focal, baseline, doffs).numpy()
        paths["depth_sigma"] = out / "depth_sigma" / f"{name}.png"
        write_depth_png(paths["depth_sigma"], np.where(depth <= PNG_MAX, np.minimum(
            sigma, PNG_MAX), 0.0))
    paths["color"] = out / "color" / f"{name}.png"
    top = max(float(d.max()), 1.0) if max_disparity is None else float(max_disparity)
    kept = "" if c is None or min_confidence <= 0 else f", confidence >= {min_confidence:g}"
    write_image(paths["color"], add_title(add_disparity_bar(colorize_disparity(d, top), top),
                                          f"{name}: disparity (lsn){kept}"))
    if cloud is not None:
        if camera is None or depth is None:
            raise UsageError("--pointcloud: needs the camera's focal length and baseline "
                             "(--calib, or --focal and --baseline)")
        focal, baseline, doffs = camera
        points, keep = disparity_to_camera_points(d, focal, baseline, *cloud.principal, doffs,
                                                  max_depth=cloud.max_depth, return_mask=True)
        if cloud.frame != "rectified":
            points = cloud.calibration.points_to(points, cloud.frame)
        colors = to_uint8(cloud.colors)[keep]
        paths["pointcloud"] = out / "pointcloud" / f"{name}.ply"
        write_ply(paths["pointcloud"], points, colors, None if c is None else c[keep],
                  frame=cloud.frame)
    paths["disparity"] = out / "disparity" / f"{name}.png"  # last: it marks the frame whole
    write_disparity_png(paths["disparity"], d)
    return Written(paths, too_deep)


OUTPUT_KINDS = ("disparity", "depth", "depth_sigma", "confidence", "color", "pointcloud")


def outputs_complete(out: Path, frame: Frame, args: argparse.Namespace) -> bool:
    """Whether every output this run would write for ``frame`` is there (each file is
    written atomically, so one that exists is whole): disparity and colour, depth where the
    camera is known (a calibration or --focal), the point cloud with --pointcloud. The
    confidence and the depth's sigma are written where lsn.fuse gives a confidence (it
    withholds it outside the settings where it was measured) and before the disparity,
    which :func:`write_outputs` writes last: a frame whose disparity exists has them all."""
    kinds = ["disparity", "color"]
    if frame.calib is not None or args.focal is not None or getattr(args, "rig", None):
        kinds.append("depth")
    if args.pointcloud:
        kinds.append("pointcloud")
    return all((out / kind / f"{frame.name}.{'ply' if kind == 'pointcloud' else 'png'}"
                ).is_file() for kind in kinds)
