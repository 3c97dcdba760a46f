"""``lsn check-calibration``: does a rig's Lidar agree with its images? One frame's check of
the Lidar-camera extrinsic (:func:`lsn.check_calibration`): the best correction found, the
score with and without it, and a verdict, "ok" or "off". With ``--folder`` or ``--bag``, the
check over several frames of a recording (:func:`lsn.alignment.check_recording`): one
correction for all of them with its intervals, and whether the scans of the neighbouring frames
explain the images better (a Lidar out of step with the cameras)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lsn.commands import UsageError, said_warnings

NAME = "check-calibration"
HELP = ("check a rig's Lidar-camera calibration on one frame or a recording: the best "
        "correction and a verdict")
EXAMPLE = """lsn check-calibration --left l.png --right r.png --lidar scan.bin --calib calib.txt
lsn check-calibration --left l.png --right r.png --lidar scan.pcd --rig stereo.yaml --json c.json
lsn check-calibration --folder 2011_09_26/2011_09_26_drive_0009_sync --frames 10
lsn check-calibration --bag run.bag --left /left/image --right /right/image --lidar /points \\
    --calib calib.txt"""

FRAMES = 10
"""How many frames of a recording are checked by default."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from lsn.commands.frames import add_bag_tolerances, add_rig_options

    parser.add_argument("--left", default=None,
                        help="the left image (rectified, or raw with --rig); with --bag its topic")
    parser.add_argument("--right", default=None, help="the right image; with --bag its topic")
    parser.add_argument("--lidar", default=None,
                        help="the scan (.bin, .npy, .txt, .pcd, .ply, .las; any point order); "
                        "with --bag its PointCloud2 topic")
    parser.add_argument("--folder", default=None,
                        help="instead of one frame: a recording as a folder (left/, right/, "
                        "points/ and calib files, lsn.data.StereoFolder's layout, or a KITTI raw "
                        "drive as downloaded), checked over --frames of its frames")
    parser.add_argument("--bag", default=None,
                        help="instead of one frame: a ROS bag (pip install 'lsn[ros]') with "
                        "--left, --right image topics and --lidar the PointCloud2 topic")
    parser.add_argument("--frames", type=int, default=None, metavar="N",
                        help=f"with --folder or --bag: how many frames to check, spread evenly "
                        f"over the recording (default {FRAMES}; at least 2)")
    add_bag_tolerances(parser)
    parser.add_argument("--calib", default=None,
                        help="a rectified calibration (KITTI's files or lsn's format)")
    add_rig_options(parser)
    parser.add_argument("--cameras", type=int, nargs=2, default=(2, 3), metavar=("L", "R"),
                        help="KITTI camera ids of the images (default: 2 3)")
    parser.add_argument("--json", default=None, metavar="FILE",
                        help="also write the result as JSON (verdict, rotation_deg, "
                        "translation_m, scores, the corrected T_velo_to_cam; over a recording "
                        "also the intervals, each frame's correction and the time offsets)")


def _recording(args: argparse.Namespace):
    """The frames of ``--folder`` or ``--bag`` (:class:`lsn.commands.frames.Frame`) and, for
    a bag, each frame's scan stamp (int ns, as :class:`lsn.recordings.BagFrame` holds them;
    None for a folder)."""
    from lsn.commands.frames import Frame, existing, folder_frames

    if args.bag is not None:
        from lsn.recordings import bag_frames

        if args.folder is not None:
            raise UsageError("--bag, --folder: give one recording")
        if not args.left or not args.right or not args.lidar:
            raise UsageError("--bag: needs --left TOPIC, --right TOPIC and --lidar TOPIC (the "
                             "two image topics and the PointCloud2)")
        found, pairing = bag_frames(existing(args.bag, "--bag"), args.left, args.right,
                                    args.lidar, pair_tolerance=args.pair_tolerance,
                                    scan_tolerance=args.scan_tolerance)
        print(f"lsn check-calibration: {args.bag}: {pairing}; {len(found)} frames", flush=True)
        calib = existing(args.calib, "--calib")
        return ([Frame(f.name, None, None, calib=calib, source=f.load) for f in found],
                [f.stamps["lidar"] for f in found])
    if args.left is not None or args.right is not None or args.lidar is not None:
        raise UsageError("--folder: give either a folder or --left, --right, --lidar, not both")
    frames = folder_frames(Path(args.folder), tuple(args.cameras), "check-calibration")
    calib = existing(args.calib, "--calib")
    for frame in frames:
        frame.calib = frame.calib or calib
        if frame.lidar is None:
            raise UsageError(f"--folder: frame {frame.name!r} has no scan; the check needs "
                             "every frame's Lidar points")
    return frames, None


