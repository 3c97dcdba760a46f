"""``lsn infer``: dense disparity for a stereo pair or a folder of pairs, with optional Lidar.

Each frame goes through :func:`lsn.fuse`, the library's main entry point: the network (the
one ``--model`` / ``--checkpoint`` load) merged with a census SGM guided by the same Lidar
where that is sure (``--classical sgbm``: OpenCV's SGBM instead; ``none``: the network
alone). A raw scan (``--lidar scan.bin`` with
``--calib``) is handed to it as points with the calibration, which projects them into both
views; a Lidar disparity PNG is used as it is.

``--bag`` reads a ROS 1 or ROS 2 bag instead (:mod:`lsn.recordings`: ``--left``/``--right``
image topics, ``--lidar`` a PointCloud2 topic, paired by nearest stamp; 16-bit images divided
by ``2**bits - 1``, ``--bit-depth`` or the pair's own range, said on a line); ``--rig`` rectifies
unrectified images with their OpenCV, Kalibr or ROS calibration (:mod:`lsn.rig`);
``--folder`` also takes a KITTI raw drive as downloaded.

Several recordings run as one: ``--bag A.mcap B.bag ...`` or ``--folder D1 D2 ...`` (each bag
opened once, its stamps paired once: :class:`lsn.recordings.bag.OpenBag`); into one
``--out`` their frames are named ``RECORDING/NAME``, the recording's name its bag's stem or
its folder's name (:func:`lsn.commands.frames.recording_name`), a frame's NAME as with one
recording (a bag's: its left stamp in ns). A later run may add recordings to such a folder
with the same other options (:mod:`lsn.commands.manifest`). ``--shard I/N`` makes every N-th
frame from the I-th (0-based) of the run's frames, the recordings in the order of their
absolute paths and each one's frames in their order: N processes (a Slurm array's tasks) with
I = 0 .. N-1 and the same options make every frame once, into one ``--out``.

Outputs, one file per frame under ``--out`` (the frame's name is the left image's stem;
``RECORDING/NAME`` with several recordings)::

    OUT/disparity/NAME.png   KITTI 16-bit disparity (px x 256, 0 = no value), the input's size
    OUT/depth/NAME.png       KITTI 16-bit depth (m x 256, 0 = no value), where focal and
                             baseline are known (a calibration, or --focal and --baseline);
                             --depth-format mm16: a 16UC1 PNG of millimetres (0 = no value),
                             ROS's and Open3D's; m32: NAME.tiff, 32FC1 metres, NaN = no value
    OUT/depth_sigma/NAME.png KITTI 16-bit depth uncertainty (m x 256) beside the depth:
                             sigma_Z = Z^2 sigma_d / (f B), sigma_d the Gaussian sigma that
                             the confidence implies (lsn.merging.calibration.disparity_sigma)
    OUT/confidence/NAME.png  16-bit grey confidence of the disparity: round(c x 65535) for c in
                             [0, 1] (lsn.io.read_confidence_png reads it),
                             every pixel, whatever --min-confidence; with a classical matcher
                             the calibrated probability that the pixel is within 3 px;
                             with depth_sigma/, written only where lsn.fuse gives a
                             confidence: in the settings where its calibration was measured
                             (the shipped network at lsn.fuse's defaults...; a line says
                             so before the first frame, docs/accuracy.md)
    OUT/color/NAME.png       colour preview of the disparity (turbo; no value = black), under
                             a title, over a colour bar in px
    OUT/rect/NAME.png        the rectified left image (8-bit RGB), the one the maps are of
    OUT/camera_info.yaml     where the camera is known: the rectified left camera, ROS's
                             camera_info YAML (K; D zero, plumb_bob; R identity; P = [K | 0]);
                             a frame whose camera differs from it (a calibration per frame)
                             has its own, OUT/camera_info/NAME.yaml
    OUT/lsn-run.json         lsn's version, the network weights' sha256 and every option
                             that changes the outputs (lsn.commands.manifest), written at the
                             first frame: a run with other options into OUT is refused (exit
                             2, naming them; --overwrite makes every frame again)
    OUT/pointcloud/NAME.ply  with --pointcloud: the fused depth as coloured points, binary
                             little-endian PLY (lsn.pointcloud.write_ply): float x, y, z (m),
                             uchar red, green, blue (the left image), float confidence
    OUT/lidar/NAME.npz       where lsn.fuse had Lidar points: each one's pixel, disparity,
                             3D point and whether the fusion kept or dropped it (NumPy
                             arrays: lsn.commands.outputs)

``--min-confidence C`` (0..1, default 0) writes the pixels whose confidence is below C as
"no value": 0 in the disparity and depth PNGs (KITTI's convention), black in the preview,
left out of the point cloud; in a setting where the confidence is withheld it is refused
(exit 2). ``disparity/`` is written last: a frame whose disparity exists is whole.

The point cloud is in the rectified left camera's frame: x right, y down, z forward,
metres, origin at its optical centre. A pixel (u, v) with disparity D > 0 is the point
Z = f B / (D + doffs), X = (u - cx) Z / f, Y = (v - cy) Z / f, with f, cx, cy from the
calibration's P_left (P_left[0, 0], P_left[0, 2], P_left[1, 2]) and B its baseline; or
--focal, --baseline and --principal CX CY (default: the image centre, ((W - 1) / 2,
(H - 1) / 2)). KITTI's P2 has a 4th column too, camera 2's offset from the reference camera
0: the left camera's own frame ignores it (:mod:`lsn.pointcloud`). Points farther than
--max-depth (80 m, KITTI's range: lsn.metrics.MAX_DEPTH, the default of
lsn.pointcloud.disparity_to_camera_points too) are left out. A depth beyond the 255.996 m a
KITTI depth PNG holds (m x 256 in 16 bits), or the 65.535 m of a 16UC1 one, is written there
as 0: each frame's line and the run's last line count those pixels.

``--out-bag OUT.mcap`` also writes every frame into a ROS 2 bag, one mcap file
(:mod:`lsn.recordings.writer`: the rectified image, CameraInfo, the depth and confidence as
32FC1, a stereo_msgs/DisparityImage, the fused points as a PointCloud2 with rgb and
confidence), each message with the frame's header: a recording's left image's stamp and
frame_id; frames of files are stamped by their index at 10 Hz (0, 0.1 s, ...). It is put in
place at the run's end; a resumed run carries the frames done before from the bag an earlier
run left there (not made again; those it lacks are), so the bag holds every frame once.

Every file is written atomically (temporary name + rename). A frame's files that an earlier
run left under ``--out`` and this one does not write again (``depth/`` after a rerun
without ``--calib``) are removed, said on a line: what sits there belongs together. A run
one of whose outputs would be one of its inputs is refused before anything is written.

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
import functools
import math
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

from lsn.commands import (UsageError, add_runtime_options, apply_runtime_options,
                          said_warnings)
from lsn.commands.frames import (Frame, LoadedFrame, add_bag_tolerances, add_rig_options,
                                 existing, folder_frames, load_frame, rig_from_args)
from lsn.commands.model_options import (add_model_options, check_model_options,
                                        load_model_from_args)
from lsn.commands.outputs import (CAMERA_INFO, DEPTH_FORMATS, OUTPUT_KINDS, OutputFolder,
                                  output_path)
from lsn.errors import ConfidenceWithheld, InputError, size_text
from lsn.metrics import MAX_DEPTH

NAME = "infer"
HELP = "dense disparity (and depth) for a stereo pair or a folder, with optional Lidar"
EXAMPLE = """lsn infer left.png right.png --out out/                     # stereo only
lsn infer left.png right.png --lidar scan.bin --calib calib.txt   # Velodyne scan + KITTI calib
lsn infer left.png right.png --lidar lidar.png --focal 721.5 --baseline 0.54   # disparity PNG
lsn infer --folder my_rig/ --out out/ --scale 0.5                 # left/, right/, points/, calib.txt
lsn infer l.png r.png --lidar scan.bin --calib calib.txt --pointcloud --min-confidence 0.3
lsn infer l.png r.png --model lidarstereonet --checkpoint runs/a/last.pt --device cuda --bf16"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("left", nargs="?", help="rectified left image (.png, .jpg, ...)")
    parser.add_argument("right", nargs="?", help="rectified right image, the same size")
    parser.add_argument("--folder", nargs="+", default=None, metavar="DIR",
                        help="instead of a pair: folders (one or more) each with left/ and "
                        "right/ images (same file names) and optionally lidar_left/*.png, "
                        "lidar_right/*.png, points/*.bin, calib.txt or calib/NAME.txt "
                        "(lsn.data.StereoFolder's layout); or a KITTI raw drive as downloaded "
                        "(image_02/data, image_03/data, velodyne_points/data, the date "
                        "folder's calibration); with several, each frame is named FOLDER/NAME "
                        "under --out")
    parser.add_argument("--bag", nargs="+", default=None, metavar="BAG",
                        help="instead of a pair: ROS bags, one or more (ROS 1 .bag, ROS 2 "
                        ".db3/.mcap folder; pip install 'lsn[ros]'; with several each frame is "
                        "named BAG/STAMP under --out, BAG the bag's stem) with --left and "
                        "--right image topics and --lidar a PointCloud2 topic; each left image "
                        "is paired with the right image and the scan nearest in time. The "
                        "calibration is the "
                        "bag's: the cameras' CameraInfo, the Lidar's transform from /tf_static "
                        "and /tf (by the headers' frame_id); --calib, --rig or "
                        "--lidar-extrinsic replace it")
    parser.add_argument("--left", dest="left_topic", default=None, metavar="TOPIC",
                        help="with --bag: the left camera's Image or CompressedImage topic")
    parser.add_argument("--right", dest="right_topic", default=None, metavar="TOPIC",
                        help="with --bag: the right camera's topic")
    add_bag_tolerances(parser)
    from lsn.commands.frames import add_bag_calibration_options

    add_bag_calibration_options(parser)
    parser.add_argument("--bit-depth", type=int, default=None, metavar="BITS",
                        help="with --bag: the bits of the cameras' 16-bit images (mono16, "
                        "rgb16, 16-bit Bayer or PNG), e.g. 12: each is divided by 2^BITS - 1 "
                        "(default: the fewest bits, 8 at least, that hold the pair's largest "
                        "value; a line says which when it changes)")
    parser.add_argument("--lidar", default=None,
                        help="the pair's Lidar: a scan (.bin float32 x,y,z,r, .npy N x 3|4, "
                        ".txt rows x y z [r], .pcd, .ply, .las/.laz; needs --calib or --rig) or "
                        "a left-view disparity map as a KITTI 16-bit PNG (px x 256, 0 = no "
                        "point)")
    parser.add_argument("--lidar-right", default=None,
                        help="the right view's Lidar disparity PNG (default: projected from "
                        "the scan, or the left map forward-warped)")
    parser.add_argument("--calib", default=None,
                        help="calibration: a KITTI object/odometry/raw file, a KITTI raw date "
                        "folder, or lsn's format (P_left, P_right, T_velo_to_cam); projects "
                        "the scan and gives depth")
    add_rig_options(parser)
    parser.add_argument("--focal", type=float, default=None,
                        help="focal length in px for depth, without a calibration file")
    parser.add_argument("--baseline", type=float, default=None,
                        help="baseline in m for depth, without a calibration file")
    parser.add_argument("--cameras", type=int, nargs=2, default=(2, 3), metavar=("L", "R"),
                        help="KITTI camera ids of the left and right images (default: 2 3)")
    parser.add_argument("--out", default="lsn_infer",
                        help="output folder: disparity/, depth/, confidence/, color/, rect/, "
                        "pointcloud/, camera_info.yaml and lsn-run.json, the options it was "
                        "made with: a run with other options into it is refused "
                        "(default: lsn_infer)")
    parser.add_argument("--overwrite", action="store_true",
                        help="make every frame again, whatever options the folder's were made "
                        "with (its lsn-run.json is rewritten), and replace --out-bag's file "
                        "(default: with --folder or --bag a frame whose outputs are all there "
                        "is skipped, so a stopped run goes on where it stopped)")
    parser.add_argument("--max-disparity", default="auto",
                        help="disparity range searched, px of the input: 'auto' (default: from "
                        "the Lidar's range, or SGBM's without a Lidar; never below the "
                        "network's own), a number (a warning when the Lidar needs more), or "
                        "'model' (the network's own range)")
    parser.add_argument("--color-max", type=float, default=None,
                        help="disparity shown with the last colour of the previews (default: "
                        "each map's largest)")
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
    parser.add_argument("--points-frame", choices=("rectified", "camera", "lidar"),
                        default="rectified",
                        help="the point cloud's frame: the rectified left camera (default), the "
                        "unrectified one the calibration's Lidar transform ends in (a rig's "
                        "left camera; KITTI's camera 0), or the Lidar's")
    parser.add_argument("--max-depth", type=float, default=MAX_DEPTH,
                        help="points farther than this are left out of the point cloud, m "
                        f"(default: {MAX_DEPTH:g}, KITTI's range)")
    parser.add_argument("--depth-format", choices=tuple(DEPTH_FORMATS), default="kitti",
                        help="depth/ and depth_sigma/ as 'kitti' (default: KITTI's 16-bit PNG "
                        "of m x 256, to 255.996 m), 'mm16' (ROS's and Open3D's 16UC1 PNG of "
                        "millimetres, to 65.535 m) or 'm32' (ROS's 32FC1: a float32 TIFF of "
                        "metres, NaN = no value); 0 = no value in the PNGs, a depth beyond "
                        "what they hold is written as 0 and counted")
    parser.add_argument("--out-bag", default=None, metavar="OUT.mcap",
                        help="also write the frames into a ROS 2 bag, one mcap file (Foxglove "
                        "opens it; ros2 bag play -s mcap): the rectified image, CameraInfo, "
                        "32FC1 depth and confidence, a stereo_msgs/DisparityImage and the "
                        "fused points as a PointCloud2, each with the frame's header (a "
                        "recording's left image's; files: stamped at 10 Hz by their index); "
                        "needs the camera (a calibration, or --focal and --baseline) and pip "
                        "install 'lsn[ros]'")
    parser.add_argument("--shard", default=None, metavar="I/N",
                        help="with --folder or --bag: make only every N-th frame from the I-th "
                        "(0 <= I < N) of all the recordings' frames (in a fixed order), for "
                        "N processes into one --out, e.g. a Slurm array: --shard "
                        "$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT")
    parser.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                        help="with --folder or --bag: run on a Ray cluster (pip install "
                        "'lsn[ray]'), ADDRESS 'auto' or ray://HOST:10001 (default: the one "
                        "RAY_ADDRESS names, else a local one), as one --shard a task, each "
                        "on one GPU where the cluster has them (else one CPU), the workers "
                        "writing into --out (a folder they all see)")
    add_model_options(parser)
    add_runtime_options(parser)


