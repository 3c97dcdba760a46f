"""Does the Lidar agree with the images? :func:`check_calibration` (issue 31).

Misalignment of the Lidar and the cameras is the paper's premise and the error users of
Lidar-stereo methods report hurts most. From one frame, the check scores a calibration by

    J = A_stereo + A_edges

A_stereo (:mod:`lsn.alignment.stereo_agreement`): how well the points' disparities agree with
the pair's own stereo match where it is sure; A_edges (:mod:`lsn.alignment.edges`): how well the
scan's depth discontinuities land on image edges (Levinson and Thrun, RSS 2013). Stereo sees a
wrong depth (a forward offset, a pitch that moves the ground's points to other rows); edges see
a sideways shift (yaw, a lateral offset) that stereo barely notices on a road. J is then
maximised over small corrections of the extrinsic, ``T' = dT T_velo_to_cam`` with ``dT`` a
rotation about the reference camera's x, y, z axes (degrees) and a translation in its frame
(metres), by coordinate ascent from no correction with halving steps. The verdict is "off" when
the best correction is larger than :data:`ROTATION_TOLERANCE` or
:data:`TRANSLATION_TOLERANCE` and raises J by at least :data:`SCORE_MARGIN`; else "ok".
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from lsn.alignment.edges import edge_map, edge_score, scan_discontinuities
from lsn.alignment.stereo_agreement import agreement, disagreement, stereo_disparity
from lsn.data.calibration import Calibration
from lsn.errors import InputError

ROTATION_TOLERANCE = 0.3
"""deg: a best correction of at most this rotation (and the translation tolerance) is "ok".
Chosen on 17 frames of ``kitti_raw_train`` with KITTI's calibration: the correction one frame
finds for it is at most 0.25 deg (mostly a roll of -0.1 deg); a yaw or pitch of 0.5 deg added
is found within 0.1 deg."""

TRANSLATION_TOLERANCE = 0.15
"""m: the same for the translation. One frame sees a translation poorly: on the same 17
frames the correction found for KITTI's own calibration reaches 0.12 m (a forward offset of
5 cm moves a 20 m point's disparity by 0.05 px), so only offsets well beyond that are "off"."""

SCORE_MARGIN = 0.005
"""The least gain in J that makes a correction worth reporting as "off"."""

SEARCH = (2.0, 0.2)
"""The largest correction searched: deg about each axis, m along each."""

STEP_GAIN = 2e-4
"""The least gain in J a step of the search must bring to be taken: J is flat to this level in
the directions one frame cannot see (a forward offset of a few cm moves a 20 m point's
disparity by 0.1 px), where smaller gains are noise."""

MIN_DEPTH = 1.0
"""m: points nearer the camera than this are left out (the rig itself, its mounting)."""


@dataclass
class CalibrationCheck:
    """What :func:`check_calibration` found.

    Attributes:
        verdict: "ok" or "off".
        rotation_deg: (3,) the best correction's rotation about the reference camera's x, y, z
            axes, degrees (apply it as ``corrected``).
        translation_m: (3,) its translation in the reference camera's frame, m.
        score, score_corrected: J of the given calibration and of the corrected one.
        disagreement, disagreement_corrected: the share of the points on pixels stereo is
            sure of that are more than 3 px off its disparity, before and after.
        points: the scan's points that land in the left image.
        corrected: the calibration with the correction applied.
    """

    verdict: str
    rotation_deg: tuple[float, float, float]
    translation_m: tuple[float, float, float]
    score: float
    score_corrected: float
    disagreement: float
    disagreement_corrected: float
    points: int
    corrected: Calibration

    def to_json(self) -> dict[str, Any]:
        """The figures as plain JSON values (``corrected`` as its ``T_velo_to_cam``)."""
        out = {k: v for k, v in asdict(self).items() if k != "corrected"}
        out["rotation_deg"] = [round(float(v), 4) for v in self.rotation_deg]
        out["translation_m"] = [round(float(v), 5) for v in self.translation_m]
        out["T_velo_to_cam_corrected"] = self.corrected.T_velo_to_cam.tolist()
        return out

    def __str__(self) -> str:
        r, t = self.rotation_deg, self.translation_m
        return (f"{self.verdict}: best correction rotation ({r[0]:+.2f}, {r[1]:+.2f}, "
                f"{r[2]:+.2f}) deg, translation ({t[0]:+.3f}, {t[1]:+.3f}, {t[2]:+.3f}) m; "
                f"score {self.score:.4f} -> {self.score_corrected:.4f}; points off stereo by "
                f"> 3 px {self.disagreement:.1%} -> {self.disagreement_corrected:.1%} "
                f"({self.points} points in the image)")


def correction(rotation_deg: Any, translation_m: Any) -> np.ndarray:
    """(4, 4) ``dT``: the rotation vector ``rotation_deg`` (deg, about x, y, z) and the
    translation ``translation_m``."""
    import cv2

    out = np.eye(4)
    out[:3, :3] = cv2.Rodrigues(np.radians(np.asarray(rotation_deg, np.float64)).reshape(3, 1))[0]
    out[:3, 3] = np.asarray(translation_m, np.float64)
    return out


