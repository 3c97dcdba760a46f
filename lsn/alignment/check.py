"""Does the Lidar agree with the images? :func:`check_calibration` (issues 31, 38).

Misalignment of the Lidar and the cameras is the paper's premise and the error users of
Lidar-stereo methods report hurts most. From one frame, the check scores a calibration by

    J = A_stereo + A_edges

A_stereo (:mod:`lsn.alignment.stereo_agreement`): how well the points' disparities agree with
the pair's own stereo match where it is sure; A_edges (:mod:`lsn.alignment.edges`): how well the
scan's depth discontinuities land on image edges (Levinson and Thrun, RSS 2013). Stereo sees a
wrong depth (a forward offset, a pitch that moves the ground's points to other rows); edges see
a sideways shift (yaw, a lateral offset) that stereo barely notices on a road.

J is maximised over corrections of the extrinsic, ``T' = dT T_velo_to_cam``. ``dT`` is a
rotation vector (deg) about the x (right), y (down) and z (forward) axes of the camera frame
``T_velo_to_cam`` maps into (KITTI's camera 0, a rig's left camera; for small angles the pitch,
the yaw and the roll) and a translation (m) along the same axes: :data:`AXES`. The search is
Powell's method within bounds (``scipy.optimize.minimize``), widened in stages
(:data:`SEARCH_STAGES`): each stage starts from the last one's best, and a wider stage is
searched only when a coordinate of the best correction ends on the bound. When it still does in
the last stage the result names those coordinates (``at_bound``): the error may be larger than
the search can undo.

The verdict is "off" when the best correction is larger than :data:`ROTATION_TOLERANCE` or
:data:`TRANSLATION_TOLERANCE` and raises J by at least :data:`SCORE_MARGIN`, or when the points
still off stereo after it are more than :data:`RESIDUAL_TOLERANCE`; else "ok", and the
correction found is within what one frame can tell (not one to apply). ``explained`` says
whether the correction brings the points off stereo down to what a right calibration leaves,
without ending on the search's bound: "off, and the correction found does not explain it" when
not (an error beyond the search, a Lidar out of step with the cameras, a scene that moved).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any, Callable, Sequence

import numpy as np

from lsn.alignment.edges import edge_map, edge_score, scan_discontinuities
from lsn.alignment.stereo_agreement import agreement, disagreement, stereo_disparity
from lsn.data.calibration import Calibration, as_calibration
from lsn.errors import InputError, warn_input
from lsn.pipeline.inputs import (as_image, as_points as checked_points,
                                 check_calibration_size, refuse_same_view)
from lsn.pipeline.pair_check import swapped_pair_message

ROTATION_TOLERANCE = 0.3
"""deg: a best correction of at most this rotation (and the translation tolerance) is "ok".
Chosen on 17 frames of ``kitti_raw_train`` with KITTI's calibration: the correction one frame
finds for it is at most 0.25 deg (mostly a roll of -0.1 deg); a yaw or pitch of 0.5 deg added
is found within 0.1 deg. Measured again with this search and the edge term's image neighbours
(issue 38) on 10 of those frames (6 of drive 0009, 4 of 0016): at most 0.25 deg for KITTI's
calibration; 1 deg of yaw, 0.5 deg of pitch and 1 deg of roll added found within 0.16, 0.02
and 0.09 deg of what the same frame finds for KITTI's own (0.21, 0.06, 0.21 deg of the
rotation added)."""

TRANSLATION_TOLERANCE = 0.15
"""m: the same for the translation. One frame sees a translation poorly: on the same 17
frames the correction found for KITTI's own calibration reaches 0.12 m (a forward offset of
5 cm moves a 20 m point's disparity by 0.05 px), so only offsets well beyond that are "off"
(0.11 m on the 10 frames measured again). Several frames see more:
:mod:`lsn.alignment.recording`."""

SCORE_MARGIN = 0.005
"""The least gain in J that makes a correction worth reporting as "off"."""

RESIDUAL_TOLERANCE = 0.2
"""The most points off stereo by more than 3 px (a share) that a correction may leave and still
explain the disagreement: KITTI's calibration leaves at most 0.13 on the 10 frames above, and
so do the corrections of the rotations added there."""

SEARCH_STAGES = ((2.0, 0.2), (5.0, 0.5), (10.0, 1.0))
"""The bounds searched in turn, ``(deg about each axis, m along each)``; see the module."""

UNITS = np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1])
"""deg, deg, deg, m, m, m: the unit of each coordinate in the search (Powell's steps and
tolerances are in these)."""

SEARCH_TOLERANCE = 0.05
"""Powell's ``xtol`` in :data:`UNITS`: the resolution of its line searches (0.05 deg, 5 mm)."""

