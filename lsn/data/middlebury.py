"""Middlebury 2014 stereo: high-resolution indoor pairs with PFM ground truth (no Lidar).

Each scene folder holds ``im0.png`` (left), ``im1.png`` (right), ``calib.txt`` and, for
training scenes, ``disp0GT.pfm`` / ``disp1GT.pfm`` (``disp0.pfm`` / ``disp1.pfm`` in the full
2014 release) with ``inf`` where unknown, and ``mask0nocc.png`` (255 = non-occluded).

The Lidar maps are empty: there is no Lidar. Simulate one from the ground truth with a
transform (``lsn.data.noise``). Middlebury's principal points differ between the views, so
disparity and depth relate by ``d = B f / (D + doffs)``; samples carry ``doffs``.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from lsn.data.calibration import Calibration
from lsn.data.sample import Sample, StereoDataset, make_sample, no_frames_error
from lsn.errors import InputError
from lsn.io import read_image, read_pfm
from lsn.config.registries import DATASETS

PathLike = str | os.PathLike

#: Value of ``mask0nocc.png`` on non-occluded pixels (128 = occluded, 0 = no ground truth).
NON_OCCLUDED = 255


def read_middlebury_calibration(path: PathLike) -> Calibration:
    """A Middlebury 2014 ``calib.txt``: ``cam0=[f 0 cx; 0 f cy; 0 0 1]``, ``cam1``, ``baseline``
    (millimetres), ``width``, ``height``.

    Returns a :class:`Calibration` with ``P_left = K0 [I | 0]``, ``P_right = K1 [I | -B e_x]``
    (baseline in metres); its ``doffs`` is the file's ``doffs``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"calibration file {str(path)!r} does not exist")
    fields = dict(line.split("=", 1) for line in path.read_text().splitlines() if "=" in line)

    def number(key: str) -> float:
        if key not in fields:
            raise InputError(f"calibration file {str(path)!r}: expected a line '{key}=...', "
                             f"found {sorted(fields)}")
        return float(fields[key])

    def camera(key: str) -> np.ndarray:
        values = [float(v) for v in re.findall(r"[-+0-9.eE]+", fields.get(key, ""))]
        if len(values) != 9:
            raise InputError(f"calibration file {str(path)!r}: expected '{key}=[f 0 cx; 0 f cy; "
                             f"0 0 1]', got {fields.get(key)!r}")
        return np.array(values).reshape(3, 3)

    k0, k1, baseline = camera("cam0"), camera("cam1"), number("baseline") / 1000.0
    size = ((int(number("height")), int(number("width")))
            if "height" in fields and "width" in fields else None)
    right = np.hstack([k1, k1 @ np.array([[-baseline], [0.0], [0.0]])])
    return Calibration(P_left=np.hstack([k0, np.zeros((3, 1))]), P_right=right, image_size=size)


@dataclass(frozen=True)
class MiddleburyScene:
    """The files of one scene."""

    name: str
    folder: Path
    gt_left: Path | None
    gt_right: Path | None
    mask_left: Path | None


def _first(folder: Path, names: Iterable[str]) -> Path | None:
    return next((folder / n for n in names if (folder / n).is_file()), None)


@DATASETS.register_as("middlebury")
class Middlebury(StereoDataset):
    """Middlebury 2014 scenes (e.g. ``MiddEval3/trainingQ``).

    Samples: ``gt_left`` from ``disp0GT.pfm`` (``inf`` -> 0), ``gt_noc_left`` the same where
    ``mask0nocc.png`` is 255, ``gt_right`` from ``disp1GT.pfm``; ``focal``, ``baseline`` (m) and
    ``doffs`` from ``calib.txt``; empty Lidar maps.

    Args:
        root: the folder of scene folders (or one scene folder).
        scenes: scene names to use (all by default).
    """

    def __init__(self, root: PathLike, *, scenes: Iterable[str] | None = None,
                 transform: Callable[[Sample], Sample] | None = None):
        super().__init__(transform)
        root = Path(root)
        folders = [root] if (root / "im0.png").is_file() else (
            sorted(p for p in root.iterdir() if p.is_dir()) if root.is_dir() else [])
        wanted = None if scenes is None else set(scenes)
        for folder in folders:
            if not all((folder / f).is_file() for f in ("im0.png", "im1.png", "calib.txt")):
                continue
            if wanted is not None and folder.name not in wanted:
                continue
            self.frames.append(MiddleburyScene(
                folder.name, folder, _first(folder, ("disp0GT.pfm", "disp0.pfm")),
                _first(folder, ("disp1GT.pfm", "disp1.pfm")), _first(folder, ("mask0nocc.png",))))
        if not self.frames:
            raise no_frames_error(type(self).__name__, root, "<scene>/im0.png, im1.png, "
                                  "calib.txt (and disp0GT.pfm)")

    def calibration(self, index: int) -> Calibration:
        return read_middlebury_calibration(self.frames[index].folder / "calib.txt")

    def load(self, index: int) -> Sample:
        scene = self.frames[index]
        calibration = self.calibration(index)
        gt_left = read_pfm(scene.gt_left) if scene.gt_left else None
        gt_noc_left = None
        if gt_left is not None and scene.mask_left is not None:
            mask = read_image(scene.mask_left)[..., 0]
            gt_noc_left = np.where(np.round(mask * 255) == NON_OCCLUDED, gt_left, 0.0)
        return make_sample(
            left=read_image(scene.folder / "im0.png"), right=read_image(scene.folder / "im1.png"),
            focal=calibration.focal, baseline=calibration.baseline, doffs=calibration.doffs,
            name=scene.name, gt_left=gt_left, gt_noc_left=gt_noc_left,
            gt_right=read_pfm(scene.gt_right) if scene.gt_right else None)