CONTRADICTED_WARNING = 0.25
"""The share of the Lidar's points stereo contradicts (``FuseResult.lidar_contradicted``) above
which ``lsn infer`` warns: about twice the most seen on 15 real KITTI frames with their own
calibration (0.02-0.13; 0.04-0.19 with 1 deg of yaw added, so a small error is not warned of:
``lsn check-calibration`` finds those)."""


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


def _shard(value: str | None) -> tuple[int, int]:
    """``--shard I/N`` as ``(I, N)``, 0 <= I < N (None: ``(0, 1)``, every frame)."""
    if value is None:
        return 0, 1
    index, _, count = value.partition("/")
    if not (index.isdigit() and count.isdigit() and int(index) < int(count)):
        raise UsageError(f"--shard: expected I/N, two whole numbers with 0 <= I < N (this "
                         f"process's shard of N, e.g. 0/4), got {value!r}")
    return int(index), int(count)


def _recordings(paths: list[str], option: str) -> list[Path]:
    """The recordings of ``--bag`` or ``--folder``, each once, in the order of their absolute
    paths (what ``--shard`` counts frames in)."""
    found = {existing(path, option).resolve(): None for path in paths}
    return sorted(found)


def _bag_frames(args: argparse.Namespace, opened: list | None = None) -> list[Frame]:
    """The frames of ``--bag``'s bags (:func:`lsn.recordings.bag_frames`, in the order of
    :func:`_recordings`), each bag's pairing printed, each frame with its bag's calibration
    where the options give none (:func:`lsn.commands.frames.bag_calibrations`). Each bag is
    opened once, its frames read from it; ``opened`` (a list) gets its
    :class:`lsn.recordings.bag.OpenBag` to close (else it closes when collected)."""
    from lsn.commands.frames import bag_calibrations
    from lsn.recordings import bag_frames

    if args.left is not None or args.folder is not None:
        raise UsageError("--bag: give bags, folders or LEFT RIGHT, one of them")
    if not args.left_topic or not args.right_topic:
        raise UsageError("--bag: needs --left TOPIC and --right TOPIC (the two image topics; "
                         "--lidar TOPIC for the PointCloud2)")
    if args.lidar_right is not None:
        raise UsageError("--lidar-right: not with --bag (the scan is projected into both views)")
    if args.bit_depth is not None and not 1 <= args.bit_depth <= 16:
        raise UsageError(f"--bit-depth: expected the cameras' bits, 1 to 16, got "
                         f"{args.bit_depth}")
    calib = existing(args.calib, "--calib")
    said = None  # the bits of the 16-bit images last said

    def source(frame) -> tuple:
        nonlocal said
        images = frame.read(args.bit_depth)
        if images.bit_depth is not None and images.bit_depth != said:
            said = images.bit_depth
            how = (f"--bit-depth {args.bit_depth}" if args.bit_depth is not None else
                   "the fewest that hold the pair's largest value; --bit-depth BITS sets them")
            print(f"lsn infer: frame {frame.name!r}: 16-bit images divided by "
                  f"{(1 << said) - 1} ({said} bits: {how})", flush=True)
        return images.left, images.right, images.scan

    frames = []
    given = {Path(b).resolve(): b for b in args.bag}
    for bag in _recordings(args.bag, "--bag"):
        found, pairing = bag_frames(bag, args.left_topic, args.right_topic, args.lidar,
                                    pair_tolerance=args.pair_tolerance,
                                    scan_tolerance=args.scan_tolerance)
        if found and opened is not None:
            opened.append(found[0].opened)
        print(f"lsn infer: {given[bag]}: {pairing}; {len(found)} frames", flush=True)
        if not found:
            raise UsageError(f"--bag: no frame in {given[bag]!r} has both images"
                             + (" and a scan" if args.lidar else "") + " within the tolerances "
                             f"(--pair-tolerance {args.pair_tolerance} s, --scan-tolerance "
                             f"{args.scan_tolerance} s)")
        recorded = bag_calibrations(args, found, bag=found[0].opened)  # read through it
        frames += [Frame(f.name, None, None, calib=calib, source=functools.partial(source, f),
                         calibration=calibration, rig=rig, recording=bag,
                         stamp=f.stamps["left"])
                   for f, (calibration, rig) in zip(found, recorded)]
    return frames


