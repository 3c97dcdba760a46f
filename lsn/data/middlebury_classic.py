"""Middlebury 2001, 2003 and 2005/2006 stereo: small indoor pairs with 8-bit ground truth.

Each edition names a scene folder's files its own way; the ground truth of the left view is
an 8-bit PNG holding ``disparity * divisor`` (0 = unknown):

======= ============= ============= =================== ======= ==========================
edition left          right         ground truth        divisor non-occlusion mask
======= ============= ============= =================== ======= ==========================
2001    ``imL.png``   ``imR.png``   ``groundtruth.png`` 8       ``*nonocc*.bmp`` or ``.png``
2003    ``im2.png``   ``im6.png``   ``disp2.png``       4       ``*nonocc*.bmp`` or ``.png``
2005    ``view1.png`` ``view5.png`` ``disp1.png``       2       none
======= ============= ============= =================== ======= ==========================

The masks are e.g. ``venus_mask_nonocc.bmp`` (2001) and ``cones_mask_nonocc.bmp`` (2003),
255 = non-occluded. Edition 2005 reads the 2006 scenes too (the same format); its divisor
is that of the half-size images, the full-size ones use 1, the third-size ones 3
(``divisor=``). Some 2001 scenes use another: Tsukuba's is 16.

Calibration: 2001 and 2003 publish none, so scenes get a documented nominal camera
(``camera="nominal"``, the default): focal length = image width in pixels, principal point
at the image centre, baseline 0.16 m (:data:`NOMINAL_BASELINE`), ``doffs`` 0. Depths from it
are plausible (metres, the scene a few metres away), not true. 2005/2006 publish theirs
(``camera="published"``): focal length 3740 px and baseline 160 mm at full size, and
``dmin.txt``, the disparity offset of the cropped full-size images (``Z = B f / (d +
dmin)``); at a reduced size the focal length and offset shrink by the divisor, the reduction
factor (principal point again at the centre). That puts the scenes 1-2 m from the camera,
where a Lidar simulated with KITTI's metric errors (``lsn.data.noise``: a 27 cm offset, a
2 cm misalignment) is wrong almost everywhere; the nominal camera keeps it KITTI-like, and
the validation protocol uses it.

The Lidar maps are empty: there is no Lidar. Simulate one from the ground truth
(:mod:`lsn.data.noise`, :mod:`lsn.data.validation`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Literal

import numpy as np

from lsn.data.calibration import Calibration, pinhole_calibration
from lsn.data.middlebury import NON_OCCLUDED
from lsn.data.sample import Sample, StereoDataset, make_sample, no_frames_error
from lsn.errors import InputError
from lsn.io import read_image, read_raw_image
from lsn.config.registries import DATASETS

PathLike = str | os.PathLike

NOMINAL_BASELINE = 0.16
"""Baseline of the nominal camera of the 2001 and 2003 scenes, metres (that of 2005/2006)."""

FOCAL_2005 = 3740.0
"""Focal length of the full-size 2005/2006 images, pixels (their baseline is 0.16 m)."""

MASK_PATTERNS = ("*nonocc*.bmp", "*nonocc*.png")
"""Names of a 2001 / 2003 scene's non-occlusion mask."""


@dataclass(frozen=True)
class Edition:
    """The files of one edition's scene folders."""

    left: str
    right: str
    gt: str
    divisor: float
    """Stored ground-truth value per pixel of disparity."""
    masks: tuple[str, ...] = ()
    """Glob patterns of the non-occlusion mask (255 = non-occluded)."""


EDITIONS = {
    "2001": Edition("imL.png", "imR.png", "groundtruth.png", 8.0, MASK_PATTERNS),
    "2003": Edition("im2.png", "im6.png", "disp2.png", 4.0, MASK_PATTERNS),
    "2005": Edition("view1.png", "view5.png", "disp1.png", 2.0),
}
"""The editions by name; 2005 also reads the 2006 scenes."""


@dataclass(frozen=True)
class ClassicScene:
    """The files of one scene."""

    name: str
    folder: Path
    edition: str
    gt_left: Path | None
    mask_left: Path | None
    dmin: Path | None


def detect_edition(folder: PathLike) -> str | None:
    """The edition whose left and right images ``folder`` holds, or None."""
    folder = Path(folder)
    return next((name for name, e in EDITIONS.items()
                 if (folder / e.left).is_file() and (folder / e.right).is_file()), None)