def _check_recording(args: argparse.Namespace, rig):
    import numpy as np

    from lsn.alignment import RecordedFrame, check_recording
    from lsn.commands.frames import load_frame

    count = FRAMES if args.frames is None else args.frames
    if count < 2:
        raise UsageError(f"--frames: expected at least 2 frames, got {count}")
    frames, stamps = _recording(args)
    if len(frames) < 2:
        raise UsageError(f"--{'bag' if args.bag else 'folder'}: expected a recording of at "
                         f"least 2 frames with scans, got {len(frames)}")
    if rig is not None and any(f.calib is not None for f in frames):
        raise UsageError("--rig: the rig's calibration replaces --calib (and a folder's calib "
                         "files): give one")
    chosen = sorted(set(np.linspace(0, len(frames) - 1, min(count, len(frames)))
                        .round().astype(int).tolist()))

    print(f"lsn check-calibration: checking {len(chosen)} of {len(frames)} frames",
          flush=True)
    loaded = {}

    def load(i: int):
        """Frame ``i`` read (once), or None past the recording's ends."""
        if not 0 <= i < len(frames):
            return None
        if i not in loaded:
            loaded[i] = load_frame(frames[i], cameras=tuple(args.cameras), rig=rig,
                                   where=f"{frames[i].name}: ")
            if loaded[i].scan is None or loaded[i].calibration is None:
                raise UsageError(f"frame {frames[i].name}: expected a scan with a calibration "
                                 "(--calib or --rig, or the folder's calib files)")
        return loaded[i]

    recorded = []
    for i in chosen:
        this, before, after = load(i), load(i - 1), load(i + 1)
        gaps = (None, None) if stamps is None else (   # s, from the stamps' ns
            None if before is None else (stamps[i] - stamps[i - 1]) / 1e9,
            None if after is None else (stamps[i + 1] - stamps[i]) / 1e9)
        recorded.append(RecordedFrame(this.left, this.right, this.scan, this.calibration,
                                      None if before is None else before.scan,
                                      None if after is None else after.scan, *gaps,
                                      name=frames[i].name))
    with said_warnings("check-calibration"):
        return check_recording(recorded)


def run(args: argparse.Namespace) -> int:
    from lsn.alignment import check_calibration
    from lsn.commands.frames import Frame, existing, load_frame, rig_from_args
    from lsn.files import atomic_write_bytes

    rig = rig_from_args(args)
    if args.bag is not None or args.folder is not None:
        if args.bag is not None and (args.calib is None) == (rig is None):
            raise UsageError("--calib, --rig: give one (the calibration to check)")
        found = _check_recording(args, rig)
    else:
        if args.frames is not None:
            raise UsageError("--frames: only with --folder or --bag (a recording)")
        if (args.calib is None) == (args.rig is None):
            raise UsageError("--calib, --rig: give one (the calibration to check)")
        for option in ("left", "right", "lidar"):
            if getattr(args, option) is None:
                raise UsageError(f"--{option}: needed for one frame (or give --folder or "
                                 "--bag for a recording)")
        frame = Frame("frame", existing(args.left, "--left"), existing(args.right, "--right"),
                      existing(args.lidar, "--lidar"), None, existing(args.calib, "--calib"))
        loaded = load_frame(frame, cameras=tuple(args.cameras), rig=rig)
        if loaded.scan is None:
            raise UsageError(f"--lidar: expected a scan (points), got a disparity map "
                             f"({args.lidar})")
        with said_warnings("check-calibration"):
            found = check_calibration(loaded.left, loaded.right, loaded.scan,
                                      loaded.calibration)
    print(found)
    if args.json:
        atomic_write_bytes(Path(args.json), (json.dumps(found.to_json(), indent=1) + "\n").encode())
    return 0
