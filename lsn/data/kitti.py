"""KITTI datasets: raw drives, odometry sequences, object frames, KITTI 2015 and 2012 stereo,
the KITTI 141 subset, depth completion.

Each yields the sample dict of :mod:`lsn.data.sample`. Where a frame has a Velodyne scan,
its Lidar maps come from projecting the scan into both rectified views with the frame's
calibration (Section 3.1: ``d = P T S``, ``D = B f / d``, nearest point per pixel); the scan
can first be thinned to fewer lines (Fig. 6, ``lines`` and ``horizontal_step``).

The paper trains on KITTI odometry (sequences 17 and 20 excluded, as they share frames with
KITTI 2015: ``KittiOdometry(root, exclude=KITTI_2015_OVERLAP_SEQUENCES)``) and evaluates on
the KITTI 141 subset with KITTI 2015 ground truth.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np
import torch

from lsn.data.calibration import (Calibration, read_kitti_object_calibration,
                                  read_kitti_odometry_calibration, read_kitti_raw_calibration)
from lsn.data.geometry import (depth_to_disparity, forward_warp_disparity, lidar_disparity_maps,
                               reduce_lines)
from lsn.data.kitti_constants import KITTI_BASELINE, KITTI_FOCAL_BY_WIDTH, KITTI_LINES
from lsn.data.sample import Sample, StereoDataset, make_sample, no_frames_error
from lsn.errors import InputError
from lsn.io import read_depth_png, read_disparity_png, read_image, read_points, read_raw_image
from lsn.config.registries import DATASETS

PathLike = str | os.PathLike
Transform = Callable[[Sample], Sample]

#: Odometry sequences with frames in KITTI 2015, left out of the paper's training set.
KITTI_2015_OVERLAP_SEQUENCES = (17, 20)


@dataclass(frozen=True)
class PointFrame:
    """A frame with a stereo pair and a Velodyne scan (plus optional ground-truth files)."""

    name: str
    left: Path
    right: Path
    velodyne: Path
    calibration: Calibration | Path  # a Calibration, or a KITTI object calib file
    gt_left: Path | None = None
    gt_noc_left: Path | None = None
    objects: Path | None = None  # KITTI 2015's obj_map: 0 = background, k = the k-th car
    drive: str | None = None     # the raw drive it was recorded in


@dataclass(frozen=True)
class StereoFrame:
    """A frame with a stereo pair and optional ground-truth disparity files."""

    name: str
    left: Path
    right: Path
    gt_left: Path | None = None
    gt_noc_left: Path | None = None


def _sorted_files(folder: Path, pattern: str) -> list[Path]:
    return sorted(folder.glob(pattern)) if folder.is_dir() else []


def _optional(path: Path) -> Path | None:
    return path if path.is_file() else None


def _read_gt(path: Path | None):
    return read_disparity_png(path) if path is not None else None


class _PointDataset(StereoDataset):
    """Shared loading of :class:`PointFrame` records."""

    def __init__(self, *, cameras: tuple[int, int], lines: int, horizontal_step: int,
                 transform: Transform | None):
        super().__init__(transform)
        if not 0 <= int(lines) <= KITTI_LINES:
            raise InputError(f"lines: expected 0 to {KITTI_LINES} scan lines, got {lines}")
        if int(horizontal_step) < 1:
            raise InputError(f"horizontal_step: expected a positive integer, got {horizontal_step}")
        self.cameras = tuple(int(c) for c in cameras)
        self.lines = int(lines)
        self.horizontal_step = int(horizontal_step)
        self.frames: list[PointFrame] = []

    def calibration(self, index: int) -> Calibration:
        """The calibration of frame ``index``."""
        frame = self.frames[index]
        if isinstance(frame.calibration, Calibration):
            return frame.calibration
        return read_kitti_object_calibration(frame.calibration, cameras=self.cameras)

    def points(self, index: int) -> torch.Tensor:
        """Frame ``index``'s scan after line reduction, (N, 4) float32 (x, y, z m, reflectance)."""
        points = torch.from_numpy(read_points(self.frames[index].velodyne))
        return reduce_lines(points, self.lines, total_lines=KITTI_LINES,
                            horizontal_step=self.horizontal_step)

    def load(self, index: int) -> Sample:
        frame = self.frames[index]
        calibration = self.calibration(index)
        left, right = read_image(frame.left), read_image(frame.right)
        height, width = left.shape[:2]
        lidar_left, lidar_right = lidar_disparity_maps(self.points(index), calibration,
                                                       height, width)
        return make_sample(
            left=left, right=right, lidar_left=lidar_left, lidar_right=lidar_right,
            focal=calibration.focal, baseline=calibration.baseline, name=frame.name,
            gt_left=_read_gt(frame.gt_left), gt_noc_left=_read_gt(frame.gt_noc_left))


