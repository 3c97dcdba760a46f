"""Your own stereo rig: an unrectified camera pair in OpenCV's model, rectified for lsn.

lsn's network, matcher and metrics need a rectified pair (epipolar lines on image rows) and a
:class:`~lsn.data.calibration.Calibration` of it. A rig calibrated with OpenCV
(``cv2.stereoCalibrate`` or ``cv2.fisheye.stereoCalibrate``), Kalibr or ROS gives instead
each camera's intrinsics ``K`` and distortion ``D`` in one of OpenCV's two models (``model``:
``"pinhole"``, the radial-tangential model of ``cv2``, 4, 5, 8, 12 or 14 coefficients, ROS's
``plumb_bob`` / ``rational_polynomial``, Kalibr's ``radtan``; or ``"fisheye"``, the
equidistant model of ``cv2.fisheye``, 4 coefficients k1..k4, ROS's and Kalibr's
``equidistant``), the rotation ``R`` and translation ``T`` (metres) that take a point from the
left camera's frame to the right one's, ``x_r = R x_l + T``, and the Lidar's extrinsic.
:class:`Rig` holds those and rectifies them once (Bouguet's method, ``cv2.stereoRectify`` or
``cv2.fisheye.stereoRectify`` with ``CALIB_ZERO_DISPARITY``): ``R1``, ``R2`` rotate each
camera into the common rectified frame, ``P1``, ``P2`` project from it; :meth:`Rig.rectify`
undistorts and rectifies a pair (the model's ``initUndistortRectifyMap``, ``cv2.remap``);
:attr:`Rig.calibration` is the rectified
:class:`~lsn.data.calibration.Calibration` that :func:`lsn.fuse` (``calibration=``) and
``lsn infer`` take, whose ``R_rect`` is ``R1`` and whose ``T_velo_to_cam`` is the Lidar's
extrinsic to the physical left camera, so a scan lands in the rectified images. Points in
the rectified left frame go back to the physical left camera by ``R1^T`` and to the Lidar by
the inverse extrinsic (``rig.calibration.points_to``).

Sizes are ``(H, W)``, pixels; lengths in metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from lsn.data.calibration import Calibration, _matrix
from lsn.errors import InputError

#: The distortion models of :class:`Rig` (its ``model``): OpenCV's, with the coefficient counts
#: each takes and how they are written.
MODELS = {"pinhole": ((4, 5, 8, 12, 14), "4, 5, 8, 12 or 14", "k1 k2 p1 p2 [k3 ...]"),
          "fisheye": ((4,), "4", "cv2.fisheye's k1 k2 k3 k4")}

#: The baselines a rig may have, m: outside, ``T`` is probably in another unit.
BASELINE_RANGE = (0.01, 5.0)


def _distortion(value: object, name: str, model: str) -> np.ndarray:
    counts, text, order = MODELS[model]
    d = np.asarray(value if value is not None else np.zeros(counts[0]), np.float64).ravel()
    if d.size not in counts or not np.isfinite(d).all():
        raise InputError(f"{name}: expected {text} finite distortion coefficients of the "
                         f"{model} model ({order}), got {d.size}: {d.tolist()}")
    return d


def _baseline_units(baseline: float) -> str:
    """What unit a baseline ``|T|`` outside :data:`BASELINE_RANGE` probably is in, for the
    message."""
    low, high = BASELINE_RANGE
    guesses = [f"looks like {unit}: {baseline * scale:.4g} m"
               for unit, scale in (("millimetres", 1e-3), ("centimetres", 1e-2))
               if low <= baseline * scale <= high][:1]
    if high < baseline <= 100:
        guesses.append("or chessboard squares? cv2.stereoCalibrate gives T in the unit of its "
                       "object points: give them in metres (square size in m)")
    return "; ".join(guesses) or "T must be in metres"


def _size(value: object, name: str) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected (H, W) in pixels, got {value!r}") from None
    if h <= 0 or w <= 0:
        raise InputError(f"{name}: expected a positive (H, W), got {(h, w)}")
    return h, w


@dataclass(frozen=True, eq=False)
class Rig:
    """An unrectified stereo pair with its Lidar (see the module); build it with
    :meth:`from_opencv` or :func:`lsn.rig.read_rig`.

    Attributes:
        K_left, K_right: (3, 3) intrinsics, px.
        D_left, D_right: OpenCV distortion coefficients of ``model``.
        R: (3, 3), T: (3,) m: ``x_right = R x_left + T``; the baseline ``|T|`` must be 1 cm to
            5 m (a ``T`` in millimetres or chessboard squares is refused).
        size: ``(H, W)`` of the raw images.
        T_lidar_to_left: (4, 4) Lidar frame -> physical left camera, m; None: no Lidar.
        alpha: ``cv2.stereoRectify``'s free scaling: 0 keeps only valid pixels (no black
            border: what matching wants), 1 keeps every source pixel.
        rectified_size: ``(H, W)`` of the rectified images (default ``size``).
        rectified_camera: ``(f, cx, cy)`` px of the rectified pair, or None: OpenCV's choice
            for ``alpha``. Given, the rectified images are those of that camera (e.g.
            KITTI's 721.5377, 609.5593, 172.854).
        rectification: ``(R1, R2)``, the rotations of a rectification made elsewhere (ROS's
            ``rectification_matrix``; KITTI's ``R_rect_00 R_0i^T``), or None: Bouguet's.
            Given, ``rectified_camera`` is needed too.
        model: ``"pinhole"`` (``cv2``'s radial-tangential distortion) or ``"fisheye"``
            (``cv2.fisheye``'s equidistant model; ``alpha`` is then its ``balance``).
    """

    K_left: np.ndarray
    D_left: np.ndarray
    K_right: np.ndarray
    D_right: np.ndarray
    R: np.ndarray
    T: np.ndarray
    size: tuple[int, int]
    T_lidar_to_left: np.ndarray | None = None
    alpha: float = 0.0
    rectified_size: tuple[int, int] | None = None
    rectified_camera: tuple[float, float, float] | None = None
    rectification: tuple[np.ndarray, np.ndarray] | None = None
    model: Literal["pinhole", "fisheye"] = "pinhole"
    R1: np.ndarray = field(init=False, repr=False)
    R2: np.ndarray = field(init=False, repr=False)
    P1: np.ndarray = field(init=False, repr=False)
    P2: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        import cv2

        set_ = object.__setattr__
        if self.model not in MODELS:
            raise InputError(f"model: expected one of {', '.join(MODELS)} (OpenCV's distortion "
                             f"models), got {self.model!r}")
        for side in ("left", "right"):
            K = _matrix(getattr(self, f"K_{side}"), f"K_{side} (K{1 if side == 'left' else 2})",
                        (3, 3))
            if not (K[0, 0] > 0 and K[1, 1] > 0):
                raise InputError(f"K_{side}: expected positive focal lengths fx, fy, got "
                                 f"{K[0, 0]:.6g}, {K[1, 1]:.6g}")
            set_(self, f"K_{side}", K)
            set_(self, f"D_{side}", _distortion(getattr(self, f"D_{side}"),
                                                f"D_{side} (D{1 if side == 'left' else 2})",
                                                self.model))
        R = _matrix(self.R, "R", (3, 3))
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
            raise InputError(f"R: expected a rotation (orthonormal, det +1), got {R.tolist()}")
        T = np.asarray(self.T, np.float64).ravel()
        if T.shape != (3,) or not np.isfinite(T).all():
            raise InputError(f"T: expected 3 finite numbers (m), got {np.ravel(self.T).tolist()}")
        baseline = float(np.linalg.norm(T))
        if not BASELINE_RANGE[0] <= baseline <= BASELINE_RANGE[1]:
            raise InputError(f"T: expected a baseline |T| of {BASELINE_RANGE[0]:g} to "
                             f"{BASELINE_RANGE[1]:g} m, got {baseline:.6g} "
                             f"({_baseline_units(baseline)}), T = {T.tolist()}")
        if not T[0] < 0:
            raise InputError(f"T: expected the right camera to the right of the left one (T "
                             f"takes a left-camera point to the right camera: T[0] = -baseline "
                             f"< 0), got T = {T.tolist()}; are left and right swapped?")
        set_(self, "R", R)
        set_(self, "T", T)
        set_(self, "size", _size(self.size, "size"))
        set_(self, "rectified_size", self.size if self.rectified_size is None
             else _size(self.rectified_size, "rectified_size"))
        if self.T_lidar_to_left is not None:
            set_(self, "T_lidar_to_left", _matrix(self.T_lidar_to_left, "T_lidar_to_left",
                                                  (4, 4)))
        (h, w), (rh, rw) = self.size, self.rectified_size
        cameras = (self.K_left, self.D_left, self.K_right, self.D_right, (w, h), R,
                   T.reshape(3, 1))
        if self.model == "fisheye":
            R1, R2, P1, P2, _ = cv2.fisheye.stereoRectify(
                *cameras, cv2.fisheye.CALIB_ZERO_DISPARITY, newImageSize=(rw, rh),
                balance=float(self.alpha))
        else:
            R1, R2, P1, P2, *_ = cv2.stereoRectify(
                *cameras, flags=cv2.CALIB_ZERO_DISPARITY, alpha=float(self.alpha),
                newImageSize=(rw, rh))
        if self.rectification is not None:
            if self.rectified_camera is None:
                raise InputError("rectified_camera: expected (f, cx, cy) px with a given "
                                 "rectification, got None")
            R1, R2 = (_matrix(r, n, (3, 3)) for r, n in zip(self.rectification, ("R1", "R2")))
            if not np.allclose(R2.T @ R1, R, atol=1e-4):
                raise InputError("rectification: expected R1, R2 with R2^T R1 = R (the same "
                                 "rig), got another relative rotation")
            centre = R1 @ (-R.T @ T)  # the right camera's centre, rectified left frame
            if np.abs(centre[1:]).max() > 0.02 * np.linalg.norm(T) or centre[0] <= 0:
                raise InputError(f"rectification: expected R1 to put the right camera on the "
                                 f"rectified x axis, got it at {centre.round(4).tolist()} m")
        if self.rectified_camera is not None:
            f, cx, cy = (float(v) for v in self.rectified_camera)
            P1 = np.array([[f, 0, cx, 0], [0, f, cy, 0], [0, 0, 1, 0]], np.float64)
            P2 = P1.copy()
            P2[0, 3] = -f * baseline
        for name, value in (("R1", R1), ("R2", R2), ("P1", P1), ("P2", P2)):
            set_(self, name, np.asarray(value, np.float64))

    @classmethod
    def from_opencv(cls, K1: object, D1: object, K2: object, D2: object, R: object, T: object,
                    size: tuple[int, int], T_lidar_to_left: object = None, **options: object
                    ) -> "Rig":
        """A rig from ``cv2.stereoCalibrate``'s outputs (``size`` as (H, W); ``options``:
        ``alpha``, ``rectified_size``, ``rectified_camera``, ``rectification``; ``model=
        "fisheye"`` for ``cv2.fisheye.stereoCalibrate``'s)."""
        return cls(K1, D1, K2, D2, R, T, size, T_lidar_to_left, **options)  # type: ignore[arg-type]

    @property
    def baseline(self) -> float:
        """The distance between the two optical centres, m."""
        return float(np.linalg.norm(self.T))

    @property
    def calibration(self) -> Calibration:
        """The rectified :class:`~lsn.data.calibration.Calibration` (see the module): a scan
        goes Lidar -> physical left camera (``T_lidar_to_left``) -> rectified (``R1``)."""
        return Calibration(P_left=self.P1, P_right=self.P2, R_rect=self.R1,
                           T_velo_to_cam=(np.eye(4) if self.T_lidar_to_left is None
                                          else self.T_lidar_to_left),
                           image_size=self.rectified_size)

    def maps(self, side: Literal["left", "right"]) -> tuple[np.ndarray, np.ndarray]:
        """``initUndistortRectifyMap``'s (map_x, map_y) of the model (``cv2`` or
        ``cv2.fisheye``) for one camera, each ``rectified_size`` float32 px: for each rectified
        pixel, where to read the raw image."""
        import cv2

        K, D, R, P = ((self.K_left, self.D_left, self.R1, self.P1) if side == "left" else
                      (self.K_right, self.D_right, self.R2, self.P2))
        h, w = self.rectified_size
        opencv = cv2.fisheye if self.model == "fisheye" else cv2
        return opencv.initUndistortRectifyMap(K, D, R, P, (w, h), cv2.CV_32FC1)

    def rectify(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The rectified pair, each ``rectified_size`` (bilinear, black outside the raw
        image), of the raw images (``size``, uint8 or float, grey or colour)."""
        import cv2

        out = []
        for side, image in (("left", left), ("right", right)):
            image = np.asarray(image)
            if image.shape[:2] != self.size:
                raise InputError(f"{side}: expected a raw image of the rig's size {self.size} "
                                 f"(H, W), got {image.shape[:2]}")
            out.append(cv2.remap(image, *self.maps(side), cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_CONSTANT))
        return out[0], out[1]
