"""``lsn infer``: dense disparity for a stereo pair or a folder of pairs, with optional Lidar.

Each frame goes through :func:`lsn.fuse`, the library's main entry point: the network (the
one ``--model`` / ``--checkpoint`` load) merged with a census SGM guided by the same Lidar
where that is sure (``--classical sgbm``: OpenCV's SGBM instead; ``none``: the network
alone). A raw scan (``--lidar scan.bin`` with
``--calib``) is handed to it as points with the calibration, which projects them into both
views; a Lidar disparity PNG is used as it is.

Outputs, one file per frame under ``--out`` (the frame's name is the left image's stem)::

    OUT/disparity/NAME.png   KITTI 16-bit disparity (px x 256, 0 = no value), the input's size
    OUT/depth/NAME.png       KITTI 16-bit depth (m x 256, 0 = no value), where focal and
                             baseline are known (a calibration file, or --focal and --baseline)
    OUT/confidence/NAME.png  16-bit grey confidence of the disparity: round(c x 65535) for c in
                             [0, 1] (lsn.io.read_confidence_png reads it),
                             every pixel, whatever --min-confidence
    OUT/color/NAME.png       colour preview of the disparity (turbo; no value = black)
    OUT/pointcloud/NAME.ply  with --pointcloud: the fused depth as coloured points, binary
                             little-endian PLY (lsn.pointcloud.write_ply): float x, y, z (m),
                             uchar red, green, blue (the left image), float confidence

``--min-confidence C`` (0..1, default 0) writes the pixels whose confidence is below C as
"no value": 0 in the disparity and depth PNGs (KITTI's convention), black in the preview,
left out of the point cloud.

The point cloud is in the rectified left camera's frame: x right, y down, z forward,
metres, origin at its optical centre. A pixel (u, v) with disparity D > 0 is the point
Z = f B / (D + doffs), X = (u - cx) Z / f, Y = (v - cy) Z / f, with f, cx, cy from the
calibration's P_left (P_left[0, 0], P_left[0, 2], P_left[1, 2]) and B its baseline; or
--focal, --baseline and --principal CX CY (default: the image centre, ((W - 1) / 2,
(H - 1) / 2)). KITTI's P2 has a 4th column too, camera 2's offset from the reference camera
0: the left camera's own frame ignores it (:mod:`lsn.pointcloud`). Points farther than
--max-depth (80 m, KITTI's range) are left out.

Every file is written atomically (temporary name + rename).

With ``--folder`` the next frame is read and the last one written in background threads
while the network runs; each frame's line gives its seconds and the run's frames per
second. A frame whose outputs are all there already is skipped (``--overwrite`` runs it
again), so a run that was stopped, even by SIGKILL, goes on where it stopped when started
again (the temporaries a killed run left are removed). A frame that cannot be read or
fused is reported on stderr and skipped; the run then ends with exit code 1 and a line
naming those frames.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from lsn.commands import UsageError, add_runtime_options, apply_runtime_options
from lsn.errors import InputError

NAME = "infer"
HELP = "dense disparity (and depth) for a stereo pair or a folder, with optional Lidar"
EXAMPLE = """lsn infer left.png right.png --out out/                     # stereo only
lsn infer left.png right.png --lidar scan.bin --calib calib.txt   # Velodyne scan + KITTI calib
lsn infer left.png right.png --lidar lidar.png --focal 721.5 --baseline 0.54   # disparity PNG
lsn infer --folder my_rig/ --out out/ --scale 0.5                 # left/, right/, points/, calib.txt
lsn infer l.png r.png --lidar scan.bin --calib calib.txt --pointcloud --min-confidence 0.3
lsn infer l.png r.png --model lidarstereonet --checkpoint runs/a/last.pt --device cuda --bf16"""


def add_model_options(parser: argparse.ArgumentParser) -> None:
    """``--model``, ``--checkpoint``, ``--bf16``, ``--clean-lidar``, ``--scale`` (shared with
    ``lsn eval``)."""
    group = parser.add_argument_group("model")
    group.add_argument("--model", default=None,
                       help="model preset or JSON spec file (see lsn list); default: the "
                       "checkpoint's own spec, or lidarstereonet-lite without a checkpoint")
    group.add_argument("--checkpoint", default=None,
                       help="weights: a file (safetensors, an lsn checkpoint from lsn train, "
                       "or a PSMNet-family state dict), 'default' for the model's shipped "
                       "weights (an error where it has none) or 'none' for random weights; "
                       "default: 'default'")
    group.add_argument("--bf16", action="store_true",
                       help="bfloat16 autocast (faster on recent CPUs and GPUs, slightly "
                       "less precise)")
    group.add_argument("--clean-lidar", action="store_true", default=None,
                       help="remove Lidar points that disagree with a first pass of the "
                       "network before the final one (the feedback loop at test time); "
                       "default: the model spec's feedback.at_test (off in the paper)")
    group.add_argument("--scale", type=float, default=1.0,
                       help="run the network at this fraction of the input size and upsample "
                       "the result (e.g. 0.5: about 4x faster on a CPU); outputs keep the "
                       "input size (default: 1)")


def load_model_from_args(args: argparse.Namespace, device):
    """The model ``--model`` / ``--checkpoint`` name (:func:`lsn.create_model`), on
    ``device``; a warning on stderr for random weights (``--checkpoint none``)."""
    from lsn.factory import create_model

    check_model_options(args)
    checkpoint = "default" if args.checkpoint is None else args.checkpoint
    if checkpoint.lower() == "none":
        pretrained: bool | str = False
        print(f"lsn {args.command}: warning: --checkpoint none: the network has random "
              "weights", file=sys.stderr)
    elif checkpoint == "default":
        pretrained = True
    elif not Path(checkpoint).is_file():
        raise UsageError(f"--checkpoint: file {checkpoint!r} does not exist")
    else:
        pretrained = checkpoint
    model = args.model
    if model is None and not isinstance(pretrained, str):
        model = "lidarstereonet-lite"
    return create_model(model, pretrained=pretrained).to(device)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("left", nargs="?", help="rectified left image (.png, .jpg, ...)")
    parser.add_argument("right", nargs="?", help="rectified right image, the same size")
    parser.add_argument("--folder", default=None,
                        help="instead of a pair: a folder with left/ and right/ images (same "
                        "file names) and optionally lidar_left/*.png, lidar_right/*.png, "
                        "points/*.bin, calib.txt or calib/NAME.txt (lsn.data.StereoFolder's "
                        "layout)")
    parser.add_argument("--lidar", default=None,
                        help="the pair's Lidar: a Velodyne scan (.bin float32 x,y,z,r or .npy "
                        "N x 3|4; needs --calib) or a left-view disparity map as a KITTI "
                        "16-bit PNG (px x 256, 0 = no point)")
    parser.add_argument("--lidar-right", default=None,
                        help="the right view's Lidar disparity PNG (default: projected from "
                        "the scan, or the left map forward-warped)")
    parser.add_argument("--calib", default=None,
                        help="calibration: a KITTI object/odometry/raw file, a KITTI raw date "
                        "folder, or lsn's format (P_left, P_right, T_velo_to_cam); projects "
                        "the scan and gives depth")
    parser.add_argument("--focal", type=float, default=None,
                        help="focal length in px for depth, without a calibration file")
    parser.add_argument("--baseline", type=float, default=None,
                        help="baseline in m for depth, without a calibration file")
    parser.add_argument("--cameras", type=int, nargs=2, default=(2, 3), metavar=("L", "R"),
                        help="KITTI camera ids of the left and right images (default: 2 3)")
    parser.add_argument("--out", default="lsn_infer",
                        help="output folder: disparity/, depth/, confidence/, color/ and "
                        "pointcloud/ (default: lsn_infer)")
    parser.add_argument("--overwrite", action="store_true",
                        help="with --folder: run every frame again (default: a frame whose "
                        "outputs are all there is skipped, so a stopped run goes on where it "
                        "stopped)")
    parser.add_argument("--max-disparity", default="auto",
                        help="disparity range searched, px of the input: 'auto' (default: from "
                        "the Lidar's range, or SGBM's without a Lidar; never below the "
                        "network's own), a number (a warning when the Lidar needs more), or "
                        "'model' (the network's own range)")
    parser.add_argument("--color-max", type=float, default=None,
                        help="disparity shown with the last colour of the previews (default: "
                        "each map's largest)")
    parser.add_argument("--classical", choices=("census-sgm", "sgbm", "none"),
                        default="census-sgm",
                        help="the classical matcher lsn.fuse merges the network with: "
                        "'census-sgm' (default: census + SGM guided by the Lidar, kept where "
                        "it is sure), 'sgbm' (OpenCV's SGBM, left-right checked) or 'none' "
                        "(the network alone)")
    parser.add_argument("--min-confidence", type=float, default=0.0, metavar="C",
                        help="pixels whose confidence (0..1, OUT/confidence/) is below C are "
                        "written as no value: 0 in the disparity and depth PNGs, black in the "
                        "preview, left out of the point cloud (default: 0, keep all)")
    parser.add_argument("--pointcloud", action="store_true",
                        help="also write OUT/pointcloud/NAME.ply: the depth as coloured points "
                        "(binary PLY, x right, y down, z forward in metres in the rectified "
                        "left camera); needs --calib or --focal and --baseline")
    parser.add_argument("--principal", type=float, nargs=2, default=None, metavar=("CX", "CY"),
                        help="principal point of the left camera in px, for --pointcloud with "
                        "--focal and --baseline (default: the image centre; a calibration "
                        "gives its own)")
    parser.add_argument("--max-depth", type=float, default=80.0,
                        help="points farther than this are left out of the point cloud, m "
                        "(default: 80, KITTI's range)")
    add_model_options(parser)
    add_runtime_options(parser)


# -- inputs ------------------------------------------------------------------------------------
@dataclass
class Frame:
    """The files of one frame to run."""

    name: str
    left: Path
    right: Path
    lidar: Path | None = None
    lidar_right: Path | None = None
    calib: Path | None = None


def _existing(path: str | Path | None, what: str) -> Path | None:
    if path is None:
        return None
    path = Path(path)
    if not path.exists():
        raise UsageError(f"{what}: file {str(path)!r} does not exist")
    return path


def folder_frames(root: Path) -> list[Frame]:
    """The frames of a folder in :class:`lsn.data.StereoFolder`'s layout (Lidar optional),
    found as the dataset finds them (:func:`lsn.data.folder.find_frames`)."""
    from lsn.data.folder import find_frames

    if not root.is_dir():
        raise UsageError(f"--folder: {str(root)!r} is not a folder")
    if not (root / "left").is_dir() or not (root / "right").is_dir():
        raise UsageError(f"--folder: expected {str(root)!r} to hold left/ and right/ image "
                         "folders")
    frames = [Frame(f.name, f.left, f.right, f.lidar_left or f.points, f.lidar_right,
                    f.calibration) for f in find_frames(root)]
    if not frames:
        raise UsageError(f"--folder: no pairs under {str(root)!r}: expected left/NAME.png and "
                         "right/NAME.png with the same names")
    return frames


def read_image_arg(path: Path, what: str):
    """``lsn.io.read_image`` with a one-line error naming the argument."""
    import warnings

    from lsn.io import read_image

    try:
        with warnings.catch_warnings():  # imageio's plugin probing warns about its plugins
            warnings.simplefilter("ignore")
            return read_image(path)
    except FileNotFoundError:
        raise UsageError(f"{what}: file {str(path)!r} does not exist") from None
    except Exception as error:  # decoders raise many kinds for a damaged file
        raise UsageError(f"{what}: cannot read {str(path)!r} as an image "
                         f"({type(error).__name__}: {' '.join(str(error).split())[:200]})"
                         ) from None


def read_calibration_arg(path: Path, what: str, cameras, need_lidar: bool):
    """The calibration in ``path``; with ``need_lidar`` it must hold a Lidar-to-camera
    transform (KITTI ``Tr_velo_to_cam`` / ``Tr``, raw ``calib_velo_to_cam.txt``, lsn's
    ``T_velo_to_cam``)."""
    from lsn.data.calibration import parse_calibration_text, read_calibration

    try:
        calibration = read_calibration(path, cameras=cameras)
        if need_lidar:
            if path.is_dir():
                has_velo = (path / "calib_velo_to_cam.txt").is_file()
            else:
                keys = parse_calibration_text(path)
                has_velo = any(k in keys for k in ("T_velo_to_cam", "Tr_velo_to_cam", "Tr")) or (
                    "P_rect_00" in keys or "R_rect_00" in keys) and (
                    path.parent / "calib_velo_to_cam.txt").is_file()
            if not has_velo:
                raise InputError(f"calibration file {str(path)!r} has no Lidar-to-camera "
                                 "transform (Tr_velo_to_cam, Tr, T_velo_to_cam or a "
                                 "calib_velo_to_cam.txt beside it), which projecting a scan "
                                 "needs")
    except (OSError, ValueError) as error:
        raise UsageError(f"{what}: {' '.join(str(error).split())}") from None
    return calibration


@dataclass
class LoadedFrame:
    """One frame read for :func:`lsn.fuse`.

    Attributes:
        left, right: ``H x W x 3`` float32 images in [0, 1].
        lidar_left, lidar_right: Lidar disparity maps ``(1, 1, H, W)`` px (0 = no point) to
            pass as they are, or None.
        scan: the raw scan ``(N, 3|4)`` float32 in the Lidar's frame, to pass with
            ``calibration`` (then ``lidar_left`` is None), or None.
        calibration: the frame's calibration, or None.
        camera: ``(focal px, baseline m, doffs px)`` or None.
        principal: ``(cx, cy)`` px of the left camera where ``camera`` is known, else None.
        lidar_points: pixels of the left view with a Lidar point.
    """

    left: object
    right: object
    lidar_left: object = None
    lidar_right: object = None
    scan: object = None
    calibration: object = None
    camera: tuple[float, float, float] | None = None
    principal: tuple[float, float] | None = None
    lidar_points: int = 0


def load_frame(frame: Frame, *, cameras=(2, 3), focal=None, baseline=None, principal=None,
               where: str = "") -> LoadedFrame:
    """Read one frame (:class:`LoadedFrame`). A scan with a calibration stays raw points for
    :func:`lsn.fuse` to project, unless a right Lidar PNG is given: then its left map is
    projected here. ``principal`` is ``(cx, cy)`` for ``focal`` / ``baseline`` (default:
    the image centre)."""
    import torch

    from lsn.data.folder import POINT_SUFFIXES
    from lsn.data.geometry import lidar_to_disparity
    from lsn.inference import right_lidar_from_left
    from lsn.io import read_points

    left_name, right_name = (f"{where}left", f"{where}right") if where else ("LEFT", "RIGHT")
    left = read_image_arg(frame.left, left_name)
    right = read_image_arg(frame.right, right_name)
    if left.shape != right.shape:
        raise UsageError(f"{right_name}: expected the size of the left image "
                         f"({left.shape[0]} x {left.shape[1]} px, H x W), got {right.shape[0]} x "
                         f"{right.shape[1]} ({frame.right})")
    height, width = left.shape[:2]
    points = frame.lidar is not None and frame.lidar.suffix.lower() in POINT_SUFFIXES
    lidar_name = f"{where}lidar" if where else "--lidar"
    calibration = None
    if frame.calib is not None:
        calibration = read_calibration_arg(frame.calib, f"{where}calib" if where else "--calib",
                                           cameras, need_lidar=points)
        if calibration.image_size is not None and calibration.image_size != (height, width):
            print(f"lsn infer: warning: the calibration is for {calibration.image_size[0]} x "
                  f"{calibration.image_size[1]} images, the pair is {height} x {width}",
                  file=sys.stderr)
    loaded = LoadedFrame(left, right, calibration=calibration)
    if frame.lidar is not None:
        if points:
            if calibration is None:
                raise UsageError(f"{lidar_name}: a point cloud ({frame.lidar.name}) needs a "
                                 "calibration to project it (--calib: a KITTI calib file)")
            try:
                scan = read_points(frame.lidar)
            except ValueError as error:
                raise UsageError(f"{lidar_name}: {error}") from None
            # the left map: the points the message counts, and the input with a right PNG
            lidar_left = lidar_to_disparity(torch.from_numpy(scan), calibration, height,
                                            width)[None]
            loaded.lidar_points = int((lidar_left > 0).sum())
            if frame.lidar_right is None:
                loaded.scan = scan              # lsn.fuse projects it into both views
            else:
                loaded.lidar_left = lidar_left
        else:
            loaded.lidar_left = _read_lidar_png(frame.lidar, lidar_name, height, width)
            loaded.lidar_points = int((loaded.lidar_left > 0).sum())
    if frame.lidar_right is not None:
        if loaded.lidar_left is None:
            raise UsageError(f"{where}lidar-right: given without a left Lidar (--lidar)")
        loaded.lidar_right = _read_lidar_png(frame.lidar_right, f"{where}lidar-right" if where
                                             else "--lidar-right", height, width)
    elif loaded.lidar_left is not None:
        loaded.lidar_right = right_lidar_from_left(loaded.lidar_left)
    if calibration is not None:
        loaded.camera = (calibration.focal, calibration.baseline, calibration.doffs)
        loaded.principal = (float(calibration.P_left[0, 2]), float(calibration.P_left[1, 2]))
    elif focal is not None:
        loaded.camera = (focal, baseline, 0.0)
        loaded.principal = ((width - 1) / 2, (height - 1) / 2) if principal is None else (
            float(principal[0]), float(principal[1]))
    return loaded


def _read_lidar_png(path: Path, what: str, height: int, width: int):
    import torch

    from lsn.io import read_disparity_png

    try:
        disparity = read_disparity_png(path)
    except FileNotFoundError:
        raise UsageError(f"{what}: file {str(path)!r} does not exist") from None
    except Exception as error:
        raise UsageError(f"{what}: cannot read {str(path)!r} as a KITTI 16-bit disparity PNG "
                         f"({' '.join(str(error).split())[:200]})") from None
    if disparity.shape != (height, width):
        raise UsageError(f"{what}: expected a map of the images' size ({height} x {width} px, "
                         f"H x W), got {disparity.shape[0]} x {disparity.shape[1]} ({path})")
    return torch.from_numpy(disparity)[None, None]


# -- outputs -----------------------------------------------------------------------------------
@dataclass
class CloudOptions:
    """What ``--pointcloud`` needs beside the disparity: the left image's colours (uint8
    ``H x W x 3``), the principal point ``(cx, cy)`` px, and the farthest depth kept, m."""

    colors: object
    principal: tuple[float, float]
    max_depth: float = 80.0


def write_outputs(out: Path, name: str, disparity, camera, max_disparity=None, *,
                  confidence=None, min_confidence: float = 0.0,
                  cloud: CloudOptions | None = None) -> dict:
    """Write the outputs of one frame (see the module); return ``{kind: path}``.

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

    from lsn.data.geometry import disparity_to_depth
    from lsn.io import (PNG_MAX, as_map, to_uint8, write_confidence_png, write_depth_png,
                        write_disparity_png, write_image)
    from lsn.pointcloud import disparity_to_camera_points, write_ply
    from lsn.viz import colorize_disparity

    d = np.clip(np.nan_to_num(as_map(disparity, "disparity")), 0.0, PNG_MAX).astype(np.float32)
    c = None if confidence is None else as_map(confidence, "confidence").astype(np.float32)
    if c is not None and min_confidence > 0:
        d = np.where(c >= min_confidence, d, np.float32(0.0))
    paths = {"disparity": out / "disparity" / f"{name}.png"}
    write_disparity_png(paths["disparity"], d)
    depth = None
    if camera is not None:
        focal, baseline, doffs = camera
        depth = disparity_to_depth(torch.from_numpy(d).to(torch.float64), focal, baseline,
                                   doffs).numpy()
        paths["depth"] = out / "depth" / f"{name}.png"
        write_depth_png(paths["depth"], np.where(depth <= PNG_MAX, depth, 0.0))
    if c is not None:
        paths["confidence"] = out / "confidence" / f"{name}.png"
        write_confidence_png(paths["confidence"], c)
    paths["color"] = out / "color" / f"{name}.png"
    write_image(paths["color"], colorize_disparity(d, max_disparity))
    if cloud is not None:
        if camera is None or depth is None:
            raise UsageError("--pointcloud: needs the camera's focal length and baseline "
                             "(--calib, or --focal and --baseline)")
        focal, baseline, doffs = camera
        keep = (depth > 0) & (depth <= cloud.max_depth)
        points = disparity_to_camera_points(d, focal, baseline, *cloud.principal, doffs,
                                            mask=keep)
        colors = to_uint8(cloud.colors)[keep]
        paths["pointcloud"] = out / "pointcloud" / f"{name}.ply"
        write_ply(paths["pointcloud"], points, colors, None if c is None else c[keep])
    return paths


