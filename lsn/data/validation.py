"""The validation protocol: real scenes with ground truth, each with an input Lidar.

What recipes, defaults and checkpoints are chosen on (never trained on). Two kinds of scene,
read from the shared sample data (``lsn.data.sample_data_dir()``, its README lists the files):

- The ten scenes with ground truth (:data:`GROUND_TRUTH_SCENES`: Middlebury 2001, 2003 and
  2005/2006, ETH3D, KITTI 2012 and 2015), each with a Lidar simulated from its ground truth
  (:func:`lsn.data.noise.simulate_lidar_map`, the ``realistic`` noise preset) at 64 and at
  16 lines, named ``<scene>@64`` and ``<scene>@16``. Each simulation has its own seed, drawn
  from ``seed`` and the scene's name (CRC-32, stable across runs and machines). Judged: every
  pixel with ground truth, occluded ones included.
- The two KITTI object frames with their real Velodyne scans (:data:`HOLDOUT_FRAMES`,
  ``kitti_object/<frame>@holdout``): every ``holdout_every``-th beam is held out. The input
  Lidar is the projection of the other beams, the ground truth the projection of the held-out
  ones (nearest point per pixel), less the few pixels where an input point lands too: the
  Lidar's own errors stay in both.

Scenes come at their native size. The Middlebury scenes use the nominal camera of
:mod:`lsn.data.middlebury_classic` (2001 and 2003 have no calibration; with 2005/2006's
published one the scenes are 1-2 m away, and the simulated Lidar's metric errors make almost
every point wrong). KITTI 2015's frame 000046 comes without its calibration file; it is raw
drive 2011_09_26_drive_0017, so its camera is that day's raw calibration
(``kitti_raw/2011_09_26``). KITTI 2012 uses its colour pair (aligned with the grey pair its
ground truth is defined on). The simulated scan is a KITTI Velodyne's (beams from +2 to
-24.8 deg about the optical axis): the top of each image gets no points.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np
import torch

from lsn.data.calibration import Calibration, read_kitti_raw_calibration
from lsn.data.eth3d import ETH3D
from lsn.data.geometry import lidar_to_disparity, scan_lines
from lsn.data.kitti import Kitti2012, Kitti2015, KittiObject
from lsn.data.kitti_constants import KITTI_LINES
from lsn.data.middlebury_classic import MiddleburyClassic
from lsn.data.noise import simulate_lidar_map
from lsn.data.sample import SAMPLE_DATA_ENV, StereoDataset, sample_data_dir
from lsn.errors import InputError, size_text
from lsn.io import read_image, read_points, to_uint8

GROUND_TRUTH_SCENES = (
    "middlebury2001/venus", "middlebury2003/cones", "middlebury2003/teddy",
    "middlebury2005_2006/Aloe", "middlebury2005_2006/Baby1", "middlebury2005_2006/Bowling1",
    "middlebury2005_2006/Cloth1", "eth3d/terrace_2s", "kitti2012/000070_10",
    "kitti2015/000046_10",
)
"""The scenes with ground truth, ``<folder of the sample data>/<scene>``."""

HOLDOUT_FRAMES = ("000000", "000001")
"""The KITTI object frames (``kitti_object/training``) whose real scans are split by beam."""

NOISE = "realistic"
"""The noise preset of the simulated Lidar (:data:`lsn.data.noise.NOISE_PRESETS`)."""

KITTI_2015_RAW_CALIBRATION = "kitti_raw/2011_09_26"
"""The raw calibration of KITTI 2015's frame 000046 (raw drive 2011_09_26_drive_0017)."""

_DATASETS: dict[str, Callable[[Path, str], StereoDataset]] = {
    "middlebury2001": lambda folder, scene: MiddleburyClassic(folder, scenes=[scene]),
    "middlebury2003": lambda folder, scene: MiddleburyClassic(folder, scenes=[scene]),
    "middlebury2005_2006": lambda folder, scene: MiddleburyClassic(folder, scenes=[scene]),
    "eth3d": lambda folder, scene: ETH3D(folder, scenes=[scene]),
    "kitti2012": lambda folder, scene: Kitti2012(folder, ids=[scene]),
    "kitti2015": lambda folder, scene: Kitti2015(folder, ids=[scene]),
}