# -- KITTI raw ----------------------------------------------------------------------------------
def _raw_drive_folders(root: Path) -> list[Path]:
    """Drive folders under a raw root (``<root>/<date>/<drive>``) or under one date folder."""
    if (root / "calib_cam_to_cam.txt").is_file():
        dates = [root]
    elif root.is_dir():
        dates = sorted(p for p in root.iterdir() if (p / "calib_cam_to_cam.txt").is_file())
    else:
        dates = []
    return [drive for date in dates for drive in sorted(date.iterdir()) if drive.is_dir()]


def _drive_matches(name: str, wanted: Iterable[str]) -> bool:
    return any(name in (w, f"{w}_sync") for w in wanted)


@DATASETS.register_as("kitti_raw")
class KittiRaw(_PointDataset):
    """KITTI raw drives: rectified pairs and Velodyne scans, no ground truth.

    Layout (the raw download, synced and rectified)::

        root/2011_09_26/calib_cam_to_cam.txt, calib_velo_to_cam.txt
        root/2011_09_26/2011_09_26_drive_0001_sync/image_02/data/0000000000.png
                                                  /image_03/data/0000000000.png
                                                  /velodyne_points/data/0000000000.bin

    Args:
        root: the folder of the date folders, or one date folder.
        drives: drive folder names to use (``"2011_09_26_drive_0001_sync"``, the ``_sync``
            may be left out); all by default.
        cameras: left and right camera ids, (2, 3) colour or (0, 1) grey.
        lines, horizontal_step: thin each scan to ``lines`` of its 64 beams and one point
            in ``horizontal_step`` along each (:func:`lsn.data.geometry.reduce_lines`).
        transform: applied to each sample dict.

    Frames lacking an image or a scan are skipped. Names are ``<drive>/<frame>``.
    """

    def __init__(self, root: PathLike, *, drives: Sequence[str] | None = None,
                 cameras: tuple[int, int] = (2, 3), lines: int = KITTI_LINES,
                 horizontal_step: int = 1, transform: Transform | None = None):
        super().__init__(cameras=cameras, lines=lines, horizontal_step=horizontal_step,
                         transform=transform)
        root = Path(root)
        left_cam, right_cam = self.cameras
        for drive in _raw_drive_folders(root):
            if drives is not None and not _drive_matches(drive.name, drives):
                continue
            if not (drive.parent / "calib_velo_to_cam.txt").is_file():
                raise FileNotFoundError(
                    f"KittiRaw: {str(drive.parent / 'calib_velo_to_cam.txt')!r} does not exist; "
                    f"the drive {drive.name}'s Velodyne scans cannot be projected without it")
            calibration = read_kitti_raw_calibration(drive.parent, cameras=self.cameras)
            for left in _sorted_files(drive / f"image_{left_cam:02d}" / "data", "*.png"):
                right = drive / f"image_{right_cam:02d}" / "data" / left.name
                velodyne = drive / "velodyne_points" / "data" / f"{left.stem}.bin"
                if right.is_file() and velodyne.is_file():
                    self.frames.append(PointFrame(f"{drive.name}/{left.stem}", left, right,
                                                  velodyne, calibration))
        if not self.frames:
            raise no_frames_error("KittiRaw", root, "<date>/calib_cam_to_cam.txt and "
                                  "<date>/<drive>/image_02/data/*.png, image_03/data, "
                                  "velodyne_points/data/*.bin"
                                  + (f" for drives {list(drives)}" if drives is not None else ""))


