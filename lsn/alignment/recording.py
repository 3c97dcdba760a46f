"""The check over several frames of a recording: :func:`check_recording` (issue 38).

One frame cannot see a translation of a few cm (:mod:`lsn.alignment.check`), and a Lidar that
lags the cameras looks, frame by frame, like a rotation. Over N frames of a recording (each a
:class:`RecordedFrame`: a rectified pair, its scan, and the scans recorded just before and just
after it):

- the correction: J averaged over the frames, maximised as for one frame
  (:func:`~lsn.alignment.check.search_correction`, the same stages);
- how sure it is: each frame's own correction, searched the same way; per coordinate their
  standard deviation ``sd`` and the 95% interval ``joint +- t sd / sqrt(N)`` (Student's t with
  N - 1 degrees of freedom). Frames a few tenths of a second apart are near-copies and make the
  interval too narrow: take them spread over the recording;
- the time offsets: each pair with the scan before it and with the scan after it instead of its
  own, each pairing's correction searched the same way. When one of them scores higher than
  the frames' own scans with their correction (by :data:`~lsn.alignment.check.SCORE_MARGIN`),
  the disagreement is the Lidar's timing, not its extrinsic: the verdict is "timing".

Else the verdict looks at each coordinate's interval against :data:`ROTATION_TOLERANCE` and
:data:`TRANSLATION_TOLERANCE`: "off" when some interval lies wholly beyond the tolerance (sure
the error is larger), "ok" when every one lies wholly within it, "unsure" otherwise (more or
other frames would tell), and "off" too when the correction does not bring the points off
stereo down to what a right calibration leaves (``explained``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from lsn.alignment.check import (APPLY, AXES_TEXT, COORDINATES, SCORE_MARGIN, SEARCH_STAGES,
                                 Frame, as_pair, as_points, check_stages,
                                 corrected_calibration, explains, search_correction, shortfall,
                                 triple, verdict_text)
from lsn.data.calibration import Calibration
from lsn.errors import InputError

ROTATION_TOLERANCE = 0.15
"""deg: the error about an axis a recording's check calls too small to correct (5 cm at 20 m).
On 5 frames of ``kitti_raw_train``'s drive 0009, KITTI's own calibration is "unsure" by it: the
check finds a roll of -0.16 deg there (interval -0.24 to -0.08 deg), the rest within it."""

TRANSLATION_TOLERANCE = 0.03
"""m: the same along an axis. On those 5 frames 10 cm added sideways is found as -0.105 m
(interval -0.15 to -0.06 m, "off"), where the frames one by one find -0.03 to -0.12 m and take
the rest for a yaw; 5 cm added is not told apart from a yaw of 0.1 deg (-0.025 m found)."""

CONFIDENCE = 0.95
"""The confidence of the intervals."""

OFFSETS = (-1, 1)
"""The time offsets tried, in frames: the scan before each pair's own, the scan after it."""


@dataclass
class RecordedFrame:
    """One frame of a recording, for :func:`check_recording`.

    Attributes:
        left, right: the rectified pair, uint8 (H, W, 3) or (H, W) (or floats in [0, 1]).
        points: (N, 3|4) its scan in the Lidar's frame, m, in any order.
        calibration: the rig's calibration to check (the same for every frame).
        before, after: the scans recorded just before and just after ``points`` (the
            neighbouring frames' own), (M, 3|4) m; None where there is none.
        seconds_before, seconds_after: how long before and after ``points`` they were taken,
            s (None: not known, as in a folder of files).
        name: the frame's name, for the report.
    """

    left: Any
    right: Any
    points: Any
    calibration: Calibration
    before: Any = None
    after: Any = None
    seconds_before: float | None = None
    seconds_after: float | None = None
    name: str = ""


@dataclass
class Offset:
    """One time offset tried: each pair with the scan ``offset`` frames from its own (-1: the
    scan before, 0: its own, 1: the scan after), over the ``frames`` frames that have one; how
    far that is in time (``seconds``, the mean; None when not known); J with no correction
    (``score``) and with the pairing's own best correction (``score_corrected``,
    ``rotation_deg``, ``translation_m``), means over those frames."""

    offset: int
    frames: int
    seconds: float | None
    score: float
    score_corrected: float
    rotation_deg: tuple[float, float, float]
    translation_m: tuple[float, float, float]