def check_model_options(args: argparse.Namespace) -> None:
    if not 0 < args.scale <= 1:
        raise UsageError(f"--scale: expected a number in (0, 1], got {args.scale}")


def _max_disparity(value: str) -> float | str | None:
    """``--max-disparity``: 'auto', 'model' (None: the network's own) or a positive number."""
    if value in ("auto", "model"):
        return None if value == "model" else value
    try:
        number = float(value)
    except ValueError:
        number = float("nan")
    if not number > 0:
        raise UsageError(f"--max-disparity: expected 'auto', 'model' or a positive number of "
                         f"px, got {value!r}")
    return number


def _check_output_options(args: argparse.Namespace) -> None:
    if not 0 <= args.min_confidence <= 1:
        raise UsageError(f"--min-confidence: expected a number in [0, 1], got "
                         f"{args.min_confidence}")
    if not args.max_depth > 0:
        raise UsageError(f"--max-depth: expected a positive number of metres, got "
                         f"{args.max_depth}")
    if args.principal is not None:
        if args.focal is None:
            raise UsageError("--principal: only with --focal and --baseline (a calibration "
                             "gives its own principal point)")
        if not all(math.isfinite(v) for v in args.principal):
            raise UsageError(f"--principal: expected two finite numbers (px), got "
                             f"{args.principal}")