# -- KITTI odometry -----------------------------------------------------------------------------
@DATASETS.register_as("kitti_odometry")
class KittiOdometry(_PointDataset):
    """KITTI odometry (visual odometry) sequences: pairs and Velodyne scans.

    Layout (``data_odometry_color`` + ``data_odometry_velodyne`` + ``data_odometry_calib``)::

        root/sequences/00/calib.txt
        root/sequences/00/image_2/000000.png, image_3/000000.png, velodyne/000000.bin

    Args:
        root: the folder holding ``sequences`` (or the ``sequences`` folder itself).
        sequences: sequence numbers to use (all found by default).
        exclude: sequence numbers to leave out; the paper's training set leaves out
            ``KITTI_2015_OVERLAP_SEQUENCES`` (17 and 20).
        cameras, lines, horizontal_step, transform: as for :class:`KittiRaw`.

    Names are ``<sequence>/<frame>``.
    """

    def __init__(self, root: PathLike, *, sequences: Iterable[int | str] | None = None,
                 exclude: Iterable[int | str] = (), cameras: tuple[int, int] = (2, 3),
                 lines: int = KITTI_LINES, horizontal_step: int = 1,
                 transform: Transform | None = None):
        super().__init__(cameras=cameras, lines=lines, horizontal_step=horizontal_step,
                         transform=transform)
        root = Path(root)
        folder = root / "sequences" if (root / "sequences").is_dir() else root
        wanted = None if sequences is None else {int(s) for s in sequences}
        excluded = {int(s) for s in exclude}
        left_cam, right_cam = self.cameras
        found = sorted(p for p in folder.iterdir() if p.is_dir() and p.name.isdigit()) \
            if folder.is_dir() else []
        for sequence in found:
            number = int(sequence.name)
            if number in excluded or (wanted is not None and number not in wanted):
                continue
            if not (sequence / "calib.txt").is_file():
                continue
            calibration = read_kitti_odometry_calibration(sequence / "calib.txt",
                                                          cameras=self.cameras)
            for left in _sorted_files(sequence / f"image_{left_cam}", "*.png"):
                right = sequence / f"image_{right_cam}" / left.name
                velodyne = sequence / "velodyne" / f"{left.stem}.bin"
                if right.is_file() and velodyne.is_file():
                    self.frames.append(PointFrame(f"{sequence.name}/{left.stem}", left, right,
                                                  velodyne, calibration))
        if not self.frames:
            raise no_frames_error("KittiOdometry", root, "sequences/NN/calib.txt, "
                                  "sequences/NN/image_2/*.png, image_3, velodyne/*.bin")


# -- KITTI object -------------------------------------------------------------------------------
@DATASETS.register_as("kitti_object")
class KittiObject(_PointDataset):
    """KITTI object (3D detection) frames: pairs, Velodyne scans, per-frame calibration.

    Layout::

        root/training/image_2/000000.png, image_3/000000.png, velodyne/000000.bin,
                      calib/000000.txt

    Args:
        root: the folder holding ``training`` / ``testing``.
        split: ``"training"`` or ``"testing"``.
        cameras, lines, horizontal_step, transform: as for :class:`KittiRaw`.
    """

    def __init__(self, root: PathLike, split: str = "training", *,
                 cameras: tuple[int, int] = (2, 3), lines: int = KITTI_LINES,
                 horizontal_step: int = 1, transform: Transform | None = None):
        super().__init__(cameras=cameras, lines=lines, horizontal_step=horizontal_step,
                         transform=transform)
        base = Path(root) / split
        left_cam, right_cam = self.cameras
        for left in _sorted_files(base / f"image_{left_cam}", "*.png"):
            right = base / f"image_{right_cam}" / left.name
            velodyne = base / "velodyne" / f"{left.stem}.bin"
            calib = base / "calib" / f"{left.stem}.txt"
            if right.is_file() and velodyne.is_file() and calib.is_file():
                self.frames.append(PointFrame(left.stem, left, right, velodyne, calib))
        if not self.frames:
            raise no_frames_error("KittiObject", base, "image_2/*.png, image_3, velodyne/*.bin, "
                                  "calib/*.txt")


# -- KITTI 2015 -----------------------------------------------------------------------------------
def _stereo_id(value: int | str) -> str:
    """``46``, ``"000046"`` or ``"000046_10"`` -> ``"000046"``."""
    text = str(value).split("_")[0]
    if not text.isdigit():
        raise InputError(f"KITTI stereo id: expected a number like 46 or '000046_10', got "
                         f"{value!r}")
    return f"{int(text):06d}"


def _kitti2015_calibration(base: Path, frame_id: str, cameras: Sequence[int]
                           ) -> Calibration | None:
    cam = base / "calib_cam_to_cam" / f"{frame_id}.txt"
    if not cam.is_file():
        return None
    velo = _optional(base / "calib_velo_to_cam" / f"{frame_id}.txt")
    return read_kitti_raw_calibration(cam, velo, cameras=cameras)