class _Frame:
    """What every evaluation of J shares: the scan, its weights, the edge map, stereo."""

    def __init__(self, left: np.ndarray, right: np.ndarray, points: np.ndarray,
                 calibration: Calibration):
        self.calibration = calibration
        self.height, self.width = left.shape[:2]
        self.points = np.column_stack([points[:, :3], np.ones(len(points))])
        self.weights = scan_discontinuities(points)
        grey = left.astype(np.float32).mean(axis=2) if left.ndim == 3 else left
        self.edges = edge_map(grey)
        self.fb = calibration.focal * calibration.baseline
        cols, rows, disparity, _ = self.project(np.eye(4))
        self.in_image = int(cols.size)
        if cols.size == 0:
            raise InputError("points: expected a scan that lands in the left image, got none "
                             "with this calibration")
        top = min(float(np.percentile(disparity, 99.5)) * 1.3 + 16, self.width - 32)
        self.stereo = stereo_disparity(left, right, max(16.0, top))

    def project(self, delta: np.ndarray):
        """``(cols, rows, disparity, index)`` of the points in the left image with ``dT``."""
        c = self.calibration
        rect = np.eye(4)
        rect[:3, :3] = c.R_rect
        h = self.points @ (c.P_left @ rect @ delta @ c.T_velo_to_cam).T
        depth = h[:, 2]
        ahead = depth > MIN_DEPTH
        u = np.round(h[ahead, 0] / depth[ahead]).astype(np.int64)
        v = np.round(h[ahead, 1] / depth[ahead]).astype(np.int64)
        inside = (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)
        index = np.flatnonzero(ahead)[inside]
        return u[inside], v[inside], self.fb / depth[index], index

    def score(self, params: np.ndarray) -> float:
        cols, rows, disparity, index = self.project(correction(params[:3], params[3:]))
        return (agreement(self.stereo, cols, rows, disparity)
                + edge_score(self.edges, cols, rows, self.weights[index]))

    def disagreement(self, params: np.ndarray) -> float:
        cols, rows, disparity, _ = self.project(correction(params[:3], params[3:]))
        return disagreement(self.stereo, cols, rows, disparity)


def check_calibration(left: Any, right: Any, points: Any, calibration: Calibration, *,
                      search: tuple[float, float] = SEARCH) -> CalibrationCheck:
    """How well the scan ``points`` agrees with the pair under ``calibration``, the best
    correction found within ``search`` (deg, m) and the verdict (see the module).

    Args:
        left, right: the rectified pair, uint8 (H, W, 3) or (H, W) (or floats in [0, 1]).
        points: (N, 3|4) the scan in the Lidar's frame, m, in the order the scanner wrote it.
        calibration: the rig's :class:`~lsn.data.calibration.Calibration`.
    """
    from lsn.io import to_uint8

    left, right = (np.asarray(to_uint8(x)) for x in (left, right))
    if left.shape != right.shape or left.ndim not in (2, 3):
        raise InputError(f"right: expected the left image's shape {left.shape}, got "
                         f"{right.shape}")
    points = np.asarray(points, np.float64)
    if points.ndim != 2 or points.shape[1] not in (3, 4) or len(points) == 0:
        raise InputError(f"points: expected a non-empty (N, 3) or (N, 4) scan, got shape "
                         f"{points.shape}")
    frame = _Frame(left, right, points, calibration)
    params = np.zeros(6)
    best = start = frame.score(params)
    steps = np.array([0.5, 0.5, 0.5, 0.05, 0.05, 0.05])
    smallest = np.array([0.03, 0.03, 0.03, 0.003, 0.003, 0.003])
    bound = np.array([search[0]] * 3 + [search[1]] * 3)
    while (steps >= smallest).any():
        improved = False
        for i in np.flatnonzero(steps >= smallest):
            for sign in (1.0, -1.0):
                trial = params.copy()
                trial[i] = np.clip(trial[i] + sign * steps[i], -bound[i], bound[i])
                value = frame.score(trial)
                if value > best + STEP_GAIN:
                    params, best, improved = trial, value, True
                    break
        if not improved:
            steps = steps / 2
    rotation, translation = params[:3], params[3:]
    off = ((np.linalg.norm(rotation) > ROTATION_TOLERANCE
            or np.linalg.norm(translation) > TRANSLATION_TOLERANCE)
           and best - start >= SCORE_MARGIN)
    corrected = replace(calibration, T_velo_to_cam=correction(rotation, translation)
                        @ calibration.T_velo_to_cam)
    return CalibrationCheck("off" if off else "ok", tuple(map(float, rotation)),
                            tuple(map(float, translation)), float(start), float(best),
                            frame.disagreement(np.zeros(6)), frame.disagreement(params),
                            frame.in_image, corrected)