@dataclass
class ValidationScene:
    """One validation scene: a pair, its input Lidar and the disparities it is judged on.

    Attributes:
        name: ``<scene>@<lines>`` (``"middlebury2003/cones@64"``) or
            ``kitti_object/<frame>@holdout``.
        left, right: (H, W, 3) uint8 images.
        lidar_left: (H, W) float32 input Lidar disparity of the left view, px, 0 = no point.
        gt: (H, W) float32 disparity judged, px, 0 = unknown (not judged).
        focal: px. baseline: m. doffs: ``cx_right - cx_left``, px (depth is
            ``baseline * focal / (disparity + doffs)``).
        lines: beams of the simulated Lidar; None for a real scan.
        lidar_wrong: (H, W) bool, the simulator's label of the input points off the truth by
            more than its tolerance (1 px), False off the points; None for a real scan.
    """

    name: str
    left: np.ndarray = field(repr=False)
    right: np.ndarray = field(repr=False)
    lidar_left: np.ndarray = field(repr=False)
    gt: np.ndarray = field(repr=False)
    focal: float
    baseline: float
    doffs: float
    lines: int | None
    lidar_wrong: np.ndarray | None = field(repr=False)


def scene_names(*, lines: Sequence[int] = (64, 16)) -> list[str]:
    """The names of the protocol's scenes, in the order :func:`validation_scenes` gives them."""
    return ([f"{scene}@{n}" for scene in GROUND_TRUTH_SCENES for n in lines]
            + [f"kitti_object/{frame}@holdout" for frame in HOLDOUT_FRAMES])


def scene_seed(seed: int, name: str) -> np.random.SeedSequence:
    """The seed of scene ``name``'s simulation: ``seed`` and the CRC-32 of the name."""
    return np.random.SeedSequence([int(seed), zlib.crc32(name.encode())])


def validation_scenes(root: str | Path | None = None, *, lines: Sequence[int] = (64, 16),
                      seed: int = 0, holdout_every: int = 5,
                      names: Iterable[str] | None = None) -> list[ValidationScene]:
    """The validation scenes (see the module docstring): 22 by default.

    Args:
        root: the sample data folder; by default ``lsn.data.sample_data_dir()``.
        lines: beams of the simulated Lidars, each 1 to 64; a scene with ground truth comes
            once per entry.
        seed: seeds every simulation (non-negative); the same seed gives the same maps.
        holdout_every: of a real scan, the beams ``holdout_every - 1``, ``2 holdout_every -
            1``... (0 = the highest) are held out as the ground truth.
        names: the scenes to load (all by default): full names (``"eth3d/terrace_2s@16"``),
            or a scene's name without ``@`` for all its versions.

    Returns:
        The scenes, in the order of :func:`scene_names`.
    """
    lines = tuple(int(n) for n in lines)
    if not lines or any(not 1 <= n <= KITTI_LINES for n in lines):
        raise InputError(f"lines: expected beam counts from 1 to {KITTI_LINES}, got {lines}")
    if int(seed) < 0:
        raise InputError(f"seed: expected a non-negative integer, got {seed}")
    if int(holdout_every) < 2:
        raise InputError(f"holdout_every: expected an integer >= 2, got {holdout_every}")
    chosen = scene_names(lines=lines)
    if names is not None:
        wanted = set(names)
        unknown = sorted(n for n in wanted if n not in chosen
                         and not any(c.partition("@")[0] == n for c in chosen))
        if unknown:
            raise InputError(f"names: unknown validation scene(s) {unknown}; scenes: "
                             f"{', '.join(chosen)} (or a name without '@...')")
        chosen = [c for c in chosen if c in wanted or c.partition("@")[0] in wanted]
    root = _data_root(root, {c.partition("/")[0] for c in chosen})
    scenes: list[ValidationScene] = []
    for base in dict.fromkeys(c.partition("@")[0] for c in chosen):
        collection, _, scene = base.partition("/")
        if collection == "kitti_object":
            scenes.append(_holdout_scene(root, scene, int(holdout_every)))
            continue
        data = _DATASETS[collection](root / collection, scene)
        sample = data[0]
        calibration = data.calibration(0)
        if calibration is None:  # KITTI 2015 without its calibration file
            calibration = read_kitti_raw_calibration(root / KITTI_2015_RAW_CALIBRATION)
        gt = sample["gt_left"][0].numpy()
        left, right = to_uint8(sample["left"], "left"), to_uint8(sample["right"], "right")
        for n in lines:
            name = f"{base}@{n}"
            if name not in chosen:
                continue
            lidar, wrong = simulate_lidar_map(gt, calibration, NOISE,
                                              np.random.default_rng(scene_seed(seed, name)),
                                              lines=n)
            scenes.append(_scene(name, left, right, lidar, gt, calibration, n, wrong))
    return scenes