def nominal_focal(width: int) -> float:
    """KITTI's focal length (px) for an image ``width``, as the released evaluation used it."""
    if width not in KITTI_FOCAL_BY_WIDTH:
        raise InputError(f"width: no nominal KITTI focal length for an image {width} px wide; "
                         f"known widths {sorted(KITTI_FOCAL_BY_WIDTH)} (or add the calibration "
                         "files calib_cam_to_cam/*.txt)")
    return KITTI_FOCAL_BY_WIDTH[width]


class _StereoPairs(StereoDataset):
    """Shared loading of KITTI stereo benchmarks' :class:`StereoFrame` records: focal length
    and baseline from :meth:`calibration`, else the nominal ones of the image width."""

    def calibration(self, index: int) -> Calibration | None:
        raise NotImplementedError(f"{type(self).__name__} must implement calibration(index)")

    def load(self, index: int) -> Sample:
        frame = self.frames[index]
        left, right = read_image(frame.left), read_image(frame.right)
        calibration = self.calibration(index)
        if calibration is not None:
            focal, baseline = calibration.focal, calibration.baseline
        else:
            focal, baseline = nominal_focal(left.shape[1]), KITTI_BASELINE
        return make_sample(
            left=left, right=right, focal=focal, baseline=baseline, name=frame.name,
            gt_left=_read_gt(frame.gt_left), gt_noc_left=_read_gt(frame.gt_noc_left))


def _check_frame(frame: int) -> None:
    if frame not in (10, 11):
        raise InputError(f"frame: expected 10 or 11, got {frame}")


@DATASETS.register_as("kitti2015")
class Kitti2015(_StereoPairs):
    """KITTI 2015 stereo: pairs and ground-truth disparity (no Velodyne scans ship with it).

    Layout::

        root/training/image_2/000000_10.png, image_3/000000_10.png
        root/training/disp_occ_0/000000_10.png    -> gt_left (all pixels with ground truth)
        root/training/disp_noc_0/000000_10.png    -> gt_noc_left (non-occluded only)
        root/training/calib_cam_to_cam/000000.txt (optional, data_scene_flow_calib)

    The Lidar maps are empty (stereo only); the KITTI 141 subset (:class:`Kitti141`) adds the
    raw scans. Focal length and baseline come from the calibration files when present, else
    from the image width (``KITTI_FOCAL_BY_WIDTH``) and the nominal 0.54 m baseline, as the
    authors' released evaluation did.

    Args:
        root: the folder holding ``training`` / ``testing``.
        split: ``"training"`` or ``"testing"``.
        ids: frame numbers to use (all by default).
        frame: 10 (the frame with ground truth) or 11 (its successor).
        cameras: left and right camera ids for the calibration files.
    """

    def __init__(self, root: PathLike, split: str = "training", *,
                 ids: Iterable[int | str] | None = None, frame: int = 10,
                 cameras: tuple[int, int] = (2, 3), transform: Transform | None = None):
        super().__init__(transform)
        _check_frame(frame)
        self.base = Path(root) / split
        self.cameras = tuple(cameras)
        wanted = None if ids is None else {_stereo_id(i) for i in ids}
        for left in _sorted_files(self.base / "image_2", f"*_{frame}.png"):
            frame_id = left.stem.split("_")[0]
            right = self.base / "image_3" / left.name
            if right.is_file() and (wanted is None or frame_id in wanted):
                self.frames.append(StereoFrame(
                    left.stem, left, right,
                    gt_left=_optional(self.base / "disp_occ_0" / left.name),
                    gt_noc_left=_optional(self.base / "disp_noc_0" / left.name)))
        if not self.frames:
            raise no_frames_error("Kitti2015", self.base, f"image_2/*_{frame}.png, image_3")

    def calibration(self, index: int) -> Calibration | None:
        """Frame ``index``'s calibration, or None without ``calib_cam_to_cam`` files."""
        return _kitti2015_calibration(self.base, self.frames[index].name.split("_")[0],
                                      self.cameras)


# -- KITTI 2012 -----------------------------------------------------------------------------------
def _kitti2012_bases(root: Path, split: str, folders: tuple[str, str]) -> list[Path]:
    """The folders holding ``folders`` under ``root``: ``root/split``, ``root`` itself, or
    ``root``'s sub-folders (one frame each, as a copy of a few frames may be laid out)."""
    for base in (root / split, root):
        if (base / folders[0]).is_dir():
            return [base]
    return sorted(p for p in root.iterdir() if (p / folders[0]).is_dir()) if root.is_dir() else []


