"""What ``lsn infer`` reads: the frames of a pair or a folder (:class:`Frame`), each read with
its Lidar and calibration into a :class:`LoadedFrame`, with one-line errors naming the
argument."""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from typing import Callable
from pathlib import Path

from lsn.commands import UsageError
from lsn.errors import InputError, size_text


@dataclass
class Frame:
    """The files of one frame to run."""

    name: str
    left: Path | None
    right: Path | None
    lidar: Path | None = None
    lidar_right: Path | None = None
    calib: Path | None = None
    source: Callable[[], tuple] | None = None  # a recording's (left, right, scan or None)


def existing(path: str | Path | None, what: str) -> Path | None:
    """``path`` as a Path (None stays None); a one-line error naming ``what`` if it does not
    exist."""
    if path is None:
        return None
    path = Path(path)
    if not path.exists():
        raise UsageError(f"{what}: file {str(path)!r} does not exist")
    return path


def kitti_drive_frames(root: Path, cameras=(2, 3)) -> list[Frame]:
    """The frames of a KITTI raw drive as it is downloaded: ``image_0L/data/*.png`` and
    ``image_0R/data/*.png`` (``cameras``), ``velodyne_points/data/*.bin`` where there, and the
    date folder above it (``calib_cam_to_cam.txt``, ``calib_velo_to_cam.txt``) as the
    calibration; a frame is a stem both cameras have."""
    left, right = (root / f"image_{c:02d}" / "data" for c in cameras)
    if not right.is_dir():
        raise UsageError(f"--folder: the KITTI drive {str(root)!r} has {left.parent.name}/ but "
                         f"no {right.parent.name}/data (--cameras {cameras[0]} {cameras[1]})")
    calib = root.parent if (root.parent / "calib_cam_to_cam.txt").is_file() else None
    scans = root / "velodyne_points" / "data"
    frames = []
    for image in sorted(left.glob("*.png")):
        other = right / image.name
        if other.is_file():
            scan = scans / f"{image.stem}.bin"
            frames.append(Frame(image.stem, image, other, scan if scan.is_file() else None,
                                None, calib))
    return frames


def folder_frames(root: Path, cameras=(2, 3)) -> list[Frame]:
    """The frames of a folder in :class:`lsn.data.StereoFolder`'s layout (Lidar optional),
    found as the dataset finds them (:func:`lsn.data.folder.find_frames`), or of a KITTI raw
    drive (:func:`kitti_drive_frames`)."""
    from lsn.data.folder import find_frames

    if not root.is_dir():
        raise UsageError(f"--folder: {str(root)!r} is not a folder")
    if (root / f"image_{cameras[0]:02d}" / "data").is_dir():
        frames = kitti_drive_frames(root, cameras)
        if not frames:
            raise UsageError(f"--folder: no pairs in the KITTI drive {str(root)!r}")
        return frames
    if not (root / "left").is_dir() or not (root / "right").is_dir():
        raise UsageError(f"--folder: expected {str(root)!r} to hold left/ and right/ image "
                         f"folders, or to be a KITTI raw drive (image_{cameras[0]:02d}/data, "
                         f"image_{cameras[1]:02d}/data)")
    frames = [Frame(f.name, f.left, f.right, f.lidar_left or f.points, f.lidar_right,
                    f.calibration) for f in find_frames(root)]
    if not frames:
        raise UsageError(f"--folder: no pairs under {str(root)!r}: expected left/NAME.png and "
                         "right/NAME.png with the same names")
    return frames


def add_bag_tolerances(parser: argparse.ArgumentParser) -> None:
    """``--pair-tolerance`` and ``--scan-tolerance``: how a recording's messages are paired
    by stamp (:func:`lsn.recordings.bag.bag_frames`), s."""
    from lsn.recordings.bag import PAIR_TOLERANCE, SCAN_TOLERANCE

    parser.add_argument("--pair-tolerance", type=float, default=PAIR_TOLERANCE, metavar="S",
                        help="with --bag: the most a right image's stamp may differ from the "
                        f"left's, s (default {PAIR_TOLERANCE:g})")
    parser.add_argument("--scan-tolerance", type=float, default=SCAN_TOLERANCE, metavar="S",
                        help="with --bag: the most a scan's stamp may differ from the pair's, s "
                        f"(default {SCAN_TOLERANCE:g}: half a 10 Hz sweep)")


def add_rig_options(parser) -> None:
    """``--rig``, ``--rig-right`` and ``--lidar-extrinsic``: an unrectified rig's calibration
    (:func:`lsn.rig.read_rig`), for the commands that read a pair."""
    parser.add_argument("--rig", default=None,
                        help="instead of --calib, for unrectified images: the rig's calibration "
                        "(an OpenCV YAML with K1 D1 K2 D2 R T in metres, a Kalibr camchain, or "
                        "the left camera's ROS CameraInfo YAML with --rig-right; OpenCV's "
                        "radial-tangential or fisheye distortion); each pair is rectified "
                        "first (lsn.rig)")
    parser.add_argument("--rig-right", default=None,
                        help="the right camera's ROS CameraInfo YAML, with --rig")
    parser.add_argument("--lidar-extrinsic", default=None, metavar="FILE",
                        help="with --rig: the Lidar -> left camera transform, m, to the rig's "
                        "physical (unrectified) left camera, the one of K1, not the rectified "
                        "one: 12 or 16 numbers, or KITTI's calib_velo_to_cam.txt (which maps "
                        "to KITTI's camera 0: composed with the calib_cam_to_cam.txt beside "
                        "it); overrides the rig file's")