def _data_root(root: str | Path | None, collections: set[str]) -> Path:
    if root is None:
        root = sample_data_dir()
        if root is None:
            raise FileNotFoundError(f"root: no sample data folder found; pass root= or set "
                                    f"${SAMPLE_DATA_ENV}")
    root = Path(root)
    folders = sorted(collections | ({"kitti_raw"} if "kitti2015" in collections else set()))
    missing = [f for f in folders if not (root / f).is_dir()]
    if missing:
        raise FileNotFoundError(f"root: {str(root)!r} lacks the validation folder(s) {missing}; "
                                f"expected the sample data's {folders}")
    return root


def _scene(name: str, left: np.ndarray, right: np.ndarray, lidar: np.ndarray, gt: np.ndarray,
           calibration: Calibration, lines: int | None, wrong: np.ndarray | None
           ) -> ValidationScene:
    return ValidationScene(name, left, right, lidar.astype(np.float32), gt.astype(np.float32),
                           calibration.focal, calibration.baseline, calibration.doffs, lines,
                           wrong)


def _holdout_scene(root: Path, frame: str, every: int) -> ValidationScene:
    """A KITTI object frame whose every ``every``-th beam is held out as the ground truth."""
    data = KittiObject(root / "kitti_object")
    if frame not in data.names:
        raise FileNotFoundError(f"root: {str(root / 'kitti_object')!r} lacks frame {frame!r}; "
                                f"found {data.names}")
    index = data.names.index(frame)
    files, calibration = data.frames[index], data.calibration(index)
    left, right = to_uint8(read_image(files.left)), to_uint8(read_image(files.right))
    height, width = left.shape[:2]
    points = torch.from_numpy(read_points(files.velodyne))
    held = scan_lines(points, KITTI_LINES) % every == every - 1
    lidar = lidar_to_disparity(points[~held], calibration, height, width)[0].numpy()
    gt = lidar_to_disparity(points[held], calibration, height, width)[0].numpy()
    gt[lidar > 0] = 0.0  # a pixel with an input point is not judged
    return _scene(f"kitti_object/{frame}@holdout", left, right, lidar, gt, calibration, None, None)


def describe(scene: ValidationScene) -> str:
    """One line: name, size, input Lidar density (and wrong share), ground truth."""
    height, width = scene.gt.shape
    points = scene.lidar_left > 0
    wrong = (f", {scene.lidar_wrong[points].mean():.1%} wrong"
             if scene.lidar_wrong is not None and points.any() else "")
    known = scene.gt > 0
    top = float(scene.gt.max()) if known.any() else 0.0
    return (f"{scene.name}: {size_text(height, width)}, Lidar {points.mean():.2%} of "
            f"pixels{wrong}, gt {known.mean():.1%} of pixels, max {top:.1f} px")