@DATASETS.register_as("kitti2012")
class Kitti2012(_StereoPairs):
    """KITTI 2012 stereo: pairs and ground-truth disparity (no Velodyne scans ship with it).

    Layout (the official one; a folder per frame holding the same sub-folders also works,
    e.g. ``root/000070_10/colored_0/000070_10.png``)::

        root/training/colored_0/000000_10.png, colored_1/000000_10.png   (colour=True)
        root/training/image_0/000000_10.png, image_1/000000_10.png       (colour=False, grey)
        root/training/disp_occ/000000_10.png    -> gt_left (all pixels with ground truth)
        root/training/disp_noc/000000_10.png    -> gt_noc_left (non-occluded only)
        root/training/calib/000000.txt          P0-P3

    The ground truth (uint16 PNG, value / 256 px, 0 = unknown) is defined on the grey cameras
    0 and 1, and so are focal length and baseline (``P0``, ``P1``; the nominal values of
    :class:`Kitti2015` without a calib file). The colour images are aligned with the grey
    ones (checked on frame 000070: the best horizontal shift between the two is 0 px at every
    depth), so either pair goes with the ground truth; grey images come as three equal
    channels. Lidar maps are empty.

    Args:
        root: the folder holding ``training`` / ``testing`` (or one of them, or frame folders).
        split: ``"training"`` or ``"testing"``.
        colour: the colour pair (``colored_0`` / ``colored_1``), else the grey one.
        ids: frame numbers to use (all by default).
        frame: 10 (the frame with ground truth) or 11 (its successor).
    """

    def __init__(self, root: PathLike, split: str = "training", *, colour: bool = True,
                 ids: Iterable[int | str] | None = None, frame: int = 10,
                 transform: Transform | None = None):
        super().__init__(transform)
        _check_frame(frame)
        folders = ("colored_0", "colored_1") if colour else ("image_0", "image_1")
        wanted = None if ids is None else {_stereo_id(i) for i in ids}
        for base in _kitti2012_bases(Path(root), split, folders):
            for left in _sorted_files(base / folders[0], f"*_{frame}.png"):
                right = base / folders[1] / left.name
                if right.is_file() and (wanted is None or left.stem.split("_")[0] in wanted):
                    self.frames.append(StereoFrame(
                        left.stem, left, right,
                        gt_left=_optional(base / "disp_occ" / left.name),
                        gt_noc_left=_optional(base / "disp_noc" / left.name)))
        if not self.frames:
            raise no_frames_error("Kitti2012", root, f"{split}/{folders[0]}/*_{frame}.png, "
                                  f"{folders[1]}, disp_occ, calib")

    def calibration(self, index: int) -> Calibration | None:
        """Frame ``index``'s cameras 0 and 1 (``calib/<id>.txt``), or None without the file."""
        frame = self.frames[index]
        path = frame.left.parent.parent / "calib" / f"{frame.name.split('_')[0]}.txt"
        return read_kitti_object_calibration(path, cameras=(0, 1)) if path.is_file() else None


# -- KITTI 141 ----------------------------------------------------------------------------------
def parse_raw_frame(value: str | tuple[str, int | str]) -> tuple[str, str]:
    """``"2011_09_26_drive_0017_sync/0000000050"`` (or ``("2011_09_26_drive_0017", 50)``) ->
    (``"2011_09_26_drive_0017_sync"``, ``"0000000050"``)."""
    if isinstance(value, str):
        drive, _, frame = value.strip().strip("/").rpartition("/")
        drive = drive.rpartition("/")[2]
    else:
        drive, frame = value
    frame = str(frame)
    if not drive.startswith("20") or "_drive_" not in drive or not frame.isdigit():
        raise InputError(f"raw frame: expected '<date>_drive_<NNNN>_sync/<frame>' like "
                         f"'2011_09_26_drive_0017_sync/0000000050', got {value!r}")
    if not drive.endswith("_sync"):
        drive += "_sync"
    return drive, f"{int(frame):010d}"


def read_pairs(path: PathLike) -> list[tuple[str, str]]:
    """A KITTI 141 list: one ``<drive>/<frame> <KITTI 2015 id>`` pair per line (``#`` comments)."""
    pairs = []
    for number, line in enumerate(Path(path).read_text().splitlines(), start=1):
        fields = line.split("#")[0].split()
        if not fields:
            continue
        if len(fields) == 3:
            fields = [f"{fields[0]}/{fields[1]}", fields[2]]
        if len(fields) != 2:
            raise InputError(f"{str(path)!r} line {number}: expected '<drive>/<frame> <id>', got "
                             f"{line.strip()!r}")
        pairs.append((fields[0], fields[1]))
    return pairs


