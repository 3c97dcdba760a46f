"""``lsn check-calibration``: does a rig's Lidar agree with its images? One frame's check of
the Lidar-camera extrinsic (:func:`lsn.check_calibration`): the best small correction found,
the score with and without it, and a verdict, "ok" or "off"."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lsn.commands import UsageError

NAME = "check-calibration"
HELP = "check a rig's Lidar-camera calibration on one frame: the best correction and a verdict"
EXAMPLE = """lsn check-calibration --left l.png --right r.png --lidar scan.bin --calib calib.txt
lsn check-calibration --left l.png --right r.png --lidar scan.pcd --rig stereo.yaml --json c.json"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from lsn.commands.frames import add_rig_options

    parser.add_argument("--left", required=True, help="the left image (rectified, or raw with --rig)")
    parser.add_argument("--right", required=True, help="the right image")
    parser.add_argument("--lidar", required=True,
                        help="the scan (.bin, .npy, .pcd, .ply, .las), in the order it was written")
    parser.add_argument("--calib", default=None,
                        help="a rectified calibration (KITTI's files or lsn's format)")
    add_rig_options(parser)
    parser.add_argument("--cameras", type=int, nargs=2, default=(2, 3), metavar=("L", "R"),
                        help="KITTI camera ids of the images (default: 2 3)")
    parser.add_argument("--json", default=None, metavar="FILE",
                        help="also write the result as JSON (verdict, rotation_deg, "
                        "translation_m, scores, the corrected T_velo_to_cam)")


def run(args: argparse.Namespace) -> int:
    from lsn.alignment import check_calibration
    from lsn.commands.frames import Frame, existing, load_frame, rig_from_args
    from lsn.files import atomic_write_bytes

    if (args.calib is None) == (args.rig is None):
        raise UsageError("--calib, --rig: give one (the calibration to check)")
    rig = rig_from_args(args)
    frame = Frame("frame", existing(args.left, "--left"), existing(args.right, "--right"),
                  existing(args.lidar, "--lidar"), None, existing(args.calib, "--calib"))
    loaded = load_frame(frame, cameras=tuple(args.cameras), rig=rig)
    if loaded.scan is None:
        raise UsageError(f"--lidar: expected a scan (points), got a disparity map ({args.lidar})")
    found = check_calibration(loaded.left, loaded.right, loaded.scan, loaded.calibration)
    print(found)
    if args.json:
        atomic_write_bytes(Path(args.json), (json.dumps(found.to_json(), indent=1) + "\n").encode())
    return 0