def _rig(args: argparse.Namespace, frames: list[Frame]):
    """The :class:`lsn.rig.Rig` of ``--rig`` (None without), checked against the options."""
    if args.rig is not None:
        if args.calib is not None or any(frame.calib is not None for frame in frames):
            raise UsageError("--rig: the rig's calibration replaces --calib (and a folder's "
                             "calib files): give one")
        if args.focal is not None:
            raise UsageError("--rig: the rig gives the focal length and baseline; drop --focal")
    return rig_from_args(args)


def _check_out_bag(args: argparse.Namespace) -> None:
    """``--out-bag``: a new .mcap file (or --overwrite; with --folder or --bag an earlier
    run's bag, which it resumes), not the input bag, rosbags there, a camera known for a
    pair."""
    from lsn.recordings.writer import check_writable

    path = Path(args.out_bag)
    if path.suffix != ".mcap":
        raise UsageError(f"--out-bag: expected a file name ending in .mcap (the bag is one "
                         f"mcap file), got {args.out_bag!r}")
    if args.bag is not None and any(path.resolve() == Path(b).resolve() for b in args.bag):
        raise UsageError(f"--out-bag: {args.out_bag!r} is an input --bag: give another file")
    if args.shard is not None or args.ray is not None:
        raise UsageError(f"--out-bag: not with --{'shard' if args.ray is None else 'ray'} "
                         f"(each shard would write the whole bag {args.out_bag!r} of its "
                         "frames): run without it")
    if path.exists() and not (path.is_file() and (args.overwrite or args.folder or args.bag)):
        raise UsageError(f"--out-bag: {args.out_bag!r} exists: --overwrite replaces it (at the "
                         "run's end), or give another file")
    if (args.folder is None and args.bag is None and args.calib is None and args.rig is None
            and args.focal is None):
        raise UsageError("--out-bag: needs the camera's focal length and baseline (the bag's "
                         "depth, disparity and points are metric): give --calib, --rig, or "
                         "--focal and --baseline")
    check_writable()