def rig_from_args(args):
    """The :class:`lsn.rig.Rig` of :func:`add_rig_options`' options, or None without
    ``--rig`` (then the other two must be absent)."""
    if args.rig is None:
        for option in ("rig_right", "lidar_extrinsic"):
            if getattr(args, option) is not None:
                raise UsageError(f"--{option.replace('_', '-')}: only with --rig")
        return None
    from lsn.rig import read_rig

    return read_rig(existing(args.rig, "--rig"), existing(args.rig_right, "--rig-right"),
                    lidar=existing(args.lidar_extrinsic, "--lidar-extrinsic"))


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
    except InputError as error:  # lsn.io's own: it names the file and what it reads
        raise UsageError(f"{what}: cannot read {' '.join(str(error).split())}") from None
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
        lidar_hidden: points of a scan removed from the left view as hidden by nearer ones
            (seen through a foreground object from the Lidar's position,
            :func:`lsn.data.geometry.project_lidar`); 0 for a Lidar map.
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
    lidar_hidden: int = 0


def load_frame(frame: Frame, *, cameras=(2, 3), focal=None, baseline=None, principal=None,
               where: str = "", rig=None) -> LoadedFrame:
    """Read one frame (:class:`LoadedFrame`). A scan with a calibration stays raw points for
    :func:`lsn.fuse` to project, unless a right Lidar PNG is given: then its left map is
    projected here. ``principal`` is ``(cx, cy)`` for ``focal`` / ``baseline`` (default:
    the image centre). With a ``rig`` (:class:`lsn.rig.Rig`) the pair is raw: it is
    rectified, and the rig's rectified calibration is the frame's."""
    import torch

    from lsn.data.folder import POINT_SUFFIXES
    from lsn.data.geometry import project_lidar
    from lsn.pipeline.inference import right_lidar_from_left
    from lsn.io import read_points

    left_name, right_name = (f"{where}left", f"{where}right") if where else ("LEFT", "RIGHT")
    recorded = None
    if frame.source is not None:  # a recording's frame: decoded from its messages
        try:
            left, right, recorded = frame.source()
        except InputError as error:
            raise UsageError(f"--bag: {where}{error}") from None
    else:
        left = read_image_arg(frame.left, left_name)
        right = read_image_arg(frame.right, right_name)
    if left.shape != right.shape:
        raise UsageError(f"{right_name}: expected the size of the left image "
                         f"{size_text(*left.shape[:2])}, got {size_text(*right.shape[:2])} "
                         f"({frame.right or 'the right topic'})")
    if rig is not None:
        try:
            left, right = rig.rectify(left, right)
        except ValueError as error:
            raise UsageError(f"--rig: {where}{error}") from None
    height, width = left.shape[:2]
    points = recorded is not None or (frame.lidar is not None
                                      and frame.lidar.suffix.lower() in POINT_SUFFIXES)
    lidar_name = f"{where}lidar" if where else "--lidar"
    calibration = None if rig is None else rig.calibration
    if points and rig is not None and rig.T_lidar_to_left is None:
        raise UsageError(f"{lidar_name}: a point cloud needs the rig's Lidar extrinsic "
                         f"(T_lidar_to_left in the rig file, or --lidar-extrinsic)")
    if frame.calib is not None:
        calibration = read_calibration_arg(frame.calib, f"{where}calib" if where else "--calib",
                                           cameras, need_lidar=points)
        if calibration.image_size is not None and calibration.image_size != (height, width):
            print(f"lsn infer: warning: the calibration is for "
                  f"{size_text(*calibration.image_size)} images, the pair is "
                  f"{size_text(height, width)}", file=sys.stderr)
    loaded = LoadedFrame(left, right, calibration=calibration)
    if frame.lidar is not None or recorded is not None:
        if points:
            if calibration is None:
                raise UsageError(f"{lidar_name}: a point cloud "
                                 f"({frame.lidar.name if frame.lidar else 'the Lidar topic'}) "
                                 "needs a calibration to project it (--calib or --rig)")
            try:
                scan = recorded if recorded is not None else read_points(frame.lidar)
            except ValueError as error:
                raise UsageError(f"{lidar_name}: {error}") from None
            # the left map: the points the message counts, and the input with a right PNG
            # (lsn.fuse warns of the returns it drops when it projects the scan itself)
            projection = project_lidar(torch.from_numpy(scan), calibration, height, width)
            lidar_left = projection.disparity[None]
            loaded.lidar_points, loaded.lidar_hidden = projection.drawn, projection.hidden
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
        raise UsageError(f"{what}: expected a map of the images' size, {size_text(height, width)}, "
                         f"got {size_text(*disparity.shape[:2])} ({path})")
    return torch.from_numpy(disparity)[None, None]