@dataclass
class RecordingCheck:
    """What :func:`check_recording` found.

    Attributes:
        verdict: "ok", "off", "unsure" or "timing" (see the module).
        explained: whether the correction leaves at most
            :data:`~lsn.alignment.check.RESIDUAL_TOLERANCE` of the points off stereo (the mean
            over the frames).
        rotation_deg, translation_m: (3,) the correction of all the frames together, about and
            along :data:`~lsn.alignment.check.AXES` (deg, m).
        rotation_interval_deg, translation_interval_m: (3, 2) the 95% interval of each
            coordinate, ``(low, high)``, deg and m.
        rotation_sd_deg, translation_sd_m: (3,) the standard deviation of the frames' own
            corrections, deg and m.
        frames: the frames' names; per_frame: (N, 6) their own corrections, deg and m.
        score, score_corrected: J of the given and the corrected calibration, means over the
            frames.
        disagreement, disagreement_corrected: the share of the points more than 3 px off
            stereo, means over the frames.
        offsets: the :class:`Offset` s tried (0 first), and ``timing`` the one that explains
            the images best (0: the scans' own pairing).
        search, at_bound: as :class:`~lsn.alignment.check.CalibrationCheck`'s, of the joint
            correction.
        corrected: the calibration with the joint correction applied.
    """

    verdict: str
    explained: bool
    rotation_deg: tuple[float, float, float]
    translation_m: tuple[float, float, float]
    rotation_interval_deg: tuple[tuple[float, float], ...]
    translation_interval_m: tuple[tuple[float, float], ...]
    rotation_sd_deg: tuple[float, float, float]
    translation_sd_m: tuple[float, float, float]
    frames: tuple[str, ...]
    per_frame: np.ndarray
    score: float
    score_corrected: float
    disagreement: float
    disagreement_corrected: float
    offsets: tuple[Offset, ...]
    timing: int
    search: tuple[float, float]
    at_bound: tuple[str, ...]
    corrected: Calibration = field(repr=False)

    def to_json(self) -> dict[str, Any]:
        """The figures as plain JSON values (``corrected`` as its ``T_velo_to_cam``)."""
        out = {k: getattr(self, k) for k in (
            "verdict", "explained", "score", "score_corrected", "disagreement",
            "disagreement_corrected", "timing", "search", "at_bound")}
        out.update(rotation_deg=[round(float(v), 4) for v in self.rotation_deg],
                   translation_m=[round(float(v), 5) for v in self.translation_m],
                   rotation_interval_deg=np.round(self.rotation_interval_deg, 4).tolist(),
                   translation_interval_m=np.round(self.translation_interval_m, 5).tolist(),
                   rotation_sd_deg=np.round(self.rotation_sd_deg, 4).tolist(),
                   translation_sd_m=np.round(self.translation_sd_m, 5).tolist(),
                   frames={name: np.round(row, 5).tolist()
                           for name, row in zip(self.frames, self.per_frame)},
                   offsets=[vars(o) for o in self.offsets], axes=AXES_TEXT,
                   T_velo_to_cam_corrected=self.corrected.T_velo_to_cam.tolist())
        return out

    def __str__(self) -> str:
        bounds = self.rotation_interval_deg + self.translation_interval_m
        interval = [f"{name} {lo:+.{2 if i < 3 else 3}f} .. {hi:+.{2 if i < 3 else 3}f} "
                    f"{'deg' if i < 3 else 'm'}"
                    for i, (name, (lo, hi)) in enumerate(zip(COORDINATES, bounds))]
        lines = [f"{verdict_text(self)}: over {len(self.frames)} frames, correction rotation "
                 f"{triple(self.rotation_deg, 2)} deg, translation "
                 f"{triple(self.translation_m, 3)} m{_advice(self)}",
                 f"  ({AXES_TEXT})",
                 f"  {CONFIDENCE:.0%} intervals: " + "; ".join(interval),
                 f"  score {self.score:.4f} -> {self.score_corrected:.4f}; points off stereo by "
                 f"> 3 px {self.disagreement:.1%} -> {self.disagreement_corrected:.1%}"]
        for o in self.offsets:
            when = "its own scan" if o.offset == 0 else (
                f"the scan {'before' if o.offset < 0 else 'after'} its own"
                + (f" ({o.seconds:+.3f} s)" if o.seconds is not None else ""))
            lines.append(f"  each pair with {when}, {o.frames} frames: score {o.score:.4f}, "
                         f"{o.score_corrected:.4f} with its best correction "
                         f"{triple(o.rotation_deg, 2)} deg {triple(o.translation_m, 3)} m")
        return "\n".join(lines)


