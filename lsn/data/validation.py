"""The validation protocol: real scenes with ground truth, each with an input Lidar, in two splits.

Two splits, frozen here, split by scene (a scene's every Lidar density and seed stays in one):

- ``tune`` (:data:`TUNE_SCENES`): what every default, threshold, recipe, checkpoint and
  learned component of lsn is chosen on. :func:`validation_scenes` and :func:`scene_names`
  give it unless told otherwise.
- ``report`` (:data:`REPORT_SCENES`): what the README's and the docs' figures are quoted on,
  run once after choosing (``benchmarks/bench_accuracy.py --split report``), never looked at
  while choosing. Two of its scenes were seen by choices made before the split existed
  (before 2026-12-22: KITTI 2015's frame 000046 and the real scan of KITTI object frame
  000001, see ``docs/accuracy.md``); its 13 other scenes were added to the data then, and
  nothing was chosen on them.

Each split holds indoor scenes (Middlebury), driving scenes (KITTI) and one of the two KITTI
frames with a real scan. Two kinds of scene, read from the shared sample data
(``lsn.data.sample_data_dir()``, its README lists the files):

- Scenes with ground truth (Middlebury 2001, 2003, 2005/2006 at half and at third size, ETH3D,
  KITTI 2012 and 2015), each with a Lidar simulated from its ground truth
  (:func:`lsn.data.noise.simulate_lidar_map`, the :data:`NOISE` preset) at 64 and at 16 lines,
  named ``<scene>@64`` and ``<scene>@16``. Each simulation has its own seed, drawn from
  ``seed`` and the scene's name (CRC-32, stable across runs and machines); the rig's
  misalignment is drawn from ``seed`` and the scene alone, so a scene's 64- and 16-line Lidars
  share it (one rig, one sequence). Judged: every pixel with ground truth (``gt``), and the
  non-occluded ones (``gt_noc``) where the data tells them apart.
- The two KITTI object frames with their real Velodyne scans (:data:`HOLDOUT_FRAMES`,
  ``kitti_object/<frame>@holdout``): every ``holdout_every``-th beam is held out. The input
  Lidar is the projection of the other beams, the ground truth the projection of the held-out
  ones (nearest point per pixel), each without the points nearer ones hide
  (:mod:`lsn.data.visibility`; a held-out point is tested against every beam's points),
  less the few pixels where an input point lands too: the Lidar's other errors stay in both. ``@holdout32`` and ``@holdout16`` are the same frame with
  the input thinned to the beams a 32- or 16-beam scan keeps
  (:func:`lsn.data.geometry.kept_beams`), judged on the same held-out beams.

- The KITTI 2015 frames with their real raw scans (``kitti2015_scans``, the paper's KITTI 141
  set in part): the real scan is the input Lidar, as a user gives it (the points and the
  day's calibration, :attr:`ValidationScene.points`), judged on KITTI's ground truth
  (``disp_occ_0``, all pixels), named ``kitti2015_scans/<frame>@scan`` and, thinned to the
  beams a 32- or 16-beam scan keeps, ``@scan32``, ``@scan16``. Frames of one drive are
  near-copies: the split is **by drive** (:data:`SCAN_DRIVES`; :attr:`ValidationScene.group`
  is the drive), 0017 in the report split with KITTI 2015's frame 000046 (it is one of that
  drive's frames).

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
from typing import Any, Callable, Iterable, Sequence

import numpy as np
import torch

from lsn.data.calibration import Calibration, read_kitti_raw_calibration
from lsn.data.eth3d import ETH3D
from lsn.data.geometry import kept_beams, lidar_to_disparity, reduce_lines, scan_lines
from lsn.data.kitti import Kitti2012, Kitti2015, Kitti2015Scans, KittiObject
from lsn.data.kitti_constants import KITTI_LINES
from lsn.data.middlebury_classic import MiddleburyClassic
from lsn.data.noise import NOISE_PRESETS, simulate_lidar_map
from lsn.data.sample import SAMPLE_DATA_ENV, StereoDataset, sample_data_dir
from lsn.errors import InputError, size_text
from lsn.io import read_disparity_png, read_image, read_points, to_uint8

SCAN_DRIVES = {
    "2011_09_26_drive_0013": ("000018_10", "000019_10", "000020_10", "000021_10"),
    "2011_09_26_drive_0014": tuple(f"{i:06d}_10" for i in range(22, 34)),
    "2011_09_26_drive_0017": ("000043_10", "000044_10", "000045_10", "000046_10"),
    "2011_09_26_drive_0018": tuple(f"{i:06d}_10" for i in range(47, 54)),
    "2011_09_26_drive_0019": ("000054_10", "000055_10", "000056_10"),
    "2011_09_26_drive_0028": tuple(f"{i:06d}_10" for i in range(62, 70)),
    "2011_09_26_drive_0046": ("000085_10", "000086_10"),
}
"""The frames of ``kitti2015_scans`` by raw drive (its ``mapping.txt``)."""

TUNE_DRIVES = ("2011_09_26_drive_0013", "2011_09_26_drive_0014", "2011_09_26_drive_0019",
               "2011_09_26_drive_0046")
"""The drives of ``kitti2015_scans`` in the tune split: 21 frames."""

REPORT_DRIVES = ("2011_09_26_drive_0017", "2011_09_26_drive_0018", "2011_09_26_drive_0028")
"""The drives of ``kitti2015_scans`` in the report split: 19 frames (0017 holds KITTI 2015's
frame 000046, already a report scene)."""


def _scan_frames(drives: Sequence[str]) -> tuple[str, ...]:
    return tuple(f"kitti2015_scans/{frame}" for drive in drives for frame in SCAN_DRIVES[drive])


TUNE_SCENES = (
    "middlebury2001/venus", "middlebury2003/cones", "middlebury2003/teddy",
    "middlebury2005_2006/Aloe", "middlebury2005_2006/Baby1", "middlebury2005_2006/Bowling1",
    "middlebury2005_2006/Cloth1", "eth3d/terrace_2s", "kitti2012/000070_10",
    "kitti_object/000000",
) + _scan_frames(TUNE_DRIVES)
"""The tune split: everything lsn chooses is chosen on these (``<folder of the sample
data>/<scene>``; ``kitti_object/<frame>`` is a real scan with beams held out)."""

REPORT_SCENES = (
    "middlebury2001/map", "middlebury2001/poster", "middlebury2001/sawtooth",
    "middlebury2005_2006_third/Baby2", "middlebury2005_2006_third/Baby3",
    "middlebury2005_2006_third/Bowling2", "middlebury2005_2006_third/Cloth2",
    "middlebury2005_2006_third/Cloth3", "middlebury2005_2006_third/Cloth4",
    "middlebury2005_2006_third/Dolls", "middlebury2005_2006_third/Laundry",
    "middlebury2005_2006_third/Moebius", "middlebury2005_2006_third/Reindeer",
    "kitti2015/000046_10", "kitti_object/000001",
) + _scan_frames(REPORT_DRIVES)
"""The report split: the figures lsn quotes, run after choosing (never chosen on)."""

SPLITS = {"tune": TUNE_SCENES, "report": REPORT_SCENES,
          "all": TUNE_SCENES + REPORT_SCENES}
"""The splits by name; ``all`` is both (for loaders' tests, not for choosing)."""

SEEN_BEFORE_THE_SPLIT = ("kitti2015/000046_10", "kitti_object/000001")
"""Report scenes that choices made before the split (2026-12-22) saw."""

SCAN_SCENES = tuple(s for s in SPLITS["all"] if s.startswith("kitti2015_scans/"))
"""The KITTI 2015 frames with their real scans, both splits."""

GROUND_TRUTH_SCENES = tuple(s for s in SPLITS["all"] if not s.startswith("kitti_object/")
                            and s not in SCAN_SCENES)
"""Every scene with ground truth and a simulated Lidar, both splits."""

HOLDOUT_FRAMES = tuple(s.partition("/")[2] for s in SPLITS["all"]
                       if s.startswith("kitti_object/"))
"""The KITTI object frames (``kitti_object/training``) whose real scans are split by beam."""

REAL_LINES = (64, 32, 16)
"""The input beams of the real-scan scenes: all, or thinned to 32 or 16 (``@holdout32``,
``@scan32``)."""

NOISE = "scanner"
"""The noise preset of the simulated Lidar (:data:`lsn.data.noise.NOISE_PRESETS`)."""

KITTI_2015_RAW_CALIBRATION = "kitti_raw/2011_09_26"
"""The raw calibration of KITTI 2015's frame 000046 (raw drive 2011_09_26_drive_0017)."""

_DATASETS: dict[str, Callable[[Path, str], StereoDataset]] = {
    "middlebury2001": lambda folder, scene: MiddleburyClassic(folder, scenes=[scene]),
    "middlebury2003": lambda folder, scene: MiddleburyClassic(folder, scenes=[scene]),
    "middlebury2005_2006": lambda folder, scene: MiddleburyClassic(folder, scenes=[scene]),
    "middlebury2005_2006_third": lambda folder, scene: MiddleburyClassic(folder, scenes=[scene],
                                                                         divisor=3.0),
    "eth3d": lambda folder, scene: ETH3D(folder, scenes=[scene]),
    "kitti2012": lambda folder, scene: Kitti2012(folder, ids=[scene]),
    "kitti2015": lambda folder, scene: Kitti2015(folder, ids=[scene]),
}


@dataclass
class ValidationScene:
    """One validation scene: a pair, its input Lidar and the disparities it is judged on.

    Attributes:
        name: ``<scene>@<lines>`` (``"middlebury2003/cones@64"``) or
            ``kitti_object/<frame>@holdout`` (``@holdout32``, ``@holdout16``).
        left, right: (H, W, 3) uint8 images.
        lidar_left: (H, W) float32 input Lidar disparity of the left view, px, 0 = no point.
        gt: (H, W) float32 disparity judged, px, 0 = unknown (not judged).
        focal: px. baseline: m. doffs: ``cx_right - cx_left``, px (depth is
            ``baseline * focal / (disparity + doffs)``).
        lines: beams of the (simulated or thinned real) Lidar.
        lidar_wrong: (H, W) bool, the simulator's label of the input points off the truth by
            more than its tolerance (1 px), False off the points; None for a real scan.
        gt_noc: (H, W) float32, ``gt`` where the pixel is seen by both cameras, else 0; None
            where the data does not tell occluded pixels apart (ETH3D, KITTI 2015's
            ``disp_occ`` alone, the held-out beams).
        split: ``"tune"`` or ``"report"``.
        seed: the ``seed`` the Lidar was simulated with; None for a real scan.
        points: (N, 4) float32 the input scan (Velodyne frame, m) where there is one as a
            user gives it (``kitti2015_scans``; ``lidar_left`` is its projection), else None.
        calibration: the rig's calibration that projects ``points`` (else None).
        objects: (H, W) int32 KITTI's object map (0 = background, k = the k-th car), where
            the data has one, else None.
        drive: the raw drive a ``kitti2015_scans`` frame was recorded in, else None.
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
    gt_noc: np.ndarray | None = field(default=None, repr=False)
    split: str = "tune"
    seed: int | None = None
    points: np.ndarray | None = field(default=None, repr=False)
    calibration: Calibration | None = field(default=None, repr=False)
    objects: np.ndarray | None = field(default=None, repr=False)
    drive: str | None = None

    @property
    def scene(self) -> str:
        """The scene without its Lidar: ``"middlebury2003/cones"``."""
        return self.name.partition("@")[0]

    @property
    def group(self) -> str:
        """What a leave-one-out holds out together: the drive of a driving frame with a real
        scan (``"kitti2015_scans/2011_09_26_drive_0013"``: its frames are near-copies), else
        the scene."""
        return f"kitti2015_scans/{self.drive}" if self.drive is not None else self.scene

    def lidar_input(self) -> dict[str, Any]:
        """The Lidar as :func:`lsn.fuse` takes it: ``{"lidar_left": points, "calibration":
        calibration}`` where the scene has a scan, else ``{"lidar_left": map}``."""
        if self.points is not None:
            return {"lidar_left": self.points, "calibration": self.calibration}
        return {"lidar_left": self.lidar_left}


def _split_scenes(split: str) -> tuple[str, ...]:
    if split not in SPLITS:
        raise InputError(f"split: expected one of {', '.join(SPLITS)}, got {split!r}")
    return SPLITS[split]


def split_of(scene: str) -> str:
    """``"tune"`` or ``"report"``: the split that holds ``scene`` (a name with or without
    ``@...``)."""
    base = scene.partition("@")[0]
    for split in ("tune", "report"):
        if base in SPLITS[split]:
            return split
    raise InputError(f"scene: unknown validation scene {scene!r}; scenes: "
                     f"{', '.join(SPLITS['all'])}")


def _simulated_name(scene: str, lines: int, noise: str) -> str:
    return f"{scene}@{lines}" if noise == NOISE else f"{scene}@{lines}~{noise}"


def scene_names(*, split: str = "tune", lines: Sequence[int] = (64, 16),
                real_lines: Sequence[int] = REAL_LINES, noise: str = NOISE) -> list[str]:
    """The names of a split's scenes, in the order :func:`validation_scenes` gives them.

    Args:
        split: ``"tune"`` (the default: what choices are made on), ``"report"`` or ``"all"``.
        lines: beams of the simulated Lidars.
        real_lines: input beams of the real-scan scenes (64 = ``@holdout``).
        noise: the error model of the simulated Lidars (:data:`NOISE` by default; another
            preset's scenes are named ``<scene>@<lines>~<preset>``).
    """
    scenes = _split_scenes(split)
    real = [f"{'' if n == KITTI_LINES else n}" for n in real_lines]
    return ([_simulated_name(scene, n, noise) for scene in scenes if scene in GROUND_TRUTH_SCENES
             for n in lines]
            + [f"{scene}@holdout{suffix}" for scene in scenes
               if scene.startswith("kitti_object/") for suffix in real]
            + [f"{scene}@scan{suffix}" for scene in scenes if scene in SCAN_SCENES
               for suffix in real])


def scene_seed(seed: int, name: str) -> np.random.SeedSequence:
    """The seed of scene ``name``'s simulation: ``seed`` and the CRC-32 of the name."""
    return np.random.SeedSequence([int(seed), zlib.crc32(name.encode())])


def rig_seed(seed: int, scene: str) -> np.random.SeedSequence:
    """The seed of scene ``scene``'s rig (its misalignment): ``seed`` and the CRC-32 of
    ``<scene>#rig``, the same for every Lidar density of the scene."""
    return scene_seed(seed, f"{scene.partition('@')[0]}#rig")


def _check_lines(lines: Sequence[int], name: str) -> tuple[int, ...]:
    lines = tuple(int(n) for n in lines)
    if not lines or any(not 1 <= n <= KITTI_LINES for n in lines):
        raise InputError(f"{name}: expected beam counts from 1 to {KITTI_LINES}, got {lines}")
    return lines


def validation_scenes(root: str | Path | None = None, *, split: str = "tune",
                      lines: Sequence[int] = (64, 16), real_lines: Sequence[int] = REAL_LINES,
                      seed: int = 0, holdout_every: int = 5,
                      names: Iterable[str] | None = None, noise: str = NOISE
                      ) -> list[ValidationScene]:
    """A split's validation scenes (see the module docstring).

    Args:
        root: the sample data folder; by default ``lsn.data.sample_data_dir()``.
        split: ``"tune"`` (the default: what every choice is made on), ``"report"`` (what
            the figures are quoted on, never chosen on) or ``"all"``.
        lines: beams of the simulated Lidars, each 1 to 64; a scene with ground truth comes
            once per entry.
        real_lines: input beams of the real-scan scenes, each 1 to 64 (64 = ``@holdout``).
        seed: seeds every simulation (non-negative); the same seed gives the same maps.
        holdout_every: of a real scan, the beams ``holdout_every - 1``, ``2 holdout_every -
            1``... (0 = the highest) are held out as the ground truth.
        names: the scenes of the split to load (all by default): full names
            (``"eth3d/terrace_2s@16"``), or a scene's name without ``@`` for all its versions.
        noise: the error model of the simulated Lidars: :data:`NOISE` (the protocol's), or
            another :data:`lsn.data.noise.NOISE_PRESETS` name (the family a learned merge is
            chosen over, :data:`lsn.data.noise.ERROR_MODELS`); real scans are as they are.

    Returns:
        The scenes, in the order of :func:`scene_names`.
    """
    lines = _check_lines(lines, "lines")
    real_lines = _check_lines(real_lines, "real_lines")
    if int(seed) < 0:
        raise InputError(f"seed: expected a non-negative integer, got {seed}")
    if int(holdout_every) < 2:
        raise InputError(f"holdout_every: expected an integer >= 2, got {holdout_every}")
    if noise not in NOISE_PRESETS:
        raise InputError(f"noise: expected a Lidar noise preset ({', '.join(NOISE_PRESETS.names())}"
                         f"), got {noise!r}")
    chosen = scene_names(split=split, lines=lines, real_lines=real_lines, noise=noise)
    if names is not None:
        wanted = set(names)
        unknown = sorted(n for n in wanted if n not in chosen
                         and not any(c.partition("@")[0] == n for c in chosen))
        if unknown:
            elsewhere = [n for n in unknown if n.partition("@")[0] in SPLITS["all"]]
            hint = (f" ({', '.join(elsewhere)}: in the {split_of(elsewhere[0])} split; pass "
                    f"split=)" if elsewhere else "")
            raise InputError(f"names: unknown validation scene(s) {unknown} in the {split} "
                             f"split{hint}; scenes: {', '.join(chosen)} (or a name without "
                             "'@...')")
        chosen = [c for c in chosen if c in wanted or c.partition("@")[0] in wanted]
    root = _data_root(root, {c.partition("/")[0] for c in chosen})
    scenes: list[ValidationScene] = []
    for base in dict.fromkeys(c.partition("@")[0] for c in chosen):
        collection, _, scene = base.partition("/")
        if collection == "kitti_object":
            scenes += [s for s in _holdout_scenes(root, scene, int(holdout_every), real_lines)
                       if s.name in chosen]
            continue
        if collection == "kitti2015_scans":
            scenes += [s for s in scan_scenes(root / collection, scene, real_lines)
                       if s.name in chosen]
            continue
        data = _DATASETS[collection](root / collection, scene)
        sample = data[0]
        calibration = data.calibration(0)
        if calibration is None:  # KITTI 2015 without its calibration file
            calibration = read_kitti_raw_calibration(root / KITTI_2015_RAW_CALIBRATION)
        gt = sample["gt_left"][0].numpy()
        gt_noc = sample["gt_noc_left"][0].numpy() if "gt_noc_left" in sample else None
        left, right = to_uint8(sample["left"], "left"), to_uint8(sample["right"], "right")
        for n in lines:
            name = _simulated_name(base, n, noise)
            if name not in chosen:
                continue
            lidar, wrong = simulate_lidar_map(gt, calibration, noise,
                                              np.random.default_rng(scene_seed(seed, name)),
                                              lines=n,
                                              rig=np.random.default_rng(rig_seed(seed, base)))
            scenes.append(_scene(name, left, right, lidar, gt, calibration, n, wrong, gt_noc,
                                 int(seed)))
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
           calibration: Calibration, lines: int | None, wrong: np.ndarray | None,
           gt_noc: np.ndarray | None, seed: int | None, split: str | None = None
           ) -> ValidationScene:
    return ValidationScene(name, left, right, lidar.astype(np.float32), gt.astype(np.float32),
                           calibration.focal, calibration.baseline, calibration.doffs, lines,
                           wrong, None if gt_noc is None else gt_noc.astype(np.float32),
                           split_of(name) if split is None else split, seed)


def _holdout_scenes(root: Path, frame: str, every: int, real_lines: Sequence[int]
                    ) -> list[ValidationScene]:
    """A KITTI object frame whose every ``every``-th beam is held out as the ground truth, its
    input at each of ``real_lines`` beams."""
    data = KittiObject(root / "kitti_object")
    if frame not in data.names:
        raise FileNotFoundError(f"root: {str(root / 'kitti_object')!r} lacks frame {frame!r}; "
                                f"found {data.names}")
    return holdout_scenes(data, data.names.index(frame), every, real_lines,
                          name=f"kitti_object/{frame}")


def holdout_scenes(data: Any, index: int, every: int = 5,
                   real_lines: Sequence[int] = REAL_LINES, name: str | None = None
                   ) -> list[ValidationScene]:
    """Frame ``index`` of a scan dataset (:class:`~lsn.data.kitti.KittiObject`,
    :class:`~lsn.data.kitti.KittiRaw`...: ``frames`` with ``left``, ``right``, ``velodyne``,
    and ``calibration(index)``) with every ``every``-th beam held out as the ground truth, its
    input at each of ``real_lines`` beams (module docstring); named ``<name>@holdout``,
    ``@holdout32``...; ``name`` defaults to the frame's own. A frame of neither split (a
    training frame, e.g. of ``kitti_raw_train``) has ``split="train"``."""
    files, calibration = data.frames[index], data.calibration(index)
    name = files.name if name is None else name
    split = split_of(name) if name in SPLITS["all"] else "train"
    left, right = to_uint8(read_image(files.left)), to_uint8(read_image(files.right))
    height, width = left.shape[:2]
    points = torch.from_numpy(read_points(files.velodyne))
    beam = scan_lines(points, KITTI_LINES)
    held = beam % every == every - 1
    # a held-out point is judged only where it survives the hidden-point test among all the
    # beams (held out or not): the truth must not see through a foreground object either
    everything = lidar_to_disparity(points, calibration, height, width)[0].numpy()
    gt = lidar_to_disparity(points[held], calibration, height, width,
                            remove_hidden=False)[0].numpy()
    gt[np.abs(gt - everything) > 1e-4] = 0.0
    full = lidar_to_disparity(points[~held], calibration, height, width)[0].numpy()
    gt[full > 0] = 0.0  # a pixel with an input point (of the full scan) is not judged
    scenes = []
    for n in real_lines:
        given = ~held & kept_beams(n, KITTI_LINES)[beam]
        lidar = full if n == KITTI_LINES else lidar_to_disparity(
            points[given], calibration, height, width)[0].numpy()
        suffix = "" if n == KITTI_LINES else str(n)
        scenes.append(_scene(f"{name}@holdout{suffix}", left, right, lidar, gt,
                             calibration, n, None, None, None, split))
    return scenes


def scan_scenes(folder: str | Path, frame: str, real_lines: Sequence[int] = REAL_LINES
                ) -> list[ValidationScene]:
    """A ``kitti2015_scans`` frame (:class:`~lsn.data.kitti.Kitti2015Scans` under ``folder``)
    with its real scan as the input, at each of ``real_lines`` beams (``@scan``, ``@scan32``,
    ...: the beams :func:`lsn.data.geometry.reduce_lines` keeps), judged on ``disp_occ_0``.
    Scenes of neither split have ``split="train"``."""
    data = Kitti2015Scans(folder, ids=[frame.split("_")[0]])
    files, calibration = data.frames[0], data.calibration(0)
    base = f"kitti2015_scans/{files.name}"
    split = split_of(base) if base in SPLITS["all"] else "train"
    left, right = to_uint8(read_image(files.left)), to_uint8(read_image(files.right))
    height, width = left.shape[:2]
    gt = read_disparity_png(files.gt_left)
    gt_noc = None if files.gt_noc_left is None else read_disparity_png(files.gt_noc_left)
    scan = torch.from_numpy(read_points(files.velodyne))
    scenes = []
    for n in real_lines:
        points = scan if n == KITTI_LINES else reduce_lines(scan, n)
        lidar = lidar_to_disparity(points, calibration, height, width)[0].numpy()
        scene = _scene(f"{base}@scan{'' if n == KITTI_LINES else n}", left, right, lidar, gt,
                       calibration, n, None, gt_noc, None, split)
        scene.points, scene.calibration = points.numpy(), calibration
        scene.objects, scene.drive = data.objects(0), files.drive.removesuffix("_sync")
        scenes.append(scene)
    return scenes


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