STEP_GAIN = 2e-4
"""Powell's ``ftol``: the search stops when a round raises J by less than about this. J is
flat to this level in the directions one frame cannot see (a forward offset of a few cm moves a
20 m point's disparity by 0.1 px), where smaller gains are noise."""

ON_BOUND = 2 * SEARCH_TOLERANCE
"""A coordinate ends on the bound when it comes this near it, in :data:`UNITS` (a line search
stops about its tolerance short of a bound)."""

MIN_DEPTH = 1.0
"""m: points nearer the camera than this are left out (the rig itself, its mounting)."""

MIN_POINTS = 5000
"""The fewest of the scan's points in the left image one frame's verdict is given on. Measured
on KITTI object frames 0 and 1 (17,816 and 19,264 points in view) with random subsets, 4 each:
with about 5,000 points KITTI's calibration is "ok" 7 times in 8 and 1 deg of yaw added is
"off" 8 in 8 (found as 0.97-1.18 deg); with 3,000 or 2,000 KITTI's own is "off" 5 or 2 in 8,
with 1,000 2 in 2, and with 300 or fewer the yaw found is wrong. With fewer points, check a
recording, whose frames add up (:mod:`lsn.alignment.recording`)."""

AXES = ("x (right)", "y (down)", "z (forward)")
"""The axes of ``dT``: of the camera frame ``T_velo_to_cam`` maps into."""

COORDINATES = tuple(f"rotation about {a[0]}" for a in AXES) + tuple(
    f"translation along {a[0]}" for a in AXES)
"""The names of the six coordinates of a correction, as ``at_bound`` gives them."""


def triple(values: Sequence[float], digits: int) -> str:
    """``(+a, +b, +c)``: three numbers with their signs and ``digits`` decimals."""
    return "(" + ", ".join(f"{v:+.{digits}f}" for v in values) + ")"


AXES_TEXT = (f"rotation vector about and translation along the {', '.join(AXES)} axes of the "
             "camera T_velo_to_cam maps into (KITTI's camera 0, a rig's left camera), applied "
             "as T' = dT T_velo_to_cam")
"""What the printed triples are, said once under them."""


@dataclass
class CalibrationCheck:
    """What :func:`check_calibration` found.

    Attributes:
        verdict: "ok" or "off".
        explained: whether the correction leaves at most :data:`RESIDUAL_TOLERANCE` of the
            points off stereo (what a right calibration leaves) and did not end on the
            search's bound.
        rotation_deg: (3,) the best correction's rotation vector about :data:`AXES`, deg (for
            small angles the pitch, yaw and roll; apply it as ``corrected``).
        translation_m: (3,) its translation along :data:`AXES`, m.
        score, score_corrected: J of the given calibration and of the corrected one.
        disagreement, disagreement_corrected: the share of the points on pixels stereo is
            sure of that are more than 3 px off its disparity, before and after.
        points: the scan's points that land in the left image.
        search: ``(deg, m)``: the bound of the last stage searched.
        at_bound: the :data:`COORDINATES` of the correction that ended on that bound (empty
            when none did): the error may be larger than the search reaches.
        corrected: the calibration with the correction applied.
    """

    verdict: str
    explained: bool
    rotation_deg: tuple[float, float, float]
    translation_m: tuple[float, float, float]
    score: float
    score_corrected: float
    disagreement: float
    disagreement_corrected: float
    points: int
    search: tuple[float, float]
    at_bound: tuple[str, ...]
    corrected: Calibration

    def to_json(self) -> dict[str, Any]:
        """The figures as plain JSON values (``corrected`` as its ``T_velo_to_cam``)."""
        out = {k: v for k, v in asdict(self).items() if k != "corrected"}
        out["rotation_deg"] = [round(float(v), 4) for v in self.rotation_deg]
        out["translation_m"] = [round(float(v), 5) for v in self.translation_m]
        out["axes"] = AXES_TEXT
        out["T_velo_to_cam_corrected"] = self.corrected.T_velo_to_cam.tolist()
        return out

    def __str__(self) -> str:
        lines = [f"{verdict_text(self)}: best correction rotation "
                 f"{triple(self.rotation_deg, 2)} deg, translation "
                 f"{triple(self.translation_m, 3)} m{_advice(self)}",
                 f"  ({AXES_TEXT})",
                 f"  score {self.score:.4f} -> {self.score_corrected:.4f}; points off stereo by "
                 f"> 3 px {self.disagreement:.1%} -> {self.disagreement_corrected:.1%} "
                 f"({self.points} points in the image)"]
        return "\n".join(lines)


