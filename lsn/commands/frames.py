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
    # a recording's own calibration (bag_calibrations): a lsn Calibration of its rectified
    # pair, or the lsn.rig.Rig that rectifies its raw pair (instead of load_frame's rig)
    calibration: object = None
    rig: object = None
    recording: Path | None = None  # the bag or folder it is of (--bag, --folder), or None
    stamp: int | None = None  # a recording's left image's header stamp, ns


def recording_name(path: Path) -> str:
    """The name of a recording's subfolder when several go to one output folder: a bag's stem
    (``drive.mcap``, ``drive.bag``, a ROS 2 bag folder ``drive``: ``drive``), a folder's
    name."""
    return path.stem if path.is_file() else path.name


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
    ``image_0R/data/*.png`` (``cameras``), ``velodyne_points/data/*.bin`` (or ``.txt``, the
    text scans) where there, and the date folder above it (``calib_cam_to_cam.txt``,
    ``calib_velo_to_cam.txt``) as the calibration; a frame is a stem both cameras have."""
    from lsn.data.folder import IMAGE_SUFFIXES, POINT_SUFFIXES, find_file

    left, right = (root / f"image_{c:02d}" / "data" for c in cameras)
    if not right.is_dir():
        raise UsageError(f"--folder: the KITTI drive {str(root)!r} has {left.parent.name}/ but "
                         f"no {right.parent.name}/data (--cameras {cameras[0]} {cameras[1]})")
    calib = root.parent if (root.parent / "calib_cam_to_cam.txt").is_file() else None
    scans = root / "velodyne_points" / "data"
    frames = []
    for stem, image in _images(left).items():
        other = find_file(right, stem, IMAGE_SUFFIXES)
        if other is not None:
            frames.append(Frame(stem, image, other, find_file(scans, stem, POINT_SUFFIXES),
                                None, calib))
    return frames


def _images(folder: Path) -> dict[str, Path]:
    """``{stem: path}`` of the images in ``folder``, by name ({} without the folder)."""
    from lsn.data.folder import IMAGE_SUFFIXES

    return {p.stem: p for p in sorted(folder.iterdir())
            if p.suffix.lower() in IMAGE_SUFFIXES} if folder.is_dir() else {}


def _listed(names: list[str], shown: int = 5) -> str:
    """The first ``shown`` of ``names`` and ", ..." for the others."""
    return ", ".join(names[:shown]) + (", ..." if len(names) > shown else "")


def check_matched(root: Path, frames: list[Frame], images: tuple[Path, Path],
                  lidar: dict[Path, tuple[str, ...]], command: str) -> None:
    """Say on one line (``lsn COMMAND: warning: ...`` on stderr) what a folder's frames leave
    out: images of one side without the other's (dropped), frames without a Lidar file where
    the folder has one (stereo only), files of the Lidar folders that no frame reads (named
    as no pair, or of another kind than the folder's ``lidar[folder]`` suffixes); each
    counted, a few named. A folder whose Lidar folders hold files none of which is a frame's
    is refused (UsageError): it would run stereo-only. ``images``: the left and right image
    folders."""
    def rel(path: Path) -> str:
        return path.relative_to(root).as_posix() + "/"

    def named(folder: Path) -> str:  # the files a frame of the folder reads
        kinds = lidar[folder]
        return f"{rel(folder)}NAME{kinds[0]}" + (f" (or {', '.join(kinds[1:])})"
                                                  if len(kinds) > 1 else "")

    left, right = (_images(folder) for folder in images)
    used = {frame.lidar for frame in frames}
    with_lidar = {frame.name for frame in frames if frame.lidar is not None}
    files = {folder: [p for p in sorted(folder.iterdir())
                      if p.is_file() and not p.name.startswith(".")]
             for folder in lidar if folder.is_dir()}
    held = [folder for folder in files if files[folder]]
    if held and not with_lidar:
        folder = held[0]
        raise UsageError(f"--folder: {str(root)!r} has {len(files[folder])} files in "
                         f"{rel(folder)} (e.g. {files[folder][0].name!r}) but none is a "
                         f"frame's Lidar: expected {named(folder)}, NAME a pair's name (e.g. "
                         f"{frames[0].name!r})")
    parts = [f"{len(names)} {have} images without a {lack} one (dropped): {_listed(names)}"
             for names, have, lack in ((sorted(set(left) - set(right)), "left", "right"),
                                       (sorted(set(right) - set(left)), "right", "left"))
             if names]
    alone = [frame.name for frame in frames if frame.name not in with_lidar]
    if held and alone:
        parts.append(f"{len(alone)} frames without a file in "
                     f"{' or '.join(rel(f) for f in held)} (stereo only): {_listed(alone)}")
    for folder in held:
        unread = [p.name for p in files[folder] if p not in used and p.stem not in with_lidar]
        if unread:
            parts.append(f"{len(unread)} files in {rel(folder)} that are no frame's Lidar "
                         f"(named as no pair, or not {named(folder)}): {_listed(unread)}")
    if parts:
        print(f"lsn {command}: warning: --folder {str(root)!r}: {len(frames)} frames; "
              + "; ".join(parts), file=sys.stderr, flush=True)


def folder_frames(root: Path, cameras=(2, 3), command: str = "infer") -> list[Frame]:
    """The frames of a folder in :class:`lsn.data.StereoFolder`'s layout (Lidar optional),
    found as the dataset finds them (:func:`lsn.data.folder.find_frames`), or of a KITTI raw
    drive (:func:`kitti_drive_frames`); what they leave out said on a line, a Lidar folder
    none of whose files is a frame's refused (:func:`check_matched`, ``command`` the one
    that says it)."""
    from lsn.data.folder import POINT_SUFFIXES, find_frames

    if not root.is_dir():
        raise UsageError(f"--folder: {str(root)!r} is not a folder")
    if (root / f"image_{cameras[0]:02d}" / "data").is_dir():
        frames = kitti_drive_frames(root, cameras)
        if not frames:
            raise UsageError(f"--folder: no pairs in the KITTI drive {str(root)!r}")
        images = tuple(root / f"image_{c:02d}" / "data" for c in cameras)
        lidar = {root / "velodyne_points" / "data": POINT_SUFFIXES}
    else:
        if not (root / "left").is_dir() or not (root / "right").is_dir():
            raise UsageError(f"--folder: expected {str(root)!r} to hold left/ and right/ image "
                             f"folders, or to be a KITTI raw drive (image_{cameras[0]:02d}/data, "
                             f"image_{cameras[1]:02d}/data)")
        frames = [Frame(f.name, f.left, f.right, f.lidar_left or f.points, f.lidar_right,
                        f.calibration) for f in find_frames(root)]
        if not frames:
            raise UsageError(f"--folder: no pairs under {str(root)!r}: expected left/NAME.png "
                             "and right/NAME.png with the same names")
        images = (root / "left", root / "right")
        lidar = {root / "lidar_left": (".png",), root / "points": POINT_SUFFIXES}
    check_matched(root, frames, images, lidar, command)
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
                        help="with --rig, or with --bag instead of its tf: the Lidar -> left "
                        "camera transform, m, to the rig's physical (unrectified) left camera, "
                        "the one of K1 (a recording's: its CameraInfo's K), not the rectified "
                        "one: 12 or 16 numbers, or KITTI's calib_velo_to_cam.txt (which maps "
                        "to KITTI's camera 0: composed with the calib_cam_to_cam.txt beside "
                        "it); overrides the rig file's")


def rig_from_args(args):
    """The :class:`lsn.rig.Rig` of :func:`add_rig_options`' options, or None without
    ``--rig`` (then ``--rig-right`` must be absent, and ``--lidar-extrinsic`` too but with
    ``--bag`` and no ``--calib``: it then replaces the recording's tf,
    :func:`bag_calibrations`); the recording's calibration options of
    :func:`add_bag_calibration_options` only with ``--bag``."""
    bag = getattr(args, "bag", None)
    for option in ("left_info", "right_info", "rectified"):
        if getattr(args, option, None) and bag is None:
            raise UsageError(f"--{option.replace('_', '-')}: only with --bag (of a "
                             "recording's cameras)")
    if args.rig is None:
        if args.rig_right is not None:
            raise UsageError("--rig-right: only with --rig")
        if args.lidar_extrinsic is not None and (bag is None or args.calib is not None):
            raise UsageError("--lidar-extrinsic: only with --rig, or with --bag without "
                             "--calib (a calibration file gives its own)")
        return None
    from lsn.rig import read_rig

    return read_rig(existing(args.rig, "--rig"), existing(args.rig_right, "--rig-right"),
                    lidar=existing(args.lidar_extrinsic, "--lidar-extrinsic"))


def add_bag_calibration_options(parser: argparse.ArgumentParser) -> None:
    """``--left-info``, ``--right-info`` and ``--rectified``: where a recording's camera
    calibration is and what its images are (:func:`bag_calibrations`)."""
    parser.add_argument("--left-info", default=None, metavar="TOPIC",
                        help="with --bag: the left camera's sensor_msgs/CameraInfo topic "
                        "(default: camera_info beside --left, as ROS drivers publish it: "
                        "/x/left/image_rect_color -> /x/left/camera_info)")
    parser.add_argument("--right-info", default=None, metavar="TOPIC",
                        help="with --bag: the right camera's CameraInfo topic (default: "
                        "beside --right)")
    parser.add_argument("--rectified", action="store_true",
                        help="with --bag: the images are rectified already: used as they are, "
                        "with their CameraInfo's P (default: so where both topics are named "
                        "image_rect*, or both CameraInfo have a P and no distortion D; else "
                        "the CameraInfo pair rectifies them)")


def bag_calibrations(args, found, bag=None) -> list[tuple[object, object]]:
    """Each bag frame of ``found`` (:class:`lsn.recordings.BagFrame`) with the calibration
    the bag holds (:mod:`lsn.recordings.calibration`) where the options give none, as
    ``(calibration, rig)`` for :class:`Frame`:

    - ``--calib``, or ``--rig`` with a Lidar extrinsic (its own or ``--lidar-extrinsic``), or
      ``--rig`` without a Lidar: ``(None, None)``, the options' calibration is used;
    - ``--rig`` without a Lidar extrinsic: the rig with the bag's Lidar transform;
    - else the CameraInfo pair (``--left-info``, ``--right-info``, or beside the image
      topics): rectified images (``--rectified``, topics named ``image_rect*``, or both
      CameraInfo with ``P`` and ``D`` all 0) give the Calibration of their ``P``, used as
      they are; raw ones the :class:`lsn.rig.Rig` that rectifies them.

    The Lidar -> left camera transform is the bag's tf from the cloud's ``frame_id`` to the
    left image's (REP 103 optical frames, :mod:`lsn.recordings.calibration`), at each frame's
    left stamp where a ``/tf`` transform is on the way; ``--lidar-extrinsic`` replaces it.
    A line says what was read; what the frames need and the bag lacks is one error, before
    any frame is read. ``bag``: the bag's path (default ``args.bag``)."""
    from dataclasses import replace

    from lsn.recordings.calibration import (camera_info_rig, is_optical, is_rectified_topic,
                                            read_recorded_calibration, rectified_calibration)
    from lsn.rig import read_extrinsic

    keep = [(None, None)] * len(found)
    given = [f"--{o.replace('_', '-')}" for o in ("left_info", "right_info", "rectified")
             if getattr(args, o)]
    if args.lidar is None and args.lidar_extrinsic is not None:
        raise UsageError("--lidar-extrinsic: only with --lidar TOPIC (a PointCloud2 topic)")
    rig = None
    if args.calib is not None or args.rig is not None:
        if given:
            raise UsageError(f"{given[0]}: the cameras' calibration is "
                             f"{'--calib' if args.calib is not None else '--rig'}'s: give one")
        if args.calib is not None or args.lidar is None:
            return keep
        rig = rig_from_args(args)
        if rig.T_lidar_to_left is not None:
            return keep
    recorded = read_recorded_calibration(args.bag if bag is None else bag, args.left_topic,
                                         args.right_topic, args.lidar, left_info=args.left_info,
                                         right_info=args.right_info, cameras=rig is None)
    cameras = (recorded.left, recorded.right)
    if rig is None and None in cameras:
        missing = " and ".join(repr(t) for t, c in zip(recorded.info_topics, cameras) if c is None)
        if args.lidar is not None:
            raise UsageError(
                f"--lidar: projecting the scan needs the cameras' calibration; the bag has no "
                f"sensor_msgs/CameraInfo on {missing} (the bag's CameraInfo topics: "
                f"{', '.join(recorded.info_in_bag) or 'none'}): give --left-info TOPIC and "
                "--right-info TOPIC, or --calib or --rig")
        print(f"lsn infer: no CameraInfo on {missing}: the images are used as they are, "
              "without depth (--focal and --baseline give one)", flush=True)
        return keep
    rectified = None if rig is not None else (
        "--rectified" if args.rectified else
        "their topics are named image_rect*" if all(
            is_rectified_topic(t) for t in (args.left_topic, args.right_topic)) else
        "their CameraInfo have P and no distortion" if all(c.undistorted for c in cameras)
        else None)

    def calibrated(T_lidar_to_left):
        if rig is not None:
            return None, replace(rig, T_lidar_to_left=T_lidar_to_left)
        if rectified:
            return rectified_calibration(*cameras, T_lidar_to_left), None
        return None, camera_info_rig(*cameras, T_lidar_to_left)

    said = ("the rig of --rig" if rig is not None else
            f"cameras {recorded.info_topics[0]}, {recorded.info_topics[1]}: " + (
                f"rectified images ({rectified}), used as they are" if rectified else
                f"raw images ({cameras[0].model}), rectified with them"))
    if args.lidar is None:
        out = [calibrated(None)] * len(found)
    elif args.lidar_extrinsic is not None:
        try:
            extrinsic = read_extrinsic(existing(args.lidar_extrinsic, "--lidar-extrinsic"),
                                       cameras[0].K)
        except InputError as error:
            raise UsageError(f"--lidar-extrinsic: {error}") from None
        out = [calibrated(extrinsic)] * len(found)
        said += f"; Lidar -> left camera of --lidar-extrinsic {args.lidar_extrinsic}"
    else:
        chain = recorded.lidar_chain()
        static = recorded.tree.is_static(chain)
        out = ([calibrated(recorded.lidar_to_camera(0))] * len(found) if static else
               [calibrated(recorded.lidar_to_camera(f.stamps["left"])) for f in found])
        said += (f"; Lidar {' -> '.join(chain)}"
                 + ("" if is_optical(recorded.image_frame) else
                    " -> its optical frame (REP 103: the image's frame is not an "
                    "*_optical_frame but a body frame, x forward, y left, z up)")
                 + (" by /tf_static" if static else " by /tf at each frame's left stamp"))
    calibration = out[0][0] if out[0][0] is not None else out[0][1].calibration
    print(f"lsn infer: calibration from the bag: {said}; f {calibration.focal:.2f} px, "
          f"baseline {calibration.baseline:.4f} m", flush=True)
    return out


def read_image_arg(path: Path, what: str):
    """``lsn.io.read_image`` with a one-line error naming the argument. (No
    ``warnings.catch_warnings`` here: it is not thread-safe, and the folder reader thread's
    would undo the main thread's capture of lsn's warnings; lsn.io quiets imageio itself.)"""
    from lsn.io import read_image

    try:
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
    the image centre). With a ``rig`` (:class:`lsn.rig.Rig`; the frame's own ``rig``
    first) the pair is raw: it is rectified, and the rig's rectified calibration is the
    frame's; else the frame's own ``calibration``, if any, is."""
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
    rig_name = "--rig" if rig is not None else "--bag"  # --rig's, or the recording's own
    rig = frame.rig if frame.rig is not None else rig
    if rig is not None:
        try:
            left, right = rig.rectify(left, right)
        except ValueError as error:
            raise UsageError(f"{rig_name}: {where}{error}") from None
    height, width = left.shape[:2]
    points = recorded is not None or (frame.lidar is not None
                                      and frame.lidar.suffix.lower() in POINT_SUFFIXES)
    lidar_name = f"{where}lidar" if where else "--lidar"
    calibration = frame.calibration if rig is None else rig.calibration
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