def _advice(found: RecordingCheck) -> str:
    if found.verdict == "timing":
        seconds = next(o.seconds for o in found.offsets if o.offset == found.timing)
        return (f"; but the images agree better with the scan "
                f"{'before' if found.timing < 0 else 'after'} their own"
                + (f" ({seconds:+.3f} s)" if seconds is not None else "")
                + ": the Lidar is out of step with the cameras (its time stamps, its sync); "
                "correct that before the extrinsic")
    if found.verdict == "ok":
        return (f": within +-{ROTATION_TOLERANCE:g} deg and +-{TRANSLATION_TOLERANCE:g} m in "
                "every coordinate (the intervals below), not one to apply")
    if found.verdict == "unsure":
        return (": these frames cannot tell it from no error in some coordinates (the "
                "intervals below); check more frames, spread over the recording")
    return shortfall(found) or APPLY


def _mean(values: Sequence[float]) -> float:
    values = [v for v in values if np.isfinite(v)]
    return float(np.mean(values)) if values else float("nan")


def check_recording(frames: Sequence[RecordedFrame], *,
                    search: Sequence[tuple[float, float]] = SEARCH_STAGES,
                    offsets: Sequence[int] = OFFSETS) -> RecordingCheck:
    """The check of ``calibration`` over ``frames`` (at least 2 :class:`RecordedFrame` s,
    spread over a recording; see the module): the joint correction, its intervals, the time
    offsets ``offsets`` (frames: -1, 1 or both; () for none) and the verdict."""
    from scipy import stats

    frames = list(frames)
    if len(frames) < 2:
        raise InputError(f"frames: expected at least 2 frames of a recording, got {len(frames)}")
    if not set(offsets) <= set(OFFSETS):
        raise InputError(f"offsets: expected some of {OFFSETS} (frames), got {tuple(offsets)}")
    stages = check_stages(search)
    reach = stages[-1]
    own = []
    for i, f in enumerate(frames):
        pair = as_pair(f.left, f.right)
        own.append(Frame(as_points(f.points, f"frames[{i}].points"), f.calibration, reach, pair))

    def joint(group):
        return lambda params: float(np.mean([frame.score(params) for frame in group]))

    found = search_correction(joint(own), stages)
    params = found.params
    per_frame = np.array([search_correction(frame.score, stages).params for frame in own])
    n = len(own)
    sd = per_frame.std(axis=0, ddof=1)
    half = stats.t.ppf(0.5 + CONFIDENCE / 2, n - 1) * sd / np.sqrt(n)
    interval = np.column_stack([params - half, params + half])
    residual = _mean([frame.disagreement(params) for frame in own])

    tried = [Offset(0, n, 0.0, found.start, found.best, tuple(map(float, params[:3])),
                    tuple(map(float, params[3:])))]
    gains = {}
    for offset in sorted(set(offsets)):
        key = "before" if offset < 0 else "after"
        group = [(i, Frame(as_points(getattr(f, key), f"frames[{i}].{key}"), f.calibration,
                           reach, own[i].pair))
                 for i, f in enumerate(frames) if getattr(f, key) is not None]
        if not group:
            continue
        shifted = search_correction(joint([g for _, g in group]), stages)
        seconds = [getattr(frames[i], f"seconds_{key}") for i, _ in group]
        seconds = None if None in seconds else float(np.mean(seconds)) * np.sign(offset)
        tried.append(Offset(offset, len(group), seconds, shifted.start, shifted.best,
                            tuple(map(float, shifted.params[:3])),
                            tuple(map(float, shifted.params[3:]))))
        # against the frames' own scans with their correction, over the same frames
        gains[offset] = shifted.best - float(np.mean([own[i].score(params) for i, _ in group]))
    better = {o: g for o, g in gains.items() if g >= SCORE_MARGIN}
    timing = max(better, key=better.get) if better else 0

    tolerance = np.array([ROTATION_TOLERANCE] * 3 + [TRANSLATION_TOLERANCE] * 3)
    beyond = (interval[:, 0] > tolerance) | (interval[:, 1] < -tolerance)
    within = (interval[:, 0] >= -tolerance) & (interval[:, 1] <= tolerance)
    explained = explains(residual, found.at_bound)
    verdict = ("timing" if timing else "off" if beyond.any() or not explained
               else "ok" if within.all() else "unsure")
    return RecordingCheck(
        verdict, explained, tuple(map(float, params[:3])), tuple(map(float, params[3:])),
        tuple(map(tuple, interval[:3].tolist())), tuple(map(tuple, interval[3:].tolist())),
        tuple(map(float, sd[:3])), tuple(map(float, sd[3:])),
        tuple(f.name or str(i) for i, f in enumerate(frames)), per_frame, found.start,
        found.best, _mean([frame.disagreement(np.zeros(6)) for frame in own]), residual,
        tuple(tried), timing, found.bound, found.at_bound,
        corrected_calibration(frames[0].calibration, params))
