"""The simulated Lidar as a whole: its spec, the presets, :func:`simulate_lidar`.

The paper (Section 3.2) names what goes wrong with a real Lidar: points seen through
small objects because the Lidar sits apart from the camera, a rolling-shutter shift of
moving objects, errors on reflective and transparent surfaces, and a misaligned
extrinsic ``T``; its Synthia protocol (Section 5.4) samples 10% of the pixels and adds
Gaussian noise. A real scanner adds range noise in metres (in disparity it grows with
``D^2``) and mixed pixels at depth edges, and its misalignment is one error of the rig for a
whole sequence (``misalignment.per = "sequence"``, drawn from the ``rig`` generator that
:func:`simulate_lidar` takes). :func:`simulate_lidar` simulates them from a scene's true disparity,
reproducibly from a NumPy ``Generator``, and returns the noisy points and a boolean label
per point: *wrong*, i.e. off the true disparity of the pixel it lands on by more than a
tolerance (or spurious).

Its parts, each usable alone:

- :mod:`lsn.data.lidar_points`: :class:`~lsn.data.lidar_points.LidarPoints` (column, row,
  disparity of the left view) and :func:`~lsn.data.lidar_points.wrong_points`.
- :mod:`lsn.data.lidar_beams`: where the beams land (a spinning multi-beam Lidar's scan
  lines, or random pixels) and what they return, from the Lidar's own position (the
  see-through effect).
- :mod:`lsn.data.lidar_errors`: the errors on points, in the order :func:`simulate_lidar`
  applies them: mixed pixels, range noise, reflective returns, rolling shutter,
  misalignment, Gaussian noise, random outliers.

:class:`LidarNoiseSpec` holds every parameter, one group per error, all off by default;
:data:`NOISE_PRESETS` has ``clean``, ``kitti-like``, ``realistic``, ``synthia`` and
``scanner`` (docs/lidar-noise.md tabulates them and how many points each gets wrong).
:func:`simulate_lidar_map` gives the left-view map of a simulation and its wrong pixels,
:func:`lidar_maps` the sample-dict maps of both views.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import torch
from pydantic import Field, model_validator

from lsn.data.calibration import Calibration
from lsn.data.kitti_constants import HDL64_AZIMUTH_STEP, KITTI_LIDAR_OFFSET, KITTI_LINES
from lsn.data.lidar_beams import random_pattern, sample_lidar, scan_pattern
from lsn.data.lidar_errors import (gaussian_noise, misalign, mixed_pixels, random_outliers,
                                   range_noise, reflective_returns, rolling_shutter)
from lsn.data.lidar_points import LidarPoints, wrong_points
from lsn.data.visibility import remove_hidden_points
from lsn.io import as_map
from lsn.errors import InputError, InputTypeError
from lsn.config.presets import Presets
from lsn.config.spec import Options, Spec, SpecError, validate


@dataclass(frozen=True)
class SimulatedLidar:
    """What :func:`simulate_lidar` returns: the points and which of them are wrong."""

    points: LidarPoints
    wrong: np.ndarray
    """(N,) bool: off the true disparity of its pixel by more than the tolerance."""


# -- the spec ------------------------------------------------------------------------------------
class GaussianNoise(Options):
    """Gaussian disparity noise (the Synthia protocol's)."""

    sigma: float = Field(0.0, ge=0, description="standard deviation, px of disparity (0 = off)")
    fraction: float = Field(1.0, ge=0, le=1, description="fraction of the points that get it")


class Outliers(Options):
    """Random outliers: a disparity replaced by a uniform random one."""

    fraction: float = Field(0.0, ge=0, le=1, description="fraction of the points (0 = off)")


class Misalignment(Options):
    """A small error of the extrinsic ``T``, in a random direction per frame or per sequence.

    ``per="frame"`` draws the direction from each frame's generator (a new error every
    frame); ``per="sequence"`` from the ``rig`` generator passed to :func:`simulate_lidar`,
    so all the frames simulated with the same rig share one error, as a real rig's
    calibration error is fixed.
    """

    rotation: float = Field(0.0, ge=0, description="rotation angle, degrees (0 = off)")
    translation: float = Field(0.0, ge=0, description="translation length, metres (0 = off)")
    per: Literal["frame", "sequence"] = Field(
        "frame", description="frame: a random error per frame; sequence: one error of the rig, "
        "drawn from simulate_lidar's rig= generator")


class RangeNoise(Options):
    """Range noise in metres: each depth gets ``N(0, sigma^2)`` m (a disparity error that
    grows with ``D^2``)."""

    sigma: float = Field(0.0, ge=0, description="standard deviation of the range, metres "
                         "(0 = off); an HDL-64E's is about 0.02")


class MixedPixels(Options):
    """Mixed pixels: a beam straddling a depth edge returns a depth between the two sides."""

    probability: float = Field(0.0, ge=0, le=1, description="probability of a mixed return "
                               "for a point at a depth edge (0 = off)")
    radius: float = Field(1.0, ge=0, description="the beam's footprint: a disc of this radius, "
                          "px")
    min_jump: float = Field(0.3, gt=0, description="the smallest depth jump in the footprint "
                            "that mixes, metres")


class SeeThrough(Options):
    """The Lidar looks from its own position, and sees past small foreground objects."""

    enabled: bool = False
    offset: tuple[float, float, float] = Field(
        KITTI_LIDAR_OFFSET, description="the Lidar's centre in the left camera frame "
        "(x right, y down, z forward), metres; KITTI's by default")


class RollingShutter(Options):
    """Moving objects shifted by the time the Lidar takes to sweep across them."""

    speed: float = Field(0.0, ge=0, description="largest object speed, m/s (0 = off)")
    moving: float = Field(0.5, ge=0, le=1, description="probability that an object moves")
    period: float = Field(0.1, gt=0, description="one revolution of the Lidar, seconds")


class Reflective(Options):
    """Reflective and transparent surfaces: lost returns and too-long ranges."""

    dropout: float = Field(0.0, ge=0, le=1, description="probability that a point is lost")
    error: float = Field(0.0, ge=0, le=1, description="probability of a too-long range")
    range_gain: tuple[float, float] = Field(
        (1.3, 3.0), description="a too-long range is the true one times a uniform factor in this")

    @model_validator(mode="after")
    def _check(self) -> Reflective:
        if self.dropout + self.error > 1:
            raise InputError(f"dropout + error must be <= 1, got {self.dropout} + {self.error}")
        if not 1 <= self.range_gain[0] <= self.range_gain[1]:
            raise InputError(f"range_gain: expected 1 <= low <= high, got {self.range_gain}")
        return self


class LidarNoiseSpec(Spec):
    """A simulated Lidar: where it samples, and what goes wrong. Everything is off by default."""

    type: Literal["lidar_noise"] = "lidar_noise"
    sampling: Literal["scan", "random"] = Field(
        "scan", description="scan: a spinning Lidar's beams (scan_pattern); random: a random "
        "'density' of the pixels (the Synthia protocol)")
    density: float = Field(0.1, ge=0, le=1, description="fraction of pixels, sampling='random'")
    tolerance: float = Field(1.0, gt=0, description="a point is wrong when off the true "
                             "disparity by more than this, px")
    see_through: SeeThrough = Field(default_factory=SeeThrough)
    reflective: Reflective = Field(default_factory=Reflective)
    rolling_shutter: RollingShutter = Field(default_factory=RollingShutter)
    misalignment: Misalignment = Field(default_factory=Misalignment)
    gaussian: GaussianNoise = Field(default_factory=GaussianNoise)
    range_noise: RangeNoise = Field(default_factory=RangeNoise)
    mixed_pixels: MixedPixels = Field(default_factory=MixedPixels)
    outliers: Outliers = Field(default_factory=Outliers)


NOISE_PRESETS = Presets("Lidar noise")
"""Named :class:`LidarNoiseSpec` factories: ``clean``, ``kitti-like``, ``realistic``,
``synthia``, ``scanner``."""


@NOISE_PRESETS.register
def clean() -> LidarNoiseSpec:
    """An exact 64-beam scan from the left camera's centre: no wrong point."""
    return LidarNoiseSpec()


@NOISE_PRESETS.register
def kitti_like() -> LidarNoiseSpec:
    """A raw KITTI Velodyne: its own position, moving objects, glass, a slightly wrong T.

    On :class:`lsn.data.synthetic.SyntheticScenes` about 4% of its points are off by more
    than 3 px, as KITTI's raw scans against the KITTI 2015 ground truth (the paper's Table 1:
    0.0457).
    """
    return LidarNoiseSpec(
        see_through=SeeThrough(enabled=True),
        reflective=Reflective(dropout=0.5, error=0.3),
        rolling_shutter=RollingShutter(speed=15.0, moving=0.5),
        misalignment=Misalignment(rotation=0.2, translation=0.02),
        gaussian=GaussianNoise(sigma=0.1),
        outliers=Outliers(fraction=0.01),
    )


@NOISE_PRESETS.register
def realistic() -> LidarNoiseSpec:
    """KITTI-like for a scene without labels: own position, a wrong T, noise, 3% outliers.

    The Lidar looks from its own position (KITTI's Velodyne offset, so it sees past
    foreground edges), with a slightly wrong extrinsic calibration (0.3 deg, 2 cm), 0.1 px
    Gaussian noise and 3% random outliers; no reflective surfaces or moving objects, which
    need labels that real scenes lack. What the demo simulates (on its pair about 10% of the
    points are off by more than 3 px), and the validation scenes did until 2026-12-22 (they
    now take ``scanner``).
    """
    return LidarNoiseSpec(
        see_through=SeeThrough(enabled=True),
        misalignment=Misalignment(rotation=0.3, translation=0.02),
        gaussian=GaussianNoise(sigma=0.1),
        outliers=Outliers(fraction=0.03),
    )


@NOISE_PRESETS.register
def synthia() -> LidarNoiseSpec:
    """The paper's Synthia protocol: 10% of the pixels at random, Gaussian noise on some.

    The paper varies the share of noisy points (its Fig. 5); this preset puts 3 px noise
    on 10% of them.
    """
    return LidarNoiseSpec(sampling="random", density=0.1,
                          gaussian=GaussianNoise(sigma=3.0, fraction=0.1))


@NOISE_PRESETS.register
def scanner() -> LidarNoiseSpec:
    """A real scanner on a real rig, for scenes without labels: the validation protocol's.

    What ``realistic`` has, less its per-frame misalignment and with a real scanner's errors
    in metres:

    - the Lidar's own position (KITTI's Velodyne offset): it sees past foreground edges;
    - range noise of 2 cm (1 sigma), an HDL-64E's (Velodyne's specification: under 2 cm);
      in disparity ``f B 0.02 / Z^2`` px, e.g. 0.08 px at 10 m and 2 px at 2 m on KITTI's
      rig;
    - mixed pixels: at a depth edge (a jump of more than 0.3 m within 1 px, the beam's
      footprint of a few milliradians at KITTI's 721 px focal length) half the returns get a
      depth uniformly between the near and the far side;
    - one misalignment of the rig for the whole sequence (``per="sequence"``: pass
      ``rig=``): 0.3 deg and 2 cm, as ``realistic`` (the error a target-based camera-Lidar
      calibration leaves, an assumption: no published figure of KITTI's is used);
    - 3% random outliers; no Gaussian disparity noise (the range noise replaces it);
    - no reflective surfaces or moving objects, which need labels real scenes lack.

    On three validation scenes (Middlebury 2003 cones, teddy; KITTI 2012 000070_10) 18% of
    its points are off by more than 1 px and 9% by more than 3 px (``realistic``: 15%, 8.5%;
    docs/lidar-noise.md).
    """
    return LidarNoiseSpec(
        see_through=SeeThrough(enabled=True),
        misalignment=Misalignment(rotation=0.3, translation=0.02, per="sequence"),
        range_noise=RangeNoise(sigma=0.02),
        mixed_pixels=MixedPixels(probability=0.5, radius=1.0, min_jump=0.3),
        outliers=Outliers(fraction=0.03),
    )


def _scanner_with(**changes: Any) -> LidarNoiseSpec:
    return scanner().model_copy(update=changes)


@NOISE_PRESETS.register
def scanner_outliers() -> LidarNoiseSpec:
    """``scanner`` with 15% random outliers instead of 3%: a badly filtered scan (the top of
    the outlier range the learned merge is chosen over)."""
    return _scanner_with(outliers=Outliers(fraction=0.15))


@NOISE_PRESETS.register
def scanner_misaligned() -> LidarNoiseSpec:
    """``scanner`` on a rig misaligned by 1 deg and 5 cm (for the whole sequence): an
    extrinsic from a hurried calibration."""
    return _scanner_with(misalignment=Misalignment(rotation=1.0, translation=0.05,
                                                   per="sequence"))


@NOISE_PRESETS.register
def scanner_edges() -> LidarNoiseSpec:
    """``scanner`` with every return at a depth edge mixed (within a 2 px footprint) and 5 cm
    of range noise: a wide-beam, noisier scanner."""
    return _scanner_with(mixed_pixels=MixedPixels(probability=1.0, radius=2.0, min_jump=0.3),
                         range_noise=RangeNoise(sigma=0.05))


ERROR_MODELS = ("scanner", "clean", "realistic", "scanner-outliers", "scanner-misaligned",
                "scanner-edges")
"""The family of Lidar error models a learned merge is chosen over, leaving each out in
turn (:mod:`lsn.merging.fit`), so that no one simulator is learned: lsn's presets without
labels (``kitti-like`` needs reflective masks the scenes lack) and the three ``scanner``
variants (outliers 3-15%, a misalignment of 0.3-1 deg, mixed returns at edges, range noise
2-5 cm; beam counts vary with the versions' 64 and 16 lines)."""


def lidar_noise_spec(value: Any = "clean") -> LidarNoiseSpec:
    """A :class:`LidarNoiseSpec` from a preset name, a dict or a spec."""
    if isinstance(value, LidarNoiseSpec):
        return value
    if isinstance(value, str):
        if value not in NOISE_PRESETS:
            raise SpecError(f"noise: unknown Lidar noise preset {value!r}; presets: "
                            f"{', '.join(NOISE_PRESETS.names())}")
        return NOISE_PRESETS.get(value)
    return validate(LidarNoiseSpec, value, "noise")


# -- everything at once ------------------------------------------------------------------------
def _random_direction(rng: np.random.Generator) -> np.ndarray:
    direction = rng.standard_normal(3)
    return direction / np.linalg.norm(direction)


def _rig_error(group: Misalignment, rng: np.random.Generator,
               rig: np.random.Generator | None) -> tuple[np.ndarray, np.ndarray]:
    """The rotation vector (radians) and translation (m) of the misalignment of a frame."""
    if group.per == "sequence":
        if rig is None:
            raise InputError("rig: the spec's misalignment is per sequence "
                             "(misalignment.per='sequence'), but no rig generator was given; "
                             "pass rig=np.random.default_rng(<the sequence's seed>), or set "
                             "misalignment.per to 'frame'")
        if not isinstance(rig, np.random.Generator):
            raise InputTypeError(f"rig: expected a numpy.random.Generator, got "
                                 f"{type(rig).__name__}")
        rng = copy.deepcopy(rig)  # read, not consumed: every frame gets the same error
    rotation = math.radians(group.rotation) * _random_direction(rng)
    translation = group.translation * _random_direction(rng)
    return rotation, translation


def simulate_lidar(truth: np.ndarray, calibration: Calibration, spec: Any,
                   rng: np.random.Generator, *, lines: int = KITTI_LINES,
                   horizontal_step: int = 1, reflective: np.ndarray | None = None,
                   instances: np.ndarray | None = None, rig: np.random.Generator | None = None
                   ) -> SimulatedLidar:
    """A noisy Lidar of a scene, and which of its points are wrong.

    Samples the scene (:func:`~lsn.data.lidar_beams.scan_pattern` with a random starting
    azimuth, or :func:`~lsn.data.lidar_beams.random_pattern`; from the Lidar's own position
    when ``see_through`` is on), then applies, in this order and where switched on
    (:mod:`lsn.data.lidar_errors`): :func:`~lsn.data.lidar_errors.mixed_pixels`,
    :func:`~lsn.data.lidar_errors.range_noise`,
    :func:`~lsn.data.lidar_errors.reflective_returns`,
    :func:`~lsn.data.lidar_errors.rolling_shutter` (each object of ``instances`` moves with
    probability ``moving`` at a uniform speed up to ``speed`` in a random horizontal
    direction), :func:`~lsn.data.lidar_errors.misalign` (a rotation of ``rotation`` degrees
    about a random axis and a translation of ``translation`` m in a random direction, drawn
    from ``rng`` when ``misalignment.per`` is ``"frame"``, from ``rig`` when it is
    ``"sequence"``),
    :func:`~lsn.data.lidar_errors.gaussian_noise` and
    :func:`~lsn.data.lidar_errors.random_outliers` (values up to the largest true
    disparity). The result is labelled against the truth
    (:func:`~lsn.data.lidar_points.wrong_points`).

    Args:
        truth: (H, W) true disparity of the left view, px (0 or non-finite = unknown).
        calibration: the camera.
        spec: a :class:`LidarNoiseSpec`, a preset name or a dict.
        rng: the source of randomness; the same state gives the same Lidar.
        lines, horizontal_step: beams kept and step along a beam
            (:func:`~lsn.data.lidar_beams.scan_pattern`).
        reflective: (H, W) bool, reflective and transparent pixels; needed when
            ``reflective`` noise is on.
        instances: (H, W) int, object ids (0 = static); needed when ``rolling_shutter`` is on.
        rig: the rig's generator, needed when the misalignment is per sequence (and ignored
            otherwise): the misalignment is drawn from a copy of it, so ``rig`` is not
            consumed, and every frame given the same rig (the same object, or generators
            of the same seed) gets the same error; a sequence is one rig seed.

    Returns:
        A :class:`SimulatedLidar`.
    """
    spec = lidar_noise_spec(spec)
    truth = as_map(truth, "truth")
    size = truth.shape
    tol = spec.tolerance
    if spec.sampling == "scan":
        step = HDL64_AZIMUTH_STEP * int(horizontal_step)
        pattern = scan_pattern(calibration, size, lines, horizontal_step=horizontal_step,
                               phase=float(rng.uniform(0.0, step)))
    else:
        pattern = random_pattern(size, spec.density, rng)
    offset = spec.see_through.offset if spec.see_through.enabled else None
    points = sample_lidar(truth, calibration, pattern, offset)
    group = spec.mixed_pixels
    if group.probability > 0 and len(points):
        points, _ = mixed_pixels(points, truth, calibration, rng, group.probability,
                                 group.radius, group.min_jump, tol)
    if spec.range_noise.sigma > 0:
        points, _ = range_noise(points, calibration, rng, spec.range_noise.sigma, tol)
    group = spec.reflective
    if group.dropout > 0 or group.error > 0:
        if reflective is None:
            raise InputError("reflective: the spec's reflective noise is on, but no mask of "
                             "reflective pixels was given; pass reflective=(H, W) bool, or set "
                             "reflective.dropout and reflective.error to 0")
        points, _ = reflective_returns(points, rng, reflective, group.dropout, group.error,
                                       group.range_gain, tol)
    group = spec.rolling_shutter
    if group.speed > 0:
        if instances is None:
            raise InputError("instances: the spec's rolling shutter is on, but no instance map "
                             "of the objects was given; pass instances=(H, W) int (0 = static), "
                             "or set rolling_shutter.speed to 0")
        count = int(np.max(instances)) + 1 if np.size(instances) else 1
        heading = rng.uniform(0.0, 2 * math.pi, count)
        speed = rng.uniform(0.0, group.speed, count) * (rng.random(count) < group.moving)
        velocities = np.stack([np.cos(heading), np.zeros(count), np.sin(heading)], 1)
        points, _ = rolling_shutter(points, truth, calibration, instances,
                                    velocities * speed[:, None], group.period, tol)
    group = spec.misalignment
    if group.rotation > 0 or group.translation > 0:
        rotation, translation = _rig_error(group, rng, rig)
        points, _ = misalign(points, truth, calibration, rotation, translation, tol)
    if spec.gaussian.sigma > 0 and spec.gaussian.fraction > 0:
        points, _ = gaussian_noise(points, rng, spec.gaussian.sigma, spec.gaussian.fraction, tol)
    if spec.outliers.fraction > 0 and len(points):
        known = truth[np.isfinite(truth) & (truth > 0)]
        points, _ = random_outliers(points, rng, spec.outliers.fraction,
                                    float(known.max()) if known.size else 1.0, tol)
    return SimulatedLidar(points, wrong_points(points, truth, tol))


def simulate_lidar_map(truth: np.ndarray, calibration: Calibration, spec: Any,
                       rng: np.random.Generator, *, lines: int = KITTI_LINES,
                       rig: np.random.Generator | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """A simulated Lidar of the left view as a map (:func:`simulate_lidar`, then
    :func:`lidar_maps`).

    Args:
        truth: (H, W) true disparity of the left view, px (0 or non-finite = unknown).
        calibration, spec, rng, lines, rig: as for :func:`simulate_lidar`.

    Returns:
        ``(lidar, wrong)``: (H, W) float32 disparity, px, 0 = no point (nearest point per
        pixel), and (H, W) bool, the pixels whose point is off ``truth`` by more than the
        spec's tolerance.
    """
    spec = lidar_noise_spec(spec)
    simulated = simulate_lidar(truth, calibration, spec, rng, lines=lines, rig=rig)
    maps = lidar_maps(simulated.points, truth, None, spec.tolerance)
    return maps["lidar_left"][0].numpy(), maps["outliers_left"][0].numpy()


def lidar_maps(points: LidarPoints, gt_left: np.ndarray, gt_right: np.ndarray | None = None,
               tolerance: float = 1.0, *, remove_hidden: bool = True
               ) -> dict[str, torch.Tensor]:
    """The sample-dict maps of a simulated Lidar, both views projected from the same points.

    As a real scan becomes a map (:func:`lsn.data.geometry.project_lidar`): nearest point per
    pixel, then (``remove_hidden``, the default) without the points nearer ones hide
    (:func:`lsn.data.visibility.remove_hidden_points`: most of the see-through returns of a
    Lidar sampled from its own position go; those the test misses stay, labelled wrong).

    Returns ``lidar_left``, ``lidar_right`` ((1, H, W) float32 px, 0 = no point; a right pixel
    at ``u - D``) and ``outliers_left`` ((1, H, W) bool: a point off ``gt_left`` by more than
    ``tolerance`` px), plus ``outliers_right`` when ``gt_right`` is given.
    """
    gt_left = as_map(gt_left, "gt_left")
    out: dict[str, torch.Tensor] = {}
    for side, view, truth in (("left", points, gt_left), ("right", points.to_right(), gt_right)):
        disparity = view.to_map(gt_left.shape)
        if remove_hidden:
            disparity, _ = remove_hidden_points(disparity)
        out[f"lidar_{side}"] = torch.from_numpy(disparity)[None]
        if truth is not None:
            truth = as_map(truth, f"gt_{side}")
            wrong = ((disparity > 0) & np.isfinite(truth) & (truth > 0)
                     & (np.abs(disparity - truth) > tolerance))
            out[f"outliers_{side}"] = torch.from_numpy(wrong)[None]
    return out