@DATASETS.register_as("middlebury_classic")
class MiddleburyClassic(StereoDataset):
    """Middlebury 2001, 2003 and 2005/2006 scenes (see the module docstring for the files).

    Samples: ``gt_left`` = stored value / divisor, px (0 = unknown), ``gt_noc_left`` the same
    where the non-occlusion mask is 255 (2001, 2003); ``focal``, ``baseline`` (m) and
    ``doffs`` of the camera (:meth:`calibration`); empty Lidar maps.

    Args:
        root: the folder of scene folders (or one scene folder).
        edition: ``"auto"`` (each folder's edition from its files), ``"2001"``, ``"2003"``
            or ``"2005"`` (folders of other editions are then skipped).
        scenes: scene (folder) names to use, all by default.
        divisor: stored ground-truth value per pixel of disparity; by default the
            edition's (8, 4, 2). Give 1 or 3 for full- or third-size 2005/2006 scenes.
        camera: ``"nominal"`` or ``"published"`` (2005/2006's own; 2001 and 2003 have none
            and keep the nominal one).
    """

    def __init__(self, root: PathLike, edition: str = "auto", *,
                 scenes: Iterable[str] | None = None, divisor: float | None = None,
                 camera: Literal["nominal", "published"] = "nominal",
                 transform: Callable[[Sample], Sample] | None = None):
        super().__init__(transform)
        if edition != "auto" and edition not in EDITIONS:
            raise InputError(f"edition: expected 'auto' or one of {', '.join(EDITIONS)} (2005 "
                             f"also reads 2006), got {edition!r}")
        if divisor is not None and not divisor > 0:
            raise InputError(f"divisor: expected a positive number, got {divisor}")
        if camera not in ("nominal", "published"):
            raise InputError(f"camera: expected 'nominal' or 'published', got {camera!r}")
        self.divisor = divisor
        self.camera = camera
        root = Path(root)
        folders = [root] if detect_edition(root) else (
            sorted(p for p in root.iterdir() if p.is_dir()) if root.is_dir() else [])
        wanted = None if scenes is None else set(scenes)
        for folder in folders:
            found = detect_edition(folder)
            if found is None or edition not in ("auto", found):
                continue
            if wanted is not None and folder.name not in wanted:
                continue
            files = EDITIONS[found]
            mask = next((m for pattern in files.masks for m in sorted(folder.glob(pattern))),
                        None)
            gt = folder / files.gt
            self.frames.append(ClassicScene(
                folder.name, folder, found, gt if gt.is_file() else None, mask,
                folder / "dmin.txt" if (folder / "dmin.txt").is_file() else None))
        if not self.frames:
            layouts = "; ".join(f"{n}: <scene>/{e.left}, {e.right}, {e.gt}"
                                for n, e in EDITIONS.items() if edition in ("auto", n))
            raise no_frames_error("MiddleburyClassic", root, layouts)

    def scale(self, index: int) -> float:
        """Scene ``index``'s divisor: stored ground-truth value per pixel of disparity."""
        return self.divisor or EDITIONS[self.frames[index].edition].divisor

    def calibration(self, index: int) -> Calibration:
        """Scene ``index``'s camera: the nominal one, or 2005/2006's published one."""
        scene = self.frames[index]
        height, width = read_raw_image(scene.folder / EDITIONS[scene.edition].left).shape[:2]
        return self._camera(index, height, width)

    def _camera(self, index: int, height: int, width: int) -> Calibration:
        scene = self.frames[index]
        centre = ((width - 1) / 2.0, (height - 1) / 2.0)
        if self.camera == "nominal" or scene.edition != "2005":
            return pinhole_calibration(float(width), NOMINAL_BASELINE, centre,
                                       image_size=(height, width))
        scale = self.scale(index)
        dmin = float(scene.dmin.read_text().split()[0]) if scene.dmin is not None else 0.0
        return pinhole_calibration(FOCAL_2005 / scale, NOMINAL_BASELINE, centre,
                                   doffs=dmin / scale, image_size=(height, width))

    def load(self, index: int) -> Sample:
        scene = self.frames[index]
        files = EDITIONS[scene.edition]
        left = read_image(scene.folder / files.left)
        calibration = self._camera(index, *left.shape[:2])
        gt_left = gt_noc_left = None
        if scene.gt_left is not None:
            gt_left = _grey(scene.gt_left).astype(np.float32) / np.float32(self.scale(index))
            if scene.mask_left is not None:
                gt_noc_left = np.where(_grey(scene.mask_left) == NON_OCCLUDED, gt_left, 0.0)
        return make_sample(
            left=left, right=read_image(scene.folder / files.right),
            focal=calibration.focal, baseline=calibration.baseline, doffs=calibration.doffs,
            name=scene.name, gt_left=gt_left, gt_noc_left=gt_noc_left)


def _grey(path: Path) -> np.ndarray:
    """The first channel of an 8-bit image file, as stored: (H, W) uint8."""
    array = read_raw_image(path)
    if array.dtype != np.uint8:
        raise InputError(f"{str(path)!r}: expected an 8-bit image, got {array.dtype}")
    return array if array.ndim == 2 else array[..., 0]