def _check_output_options(args: argparse.Namespace) -> None:
    if args.out_bag is not None:
        _check_out_bag(args)
    if not 0 <= args.min_confidence <= 1:
        raise UsageError(f"--min-confidence: expected a number in [0, 1], got "
                         f"{args.min_confidence}")
    if not args.max_depth > 0:
        raise UsageError(f"--max-depth: expected a positive number of metres, got "
                         f"{args.max_depth}")
    if args.color_max is not None and not 0 < args.color_max < math.inf:
        raise UsageError(f"--color-max: expected a positive finite disparity (px), got "
                         f"{args.color_max}")
    if args.principal is not None:
        if args.focal is None:
            raise UsageError("--principal: only with --focal and --baseline (a calibration "
                             "gives its own principal point)")
        if not all(math.isfinite(v) for v in args.principal):
            raise UsageError(f"--principal: expected two finite numbers (px), got "
                             f"{args.principal}")


def run(args: argparse.Namespace) -> int:
    opened: list = []  # the bags of --bag, each open once for its frames' reads
    try:
        return _run(args, opened)
    finally:
        for bag in opened:
            bag.close()


def _run(args: argparse.Namespace, opened: list) -> int:
    from lsn.files import remove_stale_temporaries

    check_model_options(args)
    shard = _shard(args.shard)
    if args.bag is not None:
        frames = _bag_frames(args, opened)
    elif args.left_topic or args.right_topic:
        raise UsageError("--left, --right: topics of a recording, only with --bag")
    elif args.bit_depth is not None:
        raise UsageError("--bit-depth: of a recording's 16-bit images, only with --bag (an "
                         "image file's own depth scales it)")
    elif args.folder is not None:
        if args.left is not None or args.lidar is not None:
            raise UsageError("--folder: give either a folder or LEFT RIGHT (with --lidar), "
                             "not both")
        frames = []
        for root in _recordings(args.folder, "--folder"):
            frames += [replace(frame, recording=root)
                       for frame in folder_frames(root, tuple(args.cameras))]
        calib = existing(args.calib, "--calib")
        if calib is not None:
            for frame in frames:
                frame.calib = frame.calib or calib
    else:
        if args.left is None or args.right is None:
            raise UsageError("expected LEFT and RIGHT images, or --folder DIR")
        for option, value in (("--shard", args.shard), ("--ray", args.ray)):
            if value is not None:
                raise UsageError(f"{' '.join((option, value)).strip()}: of the frames of "
                                 "--folder or --bag, not of one pair")
        left, right = existing(args.left, "LEFT"), existing(args.right, "RIGHT")
        frames = [Frame(left.stem, left, right, existing(args.lidar, "--lidar"),
                        existing(args.lidar_right, "--lidar-right"),
                        existing(args.calib, "--calib"))]
    if (args.focal is None) != (args.baseline is None) or (
            args.focal is not None and not (args.focal > 0 and args.baseline > 0)):
        raise UsageError(f"--focal, --baseline: expected both, positive (px, m), got "
                         f"{args.focal}, {args.baseline}")
    _check_output_options(args)
    rig = _rig(args, frames)
    max_disparity = _max_disparity(args.max_disparity)
    device = apply_runtime_options(args)
    folder = args.folder is not None or args.bag is not None  # many frames: skip, resume
    cameras = tuple(args.cameras)

    def load(frame: Frame) -> LoadedFrame:
        where = f"frame {frame.name!r}: " if folder else ""
        loaded = load_frame(frame, cameras=cameras, focal=args.focal, baseline=args.baseline,
                            principal=args.principal, where=where, rig=rig)
        if args.pointcloud and loaded.camera is None:
            raise UsageError(f"--pointcloud: {where}needs the camera's focal length and "
                             "baseline: give --calib (a calibration file) or --focal and "
                             "--baseline")
        if args.points_frame != "rectified" and loaded.calibration is None:
            raise UsageError(f"--points-frame {args.points_frame}: {where}needs a calibration "
                             "(--calib or --rig) to leave the rectified camera's frame")
        return loaded

    _refuse_writing_over_inputs(args, frames, folder)
    out = OutputFolder(args, frames, opened)  # a folder made with other options is refused here
    if args.ray is not None:
        if args.shard is not None:
            raise UsageError(f"--shard {args.shard}: not with --ray (it shards the run itself)")
        return _run_on_ray(args, len(frames))
    if shard != (0, 1):
        index, count = shard
        print(f"lsn infer: --shard {index}/{count}: frames {index + 1}, {index + 1 + count}, "
              f"... of {len(frames)}: {len(frames[index::count])} frames", flush=True)
        frames = frames[index::count]
    todo = frames
    if folder and not args.overwrite:
        for temporaries in out.temporary_folders():
            remove_stale_temporaries(temporaries)
        todo = out.undone(frames)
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
    _say_confidence(net, args, first)
    out.begin(net)  # lsn-run.json, the --out-bag bag
    position = {id(f): i + 1 for i, f in enumerate(todo)}
    started = time.perf_counter()
    done = 0
    too_deep = []  # per written frame: its pixels beyond a depth PNG's range
    writing = None
    # the next frame is read and the last one written in background threads while the
    # network runs on this one
    try:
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
                        too_deep.append(writing.result())  # an error writing it stops the run
                        writing = None
                    if result is not None:
                        done += 1
                        writing = writer.submit(_write, out, frame, loaded, result, args,
                                                f"[{position[id(frame)]}/{len(todo)}]", begin,
                                                started, done)
                current = None if reading is None else (upcoming, reading.result())
            if writing is not None:
                too_deep.append(writing.result())
    except KeyboardInterrupt:  # Ctrl-C: the pools have finished the frame being written
        earlier = len(frames) - len(todo)
        print(f"lsn infer: stopped (Ctrl-C): {done} of {len(todo)} frames written"
              + (f" ({earlier} more were done before)" if earlier else "")
              + ("; run the same command again to go on from there" if folder else "")
              + (" (--out-bag: the bag holds the frames written; a rerun adds the others)"
                 if args.out_bag else ""), file=sys.stderr, flush=True)
        out.finish()
        return 130
    out.finish()
    return _summary(failed, len(todo), too_deep, args.depth_format)