@DATASETS.register_as("kitti141")
class Kitti141(_PointDataset):
    """The KITTI 141 subset: KITTI 2015 frames with their raw Velodyne scans.

    Maddern and Newman traced 141 KITTI 2015 training frames back to the raw drives; the paper
    evaluates on them. Images and ground truth come from KITTI 2015 (``gt_left`` from
    ``disp_occ_0``, ``gt_noc_left`` from ``disp_noc_0``, the one the released evaluation used);
    the Lidar maps from the raw scan, projected with the raw calibration of its day.

    Args:
        raw_root: KITTI raw root (see :class:`KittiRaw`).
        stereo_root: KITTI 2015 root (see :class:`Kitti2015`).
        pairs: (raw frame, KITTI 2015 id) pairs, e.g.
            ``("2011_09_26_drive_0017_sync/0000000050", "000046")``, or the path of a file
            with one pair per line (:func:`read_pairs`).
        cameras, lines, horizontal_step, transform: as for :class:`KittiRaw`.

    Names are the KITTI 2015 names (``000046_10``).
    """

    def __init__(self, raw_root: PathLike, stereo_root: PathLike,
                 pairs: Sequence[tuple[str, int | str]] | PathLike, *,
                 cameras: tuple[int, int] = (2, 3), lines: int = KITTI_LINES,
                 horizontal_step: int = 1, transform: Transform | None = None):
        super().__init__(cameras=cameras, lines=lines, horizontal_step=horizontal_step,
                         transform=transform)
        if isinstance(pairs, (str, os.PathLike)):
            pairs = read_pairs(pairs)
        raw_root, stereo = Path(raw_root), Path(stereo_root) / "training"
        calibrations: dict[str, Calibration] = {}
        for raw_frame, stereo_id in pairs:
            drive, frame = parse_raw_frame(raw_frame)
            date = drive[:10]
            date_dir = raw_root if (raw_root / "calib_cam_to_cam.txt").is_file() \
                else raw_root / date
            name = f"{_stereo_id(stereo_id)}_10"
            files = {"left": stereo / "image_2" / f"{name}.png",
                     "right": stereo / "image_3" / f"{name}.png",
                     "velodyne": date_dir / drive / "velodyne_points" / "data" / f"{frame}.bin",
                     "calibration": date_dir / "calib_cam_to_cam.txt",
                     "Lidar calibration": date_dir / "calib_velo_to_cam.txt"}
            missing = [str(p) for p in files.values() if not p.is_file()]
            if missing:
                raise FileNotFoundError(f"Kitti141: pair ({raw_frame!r}, {stereo_id!r}) needs "
                                        f"files that do not exist: {missing}")
            if date not in calibrations:
                calibrations[date] = read_kitti_raw_calibration(date_dir, cameras=self.cameras)
            self.frames.append(PointFrame(
                name, files["left"], files["right"], files["velodyne"], calibrations[date],
                gt_left=_optional(stereo / "disp_occ_0" / f"{name}.png"),
                gt_noc_left=_optional(stereo / "disp_noc_0" / f"{name}.png")))
        if not self.frames:
            raise InputError("pairs: expected at least one (raw frame, KITTI 2015 id) pair, got "
                             "none")


def read_mapping(path: PathLike) -> list[tuple[str, str, str, str]]:
    """``(name, date, drive, frame)`` per line of a ``mapping.txt`` (``000018_10 2011_09_26
    2011_09_26_drive_0013_sync 0000000010``): each KITTI 2015 frame's raw drive and frame."""
    rows = []
    for number, line in enumerate(Path(path).read_text().splitlines(), 1):
        fields = line.split()
        if not fields or line.lstrip().startswith("#"):
            continue
        if len(fields) != 4 or not fields[2].startswith(fields[1]):
            raise InputError(f"{str(path)!r} line {number}: expected 'NNNNNN_10 <date> "
                             f"<date>_drive_NNNN_sync <frame>', got {line.strip()!r}")
        rows.append((fields[0], fields[1], fields[2], fields[3]))
    return rows