def run(args: argparse.Namespace) -> int:
    from lsn.files import remove_stale_temporaries

    check_model_options(args)
    if args.folder is not None:
        if args.left is not None or args.lidar is not None:
            raise UsageError("--folder: give either a folder or LEFT RIGHT (with --lidar), "
                             "not both")
        frames = folder_frames(Path(args.folder))
        calib = _existing(args.calib, "--calib")
        if calib is not None:
            for frame in frames:
                frame.calib = frame.calib or calib
    else:
        if args.left is None or args.right is None:
            raise UsageError("expected LEFT and RIGHT images, or --folder DIR")
        left, right = _existing(args.left, "LEFT"), _existing(args.right, "RIGHT")
        frames = [Frame(left.stem, left, right, _existing(args.lidar, "--lidar"),
                        _existing(args.lidar_right, "--lidar-right"),
                        _existing(args.calib, "--calib"))]
    if (args.focal is None) != (args.baseline is None) or (
            args.focal is not None and not (args.focal > 0 and args.baseline > 0)):
        raise UsageError(f"--focal, --baseline: expected both, positive (px, m), got "
                         f"{args.focal}, {args.baseline}")
    _check_output_options(args)
    max_disparity = _max_disparity(args.max_disparity)
    device = apply_runtime_options(args)
    folder = args.folder is not None
    cameras = tuple(args.cameras)

    def load(frame: Frame) -> LoadedFrame:
        where = f"frame {frame.name!r}: " if folder else ""
        loaded = load_frame(frame, cameras=cameras, focal=args.focal, baseline=args.baseline,
                            principal=args.principal, where=where)
        if args.pointcloud and loaded.camera is None:
            raise UsageError(f"--pointcloud: {where}needs the camera's focal length and "
                             "baseline: give --calib (a calibration file) or --focal and "
                             "--baseline")
        return loaded

    out = Path(args.out)
    todo = frames
    if folder and not args.overwrite:
        for kind in OUTPUT_KINDS:
            remove_stale_temporaries(out / kind)
        todo = [f for f in frames if not outputs_complete(out, f, args)]
        if len(todo) < len(frames):
            print(f"lsn infer: {len(frames) - len(todo)} of {len(frames)} frames already have "
                  f"all their outputs under {str(out)!r}: skipped (--overwrite to redo them)",
                  flush=True)
    failed: list[str] = []

    def attempt(frame: Frame) -> LoadedFrame | None:
        """The frame read; in a folder, an unreadable one is reported and skipped."""
        try:
            return load(frame)
        except (UsageError, InputError) as error:
            if not folder:
                raise
            failed.append(frame.name)
            print(f"lsn infer: skipped: {error}", file=sys.stderr, flush=True)
            return None

    frames_left = iter(todo)
    first = None
    for frame in frames_left:  # bad input is reported before the model is built
        first = attempt(frame)
        if first is not None:
            break
    if first is None:
        return _summary(failed, len(todo))
    net = load_model_from_args(args, device)
    position = {id(f): i + 1 for i, f in enumerate(todo)}
    started = time.perf_counter()
    done = 0
    writing = None
    # the next frame is read and the last one written in background threads while the
    # network runs on this one
    with ThreadPoolExecutor(1, thread_name_prefix="lsn-read") as reader, \
            ThreadPoolExecutor(1, thread_name_prefix="lsn-write") as writer:
        current: tuple[Frame, LoadedFrame | None] | None = (frame, first)
        while current is not None:
            frame, loaded = current
            upcoming = next(frames_left, None)
            reading = None if upcoming is None else reader.submit(attempt, upcoming)
            if loaded is not None:
                begin = time.perf_counter()
                result = _fuse(loaded, net, args, max_disparity, frame, failed, folder)
                if writing is not None:
                    writing.result()  # an error writing the last frame stops the run
                    writing = None
                if result is not None:
                    done += 1
                    writing = writer.submit(_write, out, frame, loaded, result, args,
                                            f"[{position[id(frame)]}/{len(todo)}]", begin,
                                            started, done)
            current = None if reading is None else (upcoming, reading.result())
        if writing is not None:
            writing.result()
    return _summary(failed, len(todo))