def verdict_text(found) -> str:
    """The verdict of a :class:`CalibrationCheck` (or of a check over a recording) as printed:
    the verdict, and whether the correction explains it."""
    if found.verdict == "off" and not found.explained:
        return "off, and the correction found does not explain it"
    return found.verdict


def shortfall(found) -> str:
    """What a check's correction fails to explain, as printed after it ("" when it explains
    the disagreement): the points it leaves off stereo, the bound the search reached."""
    text = ""
    if found.disagreement_corrected > RESIDUAL_TOLERANCE:
        text += (f"; it leaves {found.disagreement_corrected:.1%} of the points off stereo "
                 f"(a right calibration leaves under {RESIDUAL_TOLERANCE:.0%})")
    if found.at_bound:
        text += (f"; the search reached its bound (+-{found.search[0]:g} deg, "
                 f"+-{found.search[1]:g} m) in {', '.join(found.at_bound)}: the error may be "
                 "larger than it can undo")
    return text


APPLY = "; apply it as T' = dT T_velo_to_cam (the JSON's T_velo_to_cam_corrected)"
"""What the printed line says after a correction that explains an "off"."""


def _advice(found: CalibrationCheck) -> str:
    if found.verdict == "ok":
        return (f": within what one frame can tell ({ROTATION_TOLERANCE} deg, "
                f"{TRANSLATION_TOLERANCE} m, or a gain in score under {SCORE_MARGIN}), not one "
                "to apply")
    return shortfall(found) or APPLY


def correction(rotation_deg: Any, translation_m: Any) -> np.ndarray:
    """(4, 4) ``dT``: the rotation vector ``rotation_deg`` (deg, about :data:`AXES`) and the
    translation ``translation_m`` (m, along them)."""
    import cv2

    out = np.eye(4)
    out[:3, :3] = cv2.Rodrigues(np.radians(np.asarray(rotation_deg, np.float64)).reshape(3, 1))[0]
    out[:3, 3] = np.asarray(translation_m, np.float64)
    return out


def corrected_calibration(calibration: Calibration, params: np.ndarray) -> Calibration:
    """``calibration`` with the correction ``params`` (6,) (deg, deg, deg, m, m, m) applied."""
    return replace(calibration, T_velo_to_cam=correction(params[:3], params[3:])
                   @ calibration.T_velo_to_cam)


def check_stages(search: Any) -> tuple[tuple[float, float], ...]:
    """``search`` as stages of ``(deg, m)`` bounds, checked: positive, finite, widening."""
    try:
        stages = tuple((float(r), float(t)) for r, t in search)
    except (TypeError, ValueError):
        stages = ()
    if not stages or not all(np.isfinite(s).all() and min(s) > 0 for s in stages) or any(
            b[0] < a[0] or b[1] < a[1] for a, b in zip(stages, stages[1:])):
        raise InputError(f"search: expected stages of (deg, m) bounds, positive and widening "
                         f"stage by stage, such as {SEARCH_STAGES}, got {search!r}")
    return stages


class Pair:
    """What every scan paired with one rectified pair shares: stereo's match and the edge map.

    Args:
        left, right: the rectified pair, uint8 (H, W, 3) or (H, W).
        max_disparity: px, the range stereo searches.
    """

    def __init__(self, left: np.ndarray, right: np.ndarray, max_disparity: float):
        self.height, self.width = left.shape[:2]
        grey = left.astype(np.float32).mean(axis=2) if left.ndim == 3 else left
        self.edges = edge_map(grey)
        self.stereo = stereo_disparity(left, right, max_disparity)