def _run_on_ray(args: argparse.Namespace, frames: int) -> int:
    """``--ray``: the run's ``frames`` as Ray tasks (:class:`lsn.cluster.RayCluster`), each
    task this command with ``--shard I/N`` (N: the cluster's GPUs where it has them and the
    device is not ``cpu``, else its CPUs; at most ``frames``), its paths made absolute. Each
    worker opens the bags and pairs their stamps once, skips the frames already done and
    writes into ``--out``; the exit code is the tasks' largest."""
    from lsn.cluster import RayCluster
    from lsn.commands.manifest import PATH_OPTIONS, absolute
    from lsn.errors import InputError

    try:
        with RayCluster(args.ray or None) as cluster:
            gpus = args.device != "cpu" and cluster.slots(gpus=True) > 0
            count = max(1, min(frames, cluster.slots(gpus)))
            paths = {dest: absolute(getattr(args, dest)) for dest in PATH_OPTIONS}
            paths["out"] = str(Path(args.out).resolve())  # the workers' folder, wherever they run
            tasks = [argparse.Namespace(**{**vars(args), **paths, "shard": f"{i}/{count}",
                                           "ray": None}) for i in range(count)]
            print(f"lsn infer: --ray: {frames} frames as {count} tasks (--shard I/{count}), "
                  f"each on one {'GPU' if gpus else 'CPU'}", flush=True)
            codes = cluster.map(run, tasks, gpus=gpus)
    except InputError as error:
        raise UsageError(str(error)) from None
    print(f"lsn infer: --ray: the {count} tasks' exit codes: {' '.join(map(str, codes))}",
          flush=True)
    return max(codes)