OUTPUT_KINDS = ("disparity", "depth", "confidence", "color", "pointcloud")


def outputs_complete(out: Path, frame: Frame, args: argparse.Namespace) -> bool:
    """Whether every output this run would write for ``frame`` is there (each file is
    written atomically, so one that exists is whole): disparity, confidence and colour,
    depth where the camera is known (a calibration or --focal), the point cloud with
    --pointcloud."""
    kinds = ["disparity", "confidence", "color"]
    if frame.calib is not None or args.focal is not None:
        kinds.append("depth")
    if args.pointcloud:
        kinds.append("pointcloud")
    return all((out / kind / f"{frame.name}.{'ply' if kind == 'pointcloud' else 'png'}"
                ).is_file() for kind in kinds)


def _fuse(loaded: LoadedFrame, net, args: argparse.Namespace, max_disparity, frame: Frame,
          failed: list[str], folder: bool):
    """:func:`lsn.fuse` on one frame; in a folder, a frame it rejects is reported, added to
    ``failed`` and skipped (None)."""
    from lsn.fusion import fuse

    if loaded.scan is not None:  # a raw scan: lsn.fuse projects it with the calibration
        lidar = {"lidar_left": loaded.scan, "calibration": loaded.calibration}
    else:
        lidar = {"lidar_left": loaded.lidar_left, "lidar_right": loaded.lidar_right}
    try:
        return fuse(loaded.left, loaded.right, **lidar, model=net, predict_scale=args.scale,
                    max_disparity=max_disparity,
                    classical=None if args.classical == "none" else args.classical,
                    bf16=args.bf16, clean_lidar=args.clean_lidar, progress=False,
                    seed=0 if args.seed is None else args.seed, return_details=True)
    except InputError as error:
        if not folder:
            raise
        failed.append(frame.name)
        print(f"lsn infer: skipped: frame {frame.name!r}: {error}", file=sys.stderr,
              flush=True)
        return None