class Frame:
    """J of one scan against one rectified pair as a function of the correction.

    Only the points that may land in the image under a correction within ``reach`` (deg, m)
    are kept; their edge weights are found where they land with no correction.

    Args:
        points: (N, 3|4) the scan in the Lidar's frame, m, in any order.
        calibration: the rig's calibration to check.
        reach: ``(deg, m)``: the widest correction searched.
        pair: the pair's :class:`Pair`, or the pair itself (uint8 (H, W, 3) or (H, W) twice),
            matched here over the scan's disparities.
    """

    def __init__(self, points: np.ndarray, calibration: Calibration,
                 reach: tuple[float, float], pair: Pair | tuple[np.ndarray, np.ndarray]):
        self.calibration = calibration
        self.height, self.width = (pair.height, pair.width) if isinstance(pair, Pair) else (
            pair[0].shape[:2])
        check_calibration_size(calibration, (self.height, self.width))
        rect = np.eye(4)
        rect[:3, :3] = calibration.R_rect
        camera = np.column_stack([points[:, :3], np.ones(len(points))]) @ (
            rect @ calibration.T_velo_to_cam).T
        ahead = np.flatnonzero(camera[:, 2] > 0)
        pixel = camera[ahead, :3] @ calibration.P_left[:, :3].T + calibration.P_left[:, 3]
        cols, rows = pixel[:, 0] / pixel[:, 2], pixel[:, 1] / pixel[:, 2]
        angle = np.radians(reach[0])
        # px a correction within reach can move a point by, with room to spare
        margin = 1.2 * (calibration.focal * (np.tan(angle) + reach[1] / camera[ahead, 2])
                        + angle * np.hypot(self.height, self.width) / 2)
        near = ((cols > -margin) & (cols < self.width + margin)
                & (rows > -margin) & (rows < self.height + margin))
        self.camera_points = camera[ahead[near]]
        self.rect = rect
        self.weights = scan_discontinuities(cols[near], rows[near],
                                            np.linalg.norm(self.camera_points[:, :3], axis=1),
                                            calibration.focal)
        self.fb = calibration.focal * calibration.baseline
        cols, _, disparity, _ = self.project(np.eye(4))
        self.in_image = int(cols.size)
        if cols.size == 0:
            raise InputError("points: expected a scan that lands in the left image, got none "
                             "with this calibration")
        if not isinstance(pair, Pair):
            top = min(float(np.percentile(disparity, 99.5)) * 1.3 + 16, self.width - 32)
            pair = Pair(*pair, max(16.0, top))
        self.pair = pair

    def project(self, delta: np.ndarray):
        """``(cols, rows, disparity, index)`` of the points in the left image with ``dT``
        (``index`` into the kept points)."""
        c = self.calibration
        # dT acts in the frame T_velo_to_cam maps into, before the rectifying rotation
        camera = self.camera_points @ (self.rect @ delta @ self.rect.T).T
        h = camera[:, :3] @ c.P_left[:, :3].T + c.P_left[:, 3]
        depth = camera[:, 2]
        ahead = depth > MIN_DEPTH
        u = np.round(h[ahead, 0] / h[ahead, 2]).astype(np.int64)
        v = np.round(h[ahead, 1] / h[ahead, 2]).astype(np.int64)
        inside = (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)
        index = np.flatnonzero(ahead)[inside]
        return u[inside], v[inside], self.fb / depth[index], index

    def score(self, params: np.ndarray) -> float:
        """J with the correction ``params`` (6,): deg, deg, deg, m, m, m."""
        cols, rows, disparity, index = self.project(correction(params[:3], params[3:]))
        return (agreement(self.pair.stereo, cols, rows, disparity)
                + edge_score(self.pair.edges, cols, rows, self.weights[index]))

    def disagreement(self, params: np.ndarray) -> float:
        """The share of points on sure pixels more than 3 px off stereo with ``params``."""
        cols, rows, disparity, _ = self.project(correction(params[:3], params[3:]))
        return disagreement(self.pair.stereo, cols, rows, disparity)


@dataclass
class Search:
    """What :func:`search_correction` found: ``params`` (6,) deg, deg, deg, m, m, m; J at no
    correction (``start``) and at ``params`` (``best``); the bound of the last stage searched
    ``(deg, m)`` and the :data:`COORDINATES` that ended on it."""

    params: np.ndarray
    start: float
    best: float
    bound: tuple[float, float]
    at_bound: tuple[str, ...]