def _say_confidence(net, args: argparse.Namespace, first: LoadedFrame) -> None:
    """Say once, before the first frame, where lsn.fuse will withhold the confidence (the
    run's setting is not one where its calibration was measured,
    :mod:`lsn.pipeline.confidence_domain`); with ``--min-confidence`` that is an error."""
    from lsn.pipeline.confidence_domain import is_measuring, setting, withheld
    from lsn.pipeline.fusion import GUIDE_LIDAR, MERGE

    if is_measuring():
        return
    has_lidar = first.scan is not None or first.lidar_left is not None
    reason = withheld(setting(net, None if args.classical == "none" else args.classical, MERGE,
                              scale=args.scale, lidar=has_lidar, guide_lidar=GUIDE_LIDAR,
                              bf16=args.bf16, clean_lidar=args.clean_lidar))
    if reason is None:
        return
    if args.min_confidence > 0:
        raise UsageError(f"--min-confidence {args.min_confidence:g}: lsn.fuse withholds the "
                         f"confidence in this run's setting ({reason}); drop "
                         "--min-confidence, or run in a measured setting (docs/accuracy.md)")
    print(f"lsn infer: no confidence/ nor depth_sigma/: lsn.fuse withholds the confidence in "
          f"this run's setting ({reason})", file=sys.stderr, flush=True)