@DATASETS.register_as("kitti2015_scans")
class Kitti2015Scans(_PointDataset):
    """KITTI 2015 frames with the raw Velodyne scan of the same instant (the KITTI 141 set).

    Layout (``shared/data/kitti2015_scans``: KITTI 2015's own layout plus the scans)::

        root/training/image_2/000018_10.png, image_3/000018_10.png
        root/training/disp_occ_0/000018_10.png  -> gt_left (all pixels with ground truth)
        root/training/disp_noc_0/000018_10.png  -> gt_noc_left (optional)
        root/training/obj_map/000018_10.png     -> :meth:`objects` (optional)
        root/training/velodyne/000018_10.bin    the scan, float32 x, y, z, reflectance
        root/calib/2011_09_26/calib_cam_to_cam.txt, calib_velo_to_cam.txt
        root/mapping.txt                         name, date, raw drive, raw frame per line

    A scan may be cropped to the cameras' view (beams are then told apart as
    :func:`lsn.data.geometry.scan_lines` says). Each frame is projected with its day's raw
    calibration.

    Args:
        root: the folder holding ``training``, ``calib`` and ``mapping.txt``.
        ids: KITTI 2015 frames to use (``18`` or ``"000018"``); all by default.
        drives: raw drives to use (``"2011_09_26_drive_0013"``, ``_sync`` optional); all by
            default.
        cameras, lines, horizontal_step, transform: as for :class:`KittiRaw`.

    Names are the KITTI 2015 names (``000018_10``); :attr:`PointFrame.drive` the raw drive.
    """

    def __init__(self, root: PathLike, *, ids: Iterable[int | str] | None = None,
                 drives: Sequence[str] | None = None, cameras: tuple[int, int] = (2, 3),
                 lines: int = KITTI_LINES, horizontal_step: int = 1,
                 transform: Transform | None = None):
        super().__init__(cameras=cameras, lines=lines, horizontal_step=horizontal_step,
                         transform=transform)
        root = Path(root)
        mapping = root / "mapping.txt"
        if not mapping.is_file():
            raise no_frames_error("Kitti2015Scans", root, "mapping.txt, training/image_2, "
                                  "image_3, velodyne, disp_occ_0 and calib/<date>/")
        wanted = None if ids is None else {_stereo_id(i) for i in _as_list(ids, "ids")}
        calibrations: dict[str, Calibration] = {}
        base = root / "training"
        for name, date, drive, _ in read_mapping(mapping):
            if wanted is not None and name.split("_")[0] not in wanted:
                continue
            if drives is not None and not _drive_matches(drive, _as_list(drives, "drives")):
                continue
            if date not in calibrations:
                calibrations[date] = read_kitti_raw_calibration(root / "calib" / date,
                                                                cameras=self.cameras)
            files = {"left": base / "image_2" / f"{name}.png",
                     "right": base / "image_3" / f"{name}.png",
                     "velodyne": base / "velodyne" / f"{name}.bin"}
            missing = [str(p) for p in files.values() if not p.is_file()]
            if missing:
                raise FileNotFoundError(f"Kitti2015Scans: frame {name} of {str(mapping)!r} "
                                        f"needs files that do not exist: {missing}")
            self.frames.append(PointFrame(
                name, files["left"], files["right"], files["velodyne"], calibrations[date],
                gt_left=_optional(base / "disp_occ_0" / f"{name}.png"),
                gt_noc_left=_optional(base / "disp_noc_0" / f"{name}.png"),
                objects=_optional(base / "obj_map" / f"{name}.png"), drive=drive))
        if not self.frames:
            raise no_frames_error("Kitti2015Scans", root, "frames of mapping.txt"
                                  + (f" with ids {sorted(wanted)}" if wanted else "")
                                  + (f" of drives {list(drives)}" if drives else ""))

    def objects(self, index: int) -> np.ndarray | None:
        """(H, W) int32 KITTI object map of frame ``index`` (0 = background, k = the k-th
        car), or None without one."""
        path = self.frames[index].objects
        return None if path is None else read_raw_image(path).astype(np.int32)


def _as_list(value: Any, name: str) -> list:
    """A list of ``value``: one id or name alone becomes a one-item list."""
    if isinstance(value, (str, int)):
        return [value]
    try:
        return list(value)
    except TypeError:
        raise InputError(f"{name}: expected a list of ids or names, got {value!r}") from None


# -- KITTI depth completion -----------------------------------------------------------------------
@dataclass(frozen=True)
class DepthFrame:
    """A depth-completion frame: raw pair, projected depth and annotated depth PNGs."""

    name: str
    left: Path
    right: Path
    lidar_left: Path
    lidar_right: Path | None
    gt_left: Path | None
    gt_right: Path | None
    calibration: Calibration