def _write(out: Path, frame: Frame, loaded: LoadedFrame, result, args: argparse.Namespace,
           where: str, begin: float, started: float, done: int) -> None:
    """Write one frame's outputs and print its line (in the writer thread)."""
    cloud = None
    if args.pointcloud:
        cloud = CloudOptions(loaded.left, loaded.principal, args.max_depth)
    paths = write_outputs(out, frame.name, result.disparity, loaded.camera, args.color_max,
                          confidence=result.confidence, min_confidence=args.min_confidence,
                          cloud=cloud)
    now = time.perf_counter()
    height, width = loaded.left.shape[:2]
    print(f"{where} {frame.name}: {width}x{height}, {loaded.lidar_points} Lidar points, "
          f"{now - begin:.1f} s, {done / (now - started):.2f} frames/s -> "
          + ", ".join(str(p) for p in paths.values()), flush=True)


def _summary(failed: list[str], total: int) -> int:
    """Exit code 0, or 1 with a line naming the frames that were skipped for bad input."""
    if not failed:
        return 0
    names = ", ".join(repr(name) for name in failed[:10]) + (", ..." if len(failed) > 10 else "")
    print(f"lsn infer: {len(failed)} of {total} frames skipped for bad input: {names}",
          file=sys.stderr, flush=True)
    return 1