def search_correction(score: Callable[[np.ndarray], float],
                      stages: Sequence[tuple[float, float]] = SEARCH_STAGES) -> Search:
    """The correction (6,) that maximises ``score`` (of a correction (6,): deg, deg, deg, m,
    m, m), stage by stage from none (see the module)."""
    from scipy.optimize import minimize

    first = score(np.zeros(6))
    kept = {"params": np.zeros(6), "best": first}

    def cost(x: np.ndarray) -> float:
        # Powell's bounded line searches need not come back to their start: keep the best seen
        value = score(x * UNITS)
        if value > kept["best"]:
            kept.update(params=x * UNITS, best=value)
        return -value

    for rotation, translation in stages:
        bound = np.array([rotation] * 3 + [translation] * 3) / UNITS
        minimize(cost, np.clip(kept["params"] / UNITS, -bound, bound), method="Powell",
                 bounds=list(zip(-bound, bound)),
                 options={"xtol": SEARCH_TOLERANCE, "ftol": STEP_GAIN})
        at = np.abs(kept["params"] / UNITS) >= bound - ON_BOUND
        if not at.any():
            break
    return Search(kept["params"], float(first), float(kept["best"]), (rotation, translation),
                  tuple(name for name, hit in zip(COORDINATES, at) if hit))


def explains(residual: float, at_bound: Sequence[str]) -> bool:
    """Whether a correction that leaves the share ``residual`` of the points off stereo and
    ended on the search's bound in the coordinates ``at_bound`` explains the disagreement."""
    return not residual > RESIDUAL_TOLERANCE and not at_bound


def as_pair(left: Any, right: Any) -> tuple[np.ndarray, np.ndarray]:
    """The pair as uint8 arrays of one shape (InputError naming ``right`` otherwise)."""
    from lsn.io import to_uint8

    left, right = np.asarray(to_uint8(left, "left")), np.asarray(to_uint8(right, "right"))
    if left.shape != right.shape or left.ndim not in (2, 3):
        raise InputError(f"right: expected the left image's shape {left.shape}, got "
                         f"{right.shape}")
    refuse_same_view(left, right)
    swapped = swapped_pair_message(as_image(left, "left"), as_image(right, "right"))
    if swapped is not None:
        warn_input(swapped)
    return left, right


def as_points(points: Any, name: str = "points") -> np.ndarray:
    """A scan as (N, 3|4) float64 (InputError naming ``name`` otherwise; points with NaN or
    inf are refused as :func:`lsn.fuse`, hence ``lsn infer``, refuses them)."""
    points = np.asarray(points, np.float64)
    if points.ndim != 2 or points.shape[1] not in (3, 4) or len(points) == 0:
        raise InputError(f"{name}: expected a non-empty (N, 3) or (N, 4) scan, m, got shape "
                         f"{points.shape}")
    checked_points(points, name)
    return points


def check_calibration(left: Any, right: Any, points: Any, calibration: Calibration | str, *,
                      search: Sequence[tuple[float, float]] = SEARCH_STAGES
                      ) -> CalibrationCheck:
    """How well the scan ``points`` agrees with the pair under ``calibration``, the best
    correction found within the stages ``search`` (deg, m) and the verdict (see the module).

    Args:
        left, right: the rectified pair, uint8 (H, W, 3) or (H, W) (or floats in [0, 1]).
        points: (N, 3|4) the scan in the Lidar's frame, m, in any order.
        calibration: the rig's :class:`~lsn.data.calibration.Calibration`, or a calibration
            file (:func:`lsn.data.read_calibration`, as :func:`lsn.fuse` takes it).
        search: the bounds searched in turn, ``(deg, m)`` each (:data:`SEARCH_STAGES`).
    """
    calibration = as_calibration(calibration)
    left, right = as_pair(left, right)
    points = as_points(points)
    stages = check_stages(search)
    frame = Frame(points, calibration, stages[-1], (left, right))
    if frame.in_image < MIN_POINTS:
        raise InputError(f"points: expected at least {MIN_POINTS} of the scan's points in the "
                         f"left image for a verdict, got {frame.in_image} (of {len(points)}) "
                         "with this calibration; fewer cannot tell a right calibration from "
                         "a wrong one: check a recording, whose frames add up")
    found = search_correction(frame.score, stages)
    rotation, translation = found.params[:3], found.params[3:]
    residual = frame.disagreement(found.params)
    explained = explains(residual, found.at_bound)
    large = (np.linalg.norm(rotation) > ROTATION_TOLERANCE
             or np.linalg.norm(translation) > TRANSLATION_TOLERANCE)
    off = (large and found.best - found.start >= SCORE_MARGIN) or not explained
    return CalibrationCheck("off" if off else "ok", explained, tuple(map(float, rotation)),
                            tuple(map(float, translation)), found.start, found.best,
                            frame.disagreement(np.zeros(6)), residual, frame.in_image,
                            found.bound, found.at_bound,
                            corrected_calibration(calibration, found.params))