@DATASETS.register_as("kitti_depth_completion")
class KittiDepthCompletion(StereoDataset):
    """KITTI depth completion: raw pairs with projected Velodyne depth and annotated depth.

    Layout (``data_depth_velodyne`` and ``data_depth_annotated``, plus the raw images)::

        depth_root/train/2011_09_26_drive_0001_sync/proj_depth/velodyne_raw/image_02/0000000005.png
        depth_root/train/2011_09_26_drive_0001_sync/proj_depth/groundtruth/image_02/0000000005.png
        raw_root/2011_09_26/2011_09_26_drive_0001_sync/image_02/data/0000000005.png
        raw_root/2011_09_26/calib_cam_to_cam.txt, calib_velo_to_cam.txt

    Depth PNGs (metres x 256) become disparities ``D = B f / d`` with the raw calibration:
    ``velodyne_raw`` gives ``lidar_left`` / ``lidar_right`` (the right map forward-warped from
    the left one where ``image_03`` is missing), ``groundtruth`` gives ``gt_left`` /
    ``gt_right`` (when present).

    Args:
        depth_root: the folder holding ``train`` / ``val``.
        raw_root: KITTI raw root with the images and calibration.
        split: ``"train"`` or ``"val"``.
        annotated_root: where ``groundtruth`` lives if not under ``depth_root``.
        drives: drive names to use (all by default).
    """

    def __init__(self, depth_root: PathLike, raw_root: PathLike, split: str = "train", *,
                 annotated_root: PathLike | None = None, drives: Sequence[str] | None = None,
                 cameras: tuple[int, int] = (2, 3), transform: Transform | None = None):
        super().__init__(transform)
        depth_base = Path(depth_root) / split
        gt_base = Path(annotated_root if annotated_root is not None else depth_root) / split
        raw_root = Path(raw_root)
        left_cam, right_cam = (f"image_{int(c):02d}" for c in cameras)
        calibrations: dict[str, Calibration] = {}
        drive_dirs = sorted(p for p in depth_base.iterdir() if p.is_dir()) \
            if depth_base.is_dir() else []
        for drive in drive_dirs:
            if drives is not None and not _drive_matches(drive.name, drives):
                continue
            date = drive.name[:10]
            raw_drive = raw_root / date / drive.name
            if not (raw_root / date / "calib_cam_to_cam.txt").is_file():
                continue
            if date not in calibrations:
                calibrations[date] = read_kitti_raw_calibration(raw_root / date, cameras=cameras)
            lidar_dir = drive / "proj_depth" / "velodyne_raw"
            gt_dir = gt_base / drive.name / "proj_depth" / "groundtruth"
            for lidar in _sorted_files(lidar_dir / left_cam, "*.png"):
                left = raw_drive / left_cam / "data" / lidar.name
                right = raw_drive / right_cam / "data" / lidar.name
                if left.is_file() and right.is_file():
                    self.frames.append(DepthFrame(
                        f"{drive.name}/{lidar.stem}", left, right, lidar,
                        _optional(lidar_dir / right_cam / lidar.name),
                        _optional(gt_dir / left_cam / lidar.name),
                        _optional(gt_dir / right_cam / lidar.name), calibrations[date]))
        if not self.frames:
            raise no_frames_error(
                "KittiDepthCompletion", depth_base,
                "<drive>/proj_depth/velodyne_raw/image_02/*.png with the raw images "
                f"<date>/<drive>/image_02/data/*.png and calibration under {str(raw_root)!r}")

    def calibration(self, index: int) -> Calibration:
        return self.frames[index].calibration

    def load(self, index: int) -> Sample:
        frame = self.frames[index]
        calib = frame.calibration

        def disparity(path: Path | None):
            if path is None:
                return None
            depth = torch.from_numpy(read_depth_png(path))
            return depth_to_disparity(depth, calib.focal, calib.baseline, calib.doffs)

        lidar_left = disparity(frame.lidar_left)
        lidar_right = disparity(frame.lidar_right)
        if lidar_right is None:
            lidar_right = forward_warp_disparity(lidar_left)
        return make_sample(
            left=read_image(frame.left), right=read_image(frame.right),
            lidar_left=lidar_left, lidar_right=lidar_right,
            focal=calib.focal, baseline=calib.baseline, name=frame.name,
            gt_left=disparity(frame.gt_left), gt_right=disparity(frame.gt_right))