def _fuse(loaded: LoadedFrame, net, args: argparse.Namespace, max_disparity, frame: Frame,
          failed: list[str], folder: bool):
    """:func:`lsn.fuse` on one frame; in a folder, a frame it rejects is reported, added to
    ``failed`` and skipped (None)."""
    from lsn.pipeline.fusion import fuse

    if loaded.scan is not None:  # a raw scan: lsn.fuse projects it with the calibration
        lidar = {"lidar_left": loaded.scan, "calibration": loaded.calibration}
    else:
        lidar = {"lidar_left": loaded.lidar_left, "lidar_right": loaded.lidar_right}
    try:  # a likely mistake in the input: one line, naming the frame; the confidence
        # withheld is said once before the first frame (_say_confidence)
        with said_warnings("infer", f"frame {frame.name!r}: " if folder else "",
                           skip=(ConfidenceWithheld,)):
            result = fuse(loaded.left, loaded.right, **lidar, model=net, scale=args.scale,
                          max_disparity=max_disparity,
                          classical=None if args.classical == "none" else args.classical,
                          bf16=args.bf16, clean_lidar=args.clean_lidar, progress=False,
                          seed=0 if args.seed is None else args.seed, return_details=True)
        if (result.lidar_contradicted or 0.0) > CONTRADICTED_WARNING:
            print(f"lsn infer: warning: {f'frame {frame.name!r}: ' if folder else ''}"
                  f"{result.lidar_contradicted:.0%} of the Lidar's points are more than 3 px "
                  f"off what stereo alone finds (a well-calibrated KITTI rig: 2-13%): is the "
                  f"Lidar's extrinsic off? lsn check-calibration tells", file=sys.stderr,
                  flush=True)
        return result
    except InputError as error:
        if not folder:
            raise
        failed.append(frame.name)
        print(f"lsn infer: skipped: frame {frame.name!r}: {error}", file=sys.stderr,
              flush=True)
        return None


FRAME_FILES = {"left": "LEFT", "right": "RIGHT", "lidar": "--lidar",
               "lidar_right": "--lidar-right", "calib": "--calib"}
"""A :class:`Frame`'s input files, by the option that names them for a pair."""


def _frame_outputs(args: argparse.Namespace, name: str) -> list[Path]:
    """Every file a run may write for the frame ``name`` under ``--out``, ``disparity/``
    first: each kind of :data:`lsn.commands.outputs.OUTPUT_KINDS`
    (:func:`lsn.commands.outputs.output_path`) and the frame's own
    ``camera_info/NAME.yaml``."""
    out = Path(args.out)
    return ([output_path(out, kind, name, args) for kind in OUTPUT_KINDS]
            + [out / "camera_info" / f"{name}.yaml"])


