"""A user's own rig: a plain folder of rectified pairs with Lidar disparity maps or points.

Layout (one file name stem per frame, shared by all folders)::

    root/left/000000.png        rectified left images (.png, .jpg, ...)
    root/right/000000.png       rectified right images
    root/lidar_left/000000.png  Lidar disparity, KITTI 16-bit PNG (px x 256, 0 = none), or
    root/points/000000.bin      Lidar points: KITTI .bin (float32 x 4), .npy (N x 3 | 4), .txt,
                                projected with the calibration
    root/lidar_right/000000.png optional; without it the right map is the left one
                                forward-warped (z-buffer), or the points projected with P_right
    root/gt_left/000000.png     optional ground-truth disparity (.png KITTI format, or .pfm)
    root/calib.txt              the rig's calibration, or root/calib/000000.txt per frame
                                (any format :func:`lsn.data.calibration.read_calibration` reads)

With disparity PNGs a calibration file is optional if ``focal`` and ``baseline`` are given;
points need one (``P_left``, ``P_right`` and ``T_velo_to_cam``). A frame with neither Lidar
source has empty Lidar maps (stereo only). :func:`find_frames` finds the frames of the layout
(for :class:`StereoFolder`, and for ``lsn infer --folder``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Literal

import torch

from lsn.data.calibration import Calibration, read_calibration
from lsn.data.geometry import forward_warp_disparity, lidar_disparity_maps, reduce_lines
from lsn.data.kitti_constants import KITTI_LINES
from lsn.data.sample import Sample, StereoDataset, make_sample, no_frames_error
from lsn.errors import InputError
from lsn.io import read_disparity_png, read_image, read_pfm, read_points
from lsn.config.registries import DATASETS

PathLike = str | os.PathLike

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".ppm", ".bmp", ".tif", ".tiff")
POINT_SUFFIXES = (".bin", ".npy", ".txt", ".pcd", ".ply", ".las", ".laz")
"""Lidar point files :func:`lsn.io.read_points` reads: KITTI's float32 x 4 ``.bin``, ``.npy``,
text rows (KITTI raw's ``.txt`` scans), the formats of :mod:`lsn.lidar_files`."""


def find_file(folder: Path, stem: str, suffixes: tuple[str, ...]) -> Path | None:
    """``folder/STEM.SUFFIX`` for the first of ``suffixes`` that is a file, else None."""
    return next((folder / f"{stem}{s}" for s in suffixes if (folder / f"{stem}{s}").is_file()),
                None)


@dataclass(frozen=True)
class FolderFrame:
    """The files of one frame of a :class:`StereoFolder`."""

    name: str
    left: Path
    right: Path
    lidar_left: Path | None
    lidar_right: Path | None
    points: Path | None
    gt_left: Path | None
    calibration: Path | None


def find_frames(root: PathLike, lidar: Literal["auto", "disparity", "points", "none"] = "auto"
                ) -> list[FolderFrame]:
    """The frames under ``root`` in :class:`StereoFolder`'s layout, unchecked, by name.

    A frame is a left image with a right image of the same name; the files of the other
    folders are looked up by that name (None where absent), the calibration as
    ``calib/NAME.txt`` or else the shared ``calib.txt``. ``lidar`` picks the Lidar source as
    for :class:`StereoFolder`: of the frame's ``lidar_left`` PNG and ``points`` file at most one
    is kept (``"auto"``: the PNG when there is one), and ``lidar_right`` only beside a
    ``lidar_left`` PNG.
    """
    if lidar not in ("auto", "disparity", "points", "none"):
        raise InputError(f"lidar: expected 'auto', 'disparity', 'points' or 'none', got "
                         f"{lidar!r}")
    root = Path(root)
    shared_calib = root / "calib.txt"
    stems = sorted(p.stem for p in (root / "left").iterdir()
                   if p.suffix.lower() in IMAGE_SUFFIXES) if (root / "left").is_dir() else []
    frames = []
    for stem in stems:
        right = find_file(root / "right", stem, IMAGE_SUFFIXES)
        if right is None:
            continue
        lidar_left = find_file(root / "lidar_left", stem, (".png",))
        points = find_file(root / "points", stem, POINT_SUFFIXES)
        if lidar in ("points", "none") or (lidar == "auto" and lidar_left is None):
            lidar_left = None
        if lidar in ("disparity", "none") or lidar_left is not None:
            points = None
        calib = find_file(root / "calib", stem, (".txt",)) or (
            shared_calib if shared_calib.is_file() else None)
        frames.append(FolderFrame(
            stem, find_file(root / "left", stem, IMAGE_SUFFIXES), right, lidar_left,
            find_file(root / "lidar_right", stem, (".png",)) if lidar_left else None,
            points, find_file(root / "gt_left", stem, (".png", ".pfm")), calib))
    return frames


@DATASETS.register_as("folder")
class StereoFolder(StereoDataset):
    """A folder of rectified pairs with Lidar (see the module docstring for the layout).

    Args:
        root: the folder.
        focal, baseline: px and m, for frames without a calibration file (a calibration
            file, where there is one, takes precedence).
        lidar: where Lidar comes from: ``"auto"`` (disparity PNGs if present, else points),
            ``"disparity"``, ``"points"`` or ``"none"`` (stereo only).
        lines, total_lines, horizontal_step: thin point clouds to ``lines`` of the sensor's
            ``total_lines`` beams (:func:`lsn.data.geometry.reduce_lines`); None keeps all.
        cameras: camera ids for KITTI-format calibration files.
    """

    def __init__(self, root: PathLike, *, focal: float | None = None,
                 baseline: float | None = None,
                 lidar: Literal["auto", "disparity", "points", "none"] = "auto",
                 lines: int | None = None, total_lines: int = KITTI_LINES,
                 horizontal_step: int = 1,
                 cameras: tuple[int, int] = (2, 3),
                 transform: Callable[[Sample], Sample] | None = None):
        super().__init__(transform)
        if (focal is None) != (baseline is None) or (
                focal is not None and not (focal > 0 and baseline > 0)):
            raise InputError(f"focal, baseline: expected both positive (px, m) or both None, got "
                             f"{focal}, {baseline}")
        self.root = Path(root)
        self.focal, self.baseline = focal, baseline
        self.lines, self.total_lines, self.horizontal_step = lines, total_lines, horizontal_step
        self.cameras = cameras
        for frame in find_frames(self.root, lidar):
            self._check_frame(frame, lidar)
            self.frames.append(frame)
        if not self.frames:
            raise no_frames_error("StereoFolder", self.root, "left/<name>.png and "
                                  "right/<name>.png (+ lidar_left/*.png or points/*.bin, "
                                  "calib.txt)")

    def _check_frame(self, frame: FolderFrame, lidar: str) -> None:
        if lidar in ("disparity", "points") and frame.lidar_left is None and frame.points is None:
            folder = "lidar_left/<name>.png" if lidar == "disparity" else "points/<name>.bin"
            raise FileNotFoundError(f"StereoFolder: frame {frame.name!r} has no {folder} under "
                                    f"{str(self.root)!r} (lidar={lidar!r})")
        if frame.points is not None and frame.calibration is None:
            raise FileNotFoundError(f"StereoFolder: frame {frame.name!r} has Lidar points but no "
                                    "calibration: add calib.txt (P_left, P_right, T_velo_to_cam)")
        if frame.calibration is None and self.focal is None:
            raise InputError(f"StereoFolder: frame {frame.name!r} has no calibration file; add "
                             "calib.txt or pass focal= and baseline=")

    def calibration(self, index: int) -> Calibration | None:
        """Frame ``index``'s calibration, or None when it has no calibration file."""
        path = self.frames[index].calibration
        return read_calibration(path, cameras=self.cameras) if path is not None else None

    def load(self, index: int) -> Sample:
        frame = self.frames[index]
        calibration = self.calibration(index)
        left, right = read_image(frame.left), read_image(frame.right)
        height, width = left.shape[:2]
        lidar_left = lidar_right = None
        if frame.lidar_left is not None:
            lidar_left = torch.from_numpy(read_disparity_png(frame.lidar_left))[None]
            lidar_right = (torch.from_numpy(read_disparity_png(frame.lidar_right))[None]
                           if frame.lidar_right is not None else forward_warp_disparity(lidar_left))
        elif frame.points is not None:
            points = torch.from_numpy(read_points(frame.points))
            if self.lines is not None:
                points = reduce_lines(points, self.lines, total_lines=self.total_lines,
                                      horizontal_step=self.horizontal_step)
            lidar_left, lidar_right = lidar_disparity_maps(points, calibration, height, width)
        gt = None
        if frame.gt_left is not None:
            gt = (read_pfm(frame.gt_left) if frame.gt_left.suffix == ".pfm"
                  else read_disparity_png(frame.gt_left))
        if calibration is not None:
            focal, baseline, doffs = calibration.focal, calibration.baseline, calibration.doffs
        else:
            focal, baseline, doffs = self.focal, self.baseline, 0.0
        return make_sample(left=left, right=right, lidar_left=lidar_left, lidar_right=lidar_right,
                           focal=focal, baseline=baseline, name=frame.name, gt_left=gt,
                           doffs=doffs if doffs else None)