def _refuse_writing_over_inputs(args: argparse.Namespace, frames: list[Frame],
                                folder: bool) -> None:
    """Before anything is written: refuse (one line) a run any of whose outputs under
    ``--out`` (every frame's, by its name alone or under its recording's, ``RECORDING/NAME``;
    the manifest, camera_info.yaml) is one of its input files (a frame's images, Lidar,
    calibration; --rig, --checkpoint...: the same file by any path or link, by device and
    inode), which writing would destroy (``--out-bag``: :func:`_check_out_bag`)."""
    from lsn.commands.frames import recording_name
    from lsn.commands.manifest import MANIFEST, PATH_OPTIONS

    inputs: dict[tuple[int, int], str] = {}

    def add(path, what: str) -> None:
        if path is not None and Path(path).is_file():
            stat = Path(path).stat()
            inputs.setdefault((stat.st_dev, stat.st_ino), f"{what} {str(path)!r}")

    for frame in frames:
        for field, option in FRAME_FILES.items():
            add(getattr(frame, field), f"the {field.replace('_', ' ')} of frame {frame.name!r}"
                if folder else option)
    for dest in PATH_OPTIONS:
        value = getattr(args, dest, None)
        for path in value if isinstance(value, list) else [value]:
            add(path, "--" + dest.replace("_", "-"))
    out = Path(args.out)
    names = [frame.name for frame in frames] + [
        f"{recording_name(frame.recording)}/{frame.name}" for frame in frames
        if frame.recording is not None]
    outputs = [out / MANIFEST, out / CAMERA_INFO] + [
        path for name in names for path in _frame_outputs(args, name)]
    by_folder: dict[Path, list[Path]] = {}
    for path in outputs:
        by_folder.setdefault(path.parent, []).append(path)
    for parent, paths in by_folder.items():  # a folder listed once, its outputs there stat'ed
        there = set(os.listdir(parent)) if parent.is_dir() else set()
        for path in (path for path in paths if path.name in there and path.exists()):
            stat = path.stat()
            what = inputs.get((stat.st_dev, stat.st_ino))
            if what is not None:
                raise UsageError(f"--out {args.out!r}: expected a folder where no output is "
                                 f"an input, got one whose {path.relative_to(out).as_posix()} "
                                 f"is {what} (writing it would destroy it): give another --out")


def _write(out: OutputFolder, frame: Frame, loaded: LoadedFrame, result,
           args: argparse.Namespace, where: str, begin: float, started: float, done: int) -> int:
    """Write one frame's outputs (and its messages into the --out-bag bag) and print its line
    (in the writer thread); return its pixels with a depth beyond the depth format's range,
    written as 0. The frame's files an earlier run left under ``--out`` are removed first
    (``disparity/`` first: the frame is not whole until this run's is written): those this
    run does not write (depth/ after a run with --calib, into a rerun without) would not
    belong with its disparity; a line names them."""
    earlier = [path for path in _frame_outputs(args, frame.name) if path.is_file()]
    for path in earlier:
        path.unlink()
    written = out.write(frame, loaded, result)
    gone = [path.relative_to(out.path).as_posix() for path in earlier if not path.is_file()]
    if gone:
        print(f"lsn infer: {frame.name}: removed {', '.join(gone)}: an earlier run's, which "
              "this run does not write (they would not belong with its disparity)",
              flush=True)
    now = time.perf_counter()
    print(f"{where} {frame.name}: {size_text(*loaded.left.shape[:2])}, "
          f"{loaded.lidar_points} Lidar points"
          + (f" ({loaded.lidar_hidden} hidden by nearer ones removed)" if loaded.lidar_hidden
             else "")
          + (f", {written.too_deep} px beyond {out.depth_format.limit:.3f} m written as 0 in "
             "depth/" if written.too_deep else "") + f", {now - begin:.1f} s, "
          f"{done / (now - started):.2f} frames/s -> "
          + ", ".join(str(p) for p in written.paths.values()), flush=True)
    return written.too_deep


def _summary(failed: list[str], total: int, too_deep: list[int] | tuple[int, ...] = (),
             depth_format: str = "kitti") -> int:
    """Exit code 0, or 1 with a line naming the frames that were skipped for bad input; a
    warning first counting the pixels (``too_deep``: of each written frame) whose depth was
    beyond the range of ``depth_format``'s files and written as 0."""
    deep = [count for count in too_deep if count]
    if deep:
        form = DEPTH_FORMATS[depth_format]
        print(f"lsn infer: warning: {sum(deep)} pixels in {len(deep)} of {len(too_deep)} "
              f"frames had a depth beyond {form.limit:.3f} m, the most {form.holds} holds: "
              "written as 0 (no value) in depth/ and depth_sigma/ (their disparity is in "
              "disparity/; --depth-format m32 holds any depth)", file=sys.stderr, flush=True)
    if not failed:
        return 0
    names = ", ".join(repr(name) for name in failed[:10]) + (", ..." if len(failed) > 10 else "")
    print(f"lsn infer: {len(failed)} of {total} frames skipped for bad input: {names}",
          file=sys.stderr, flush=True)
    return 1
