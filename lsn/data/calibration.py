"""Stereo-Lidar calibration: one :class:`Calibration` from KITTI's three file formats.

Section 3.1 of the paper projects a Lidar point ``S`` into the left image by
``d = P_l T S``: ``T`` takes the point from the Lidar frame into the rectified reference
camera (KITTI: ``R_rect @ T_velo_to_cam``) and ``P_l`` (3 x 4, pixels) projects it. The
same with ``P_r`` gives the right view. The baseline ``B`` and focal length ``f`` of
``D = B f / d`` come from the two projection matrices.

Readers:

- :func:`read_kitti_raw_calibration`: KITTI raw (``calib_cam_to_cam.txt`` +
  ``calib_velo_to_cam.txt``); also the per-frame files of KITTI 2015's
  ``data_scene_flow_calib``, which use the same format.
- :func:`read_kitti_object_calibration`: KITTI object / stereo ``calib/*.txt``
  (``P2``, ``P3``, ``R0_rect``, ``Tr_velo_to_cam``).
- :func:`read_kitti_odometry_calibration`: KITTI odometry ``calib.txt`` (``P0``-``P3``,
  ``Tr``; its ``Tr`` already maps into the rectified camera 0, so ``R_rect`` is identity).
- :func:`read_calibration` detects which of these (or lsn's own format, written by
  :func:`write_calibration`) a file holds.

:func:`pinhole_calibration` builds an ideal rectified pair from a focal length and a baseline
(datasets without calibration files).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Sequence

import numpy as np

from lsn.errors import InputError
from lsn.sides import Side

PathLike = str | os.PathLike

PointFrame = Literal["rectified", "camera", "lidar"]
"""Where :meth:`Calibration.points_to` puts points: the rectified left camera (lsn's outputs),
the unrectified reference camera, the Lidar."""

POINT_FRAMES = ("rectified", "camera", "lidar")

#: The calibration files :func:`read_calibration` reads, for messages.
CALIBRATION_FORMATS = ("P_left/P_right (lsn), P2/P3 with R0_rect (KITTI object), P2/P3 with "
                       "Tr (KITTI odometry) or P_rect_02 (KITTI raw)")



def _matrix(value: object, name: str, shape: tuple[int, int]) -> np.ndarray:
    """``value`` as a float64 array of ``shape``; a 3 x 4 rigid transform becomes 4 x 4."""
    array = np.asarray(value, dtype=np.float64)
    if shape == (4, 4) and array.shape == (3, 4):
        array = np.vstack([array, [0.0, 0.0, 0.0, 1.0]])
    if array.shape != shape:
        raise InputError(f"{name}: expected a {shape[0]} x {shape[1]} matrix, got shape "
                         f"{tuple(array.shape)}")
    if not np.isfinite(array).all():
        raise InputError(f"{name}: expected finite values, got {array.tolist()}")
    return array


@dataclass(frozen=True, eq=False)
class Calibration:
    """A rectified stereo camera and a Lidar mounted with it.

    Attributes:
        P_left: (3, 4) rectified projection matrix of the left camera, pixels (KITTI ``P2``,
            ``P_rect_02``). It maps points of the rectified reference camera frame to pixels.
        P_right: (3, 4) the same for the right camera (KITTI ``P3``, ``P_rect_03``).
        R_rect: (3, 3) rectifying rotation of the reference camera (KITTI ``R0_rect``,
            ``R_rect_00``); identity when ``T_velo_to_cam`` already ends rectified.
        T_velo_to_cam: (4, 4) rigid transform from the Lidar frame to the (unrectified)
            reference camera frame, metres (KITTI ``Tr_velo_to_cam``). Identity for a rig
            whose points are already given in the rectified camera frame.
        image_size: ``(H, W)`` of the rectified images when the file states it, else None.

    Example:
        >>> P = [[700.0, 0, 600, 0], [0, 700.0, 180, 0], [0, 0, 1, 0]]
        >>> Pr = [[700.0, 0, 600, -700.0 * 0.5], [0, 700.0, 180, 0], [0, 0, 1, 0]]
        >>> calib = Calibration(P_left=P, P_right=Pr)
        >>> calib.focal, calib.baseline
        (700.0, 0.5)
    """

    P_left: np.ndarray
    P_right: np.ndarray
    R_rect: np.ndarray = field(default_factory=lambda: np.eye(3))
    T_velo_to_cam: np.ndarray = field(default_factory=lambda: np.eye(4))
    image_size: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "P_left", _matrix(self.P_left, "P_left", (3, 4)))
        set_(self, "P_right", _matrix(self.P_right, "P_right", (3, 4)))
        set_(self, "R_rect", _matrix(self.R_rect, "R_rect", (3, 3)))
        set_(self, "T_velo_to_cam", _matrix(self.T_velo_to_cam, "T_velo_to_cam", (4, 4)))
        if self.image_size is not None:
            set_(self, "image_size", (int(self.image_size[0]), int(self.image_size[1])))
        for name in ("P_left", "P_right"):
            if not getattr(self, name)[0, 0] > 0:
                raise InputError(f"{name}: expected a positive focal length at [0, 0], got "
                                 f"{getattr(self, name)[0, 0]:.6g}")
        if not self.baseline > 0:
            raise InputError(
                f"P_right: expected the right camera to the right of the left one (baseline > 0 "
                f"m), got a baseline of {self.baseline:.6g} m; are P_left and P_right swapped?")

    @property
    def focal(self) -> float:
        """Focal length ``f`` of the left rectified camera, pixels."""
        return float(self.P_left[0, 0])

    @property
    def baseline(self) -> float:
        """Baseline ``B`` between the two cameras, metres: ``(P_l[0,3] - P_r[0,3]) / f``."""
        return float((self.P_left[0, 3] - self.P_right[0, 3]) / self.P_right[0, 0])

    @property
    def doffs(self) -> float:
        """Difference of the principal points ``cx_right - cx_left``, pixels.

        0 for KITTI. Non-zero for Middlebury, whose disparity is ``D = B f / d - doffs``.
        """
        return float(self.P_right[0, 2] - self.P_left[0, 2])

    def projection(self, view: Side = "left") -> np.ndarray:
        """The rectified projection matrix of ``view``, (3, 4)."""
        if view == "left":
            return self.P_left
        if view == "right":
            return self.P_right
        raise InputError(f"view: expected 'left' or 'right', got {view!r}")

    @property
    def velo_to_rect(self) -> np.ndarray:
        """(4, 4) transform from the Lidar frame to the rectified reference camera frame."""
        rect = np.eye(4)
        rect[:3, :3] = self.R_rect
        return rect @ self.T_velo_to_cam

    def lidar_projection(self, view: Side = "left") -> np.ndarray:
        """``P T``, (3, 4): Lidar points (homogeneous, metres) to homogeneous pixels of ``view``.

        Its third output row is the point's depth ``d`` in that camera, metres.
        """
        return self.projection(view) @ self.velo_to_rect


    def points_to(self, points: object, frame: PointFrame) -> np.ndarray:
        """(N, 3) points of the rectified left camera's frame (what lsn's point clouds are
        in: :func:`lsn.pointcloud.disparity_to_camera_points`, metres) in ``frame``:

        - ``"rectified"``: unchanged;
        - ``"camera"``: the unrectified reference camera, the one ``T_velo_to_cam`` ends in
          (a rig's physical left camera; KITTI's camera 0): the left camera's offset in
          ``P_left``'s 4th column added back, then ``R_rect^T``;
        - ``"lidar"``: the Lidar's frame, the inverse of ``T_velo_to_cam`` after that.
        """
        p = np.asarray(points, np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise InputError(f"points: expected (N, 3) metres, got shape {p.shape}")
        if frame == "rectified":
            return p
        if frame not in POINT_FRAMES:
            raise InputError(f"frame: expected one of {', '.join(POINT_FRAMES)}, got {frame!r}")
        offset = np.linalg.solve(self.P_left[:, :3], self.P_left[:, 3])  # left cam in the ref
        camera = (p + offset) @ self.R_rect  # R_rect^T x, row vectors
        if frame == "camera":
            return camera
        inverse = np.linalg.inv(self.T_velo_to_cam)
        return camera @ inverse[:3, :3].T + inverse[:3, 3]


def pinhole_calibration(focal: float, baseline: float, principal_point: tuple[float, float], *,
                        doffs: float = 0.0, image_size: tuple[int, int] | None = None
                        ) -> Calibration:
    """A rectified pair of ideal pinhole cameras, the right one ``baseline`` to the right.

    Args:
        focal: focal length of both cameras, pixels.
        baseline: metres.
        principal_point: ``(cx, cy)`` of the left camera, pixels.
        doffs: ``cx_right - cx_left``, pixels (Middlebury's offset; 0 for KITTI).
        image_size: ``(H, W)`` when known.

    Points are given in the left camera frame (``T_velo_to_cam`` is identity).
    """
    cx, cy = (float(c) for c in principal_point)
    left = np.array([[focal, 0.0, cx, 0.0], [0.0, focal, cy, 0.0], [0.0, 0.0, 1.0, 0.0]])
    right = left.copy()
    right[0, 2] += doffs
    right[0, 3] = -focal * baseline
    return Calibration(P_left=left, P_right=right, image_size=image_size)


# -- parsing --------------------------------------------------------------------------
def parse_calibration_text(path: PathLike) -> dict[str, np.ndarray]:
    """The ``key: numbers`` lines of a KITTI-style calibration file, as float64 vectors.

    Lines whose values are not all numbers (``calib_time: 09-Jan-2012 13:57:47``) are
    skipped; blank lines too.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"calibration file {str(path)!r} does not exist")
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
        bad = data.find(b"\x00")  # valid UTF-8, yet binary
    except UnicodeDecodeError as error:
        text, bad = "", error.start
    if bad >= 0:
        raise InputError(f"calibration file {str(path)!r}: not a text calibration file (byte "
                         f"0x{data[bad]:02x} at offset {bad:,} of its {len(data):,} bytes is "
                         "not text); lsn reads KITTI-style text files of 'key: numbers' lines: "
                         f"{CALIBRATION_FORMATS}")
    values: dict[str, np.ndarray] = {}
    for line in text.splitlines():
        key, sep, rest = line.partition(":")
        if not sep:
            continue
        try:
            values[key.strip()] = np.array([float(v) for v in rest.split()], dtype=np.float64)
        except ValueError:
            continue
    return values


def _take(values: dict[str, np.ndarray], key: str, shape: tuple[int, int], path: PathLike
          ) -> np.ndarray:
    if key not in values:
        raise InputError(f"calibration file {str(path)!r}: expected a line {key!r}, found only "
                         f"{sorted(values)}")
    vector = values[key]
    if vector.size != shape[0] * shape[1]:
        raise InputError(f"calibration file {str(path)!r}: {key!r} expected "
                         f"{shape[0] * shape[1]} numbers ({shape[0]} x {shape[1]}), got "
                         f"{vector.size}")
    return vector.reshape(shape)


def _camera_pair(cameras: Sequence[int]) -> tuple[int, int]:
    left, right = (int(c) for c in cameras)
    if not (0 <= left <= 3 and 0 <= right <= 3 and left != right):
        raise InputError(f"cameras: expected two different KITTI camera ids in 0..3, got "
                         f"{tuple(cameras)}")
    return left, right


def read_kitti_raw_calibration(cam_to_cam: PathLike, velo_to_cam: PathLike | None = None, *,
                               cameras: Sequence[int] = (2, 3)) -> Calibration:
    """A KITTI raw calibration: ``calib_cam_to_cam.txt`` and ``calib_velo_to_cam.txt``.

    Args:
        cam_to_cam: the ``calib_cam_to_cam.txt`` file, or the date folder
            (``.../2011_09_26``) that holds both files.
        velo_to_cam: the ``calib_velo_to_cam.txt`` file; by default the one next to
            ``cam_to_cam``. When neither exists, ``T_velo_to_cam`` is identity.
        cameras: the left and right camera ids: (2, 3) colour, (0, 1) grey.
    """
    left, right = _camera_pair(cameras)
    cam_to_cam = Path(cam_to_cam)
    if cam_to_cam.is_dir():
        cam_to_cam = cam_to_cam / "calib_cam_to_cam.txt"
    cam = parse_calibration_text(cam_to_cam)
    if velo_to_cam is None and (cam_to_cam.parent / "calib_velo_to_cam.txt").is_file():
        velo_to_cam = cam_to_cam.parent / "calib_velo_to_cam.txt"
    T = np.eye(4)
    if velo_to_cam is not None:
        velo = parse_calibration_text(velo_to_cam)
        T[:3, :3] = _take(velo, "R", (3, 3), velo_to_cam)
        T[:3, 3] = _take(velo, "T", (1, 3), velo_to_cam)[0]
    size = cam.get(f"S_rect_{left:02d}")
    return Calibration(
        P_left=_take(cam, f"P_rect_{left:02d}", (3, 4), cam_to_cam),
        P_right=_take(cam, f"P_rect_{right:02d}", (3, 4), cam_to_cam),
        R_rect=_take(cam, "R_rect_00", (3, 3), cam_to_cam),
        T_velo_to_cam=T,
        image_size=(int(size[1]), int(size[0])) if size is not None and size.size == 2 else None,
    )


def read_kitti_object_calibration(path: PathLike, *, cameras: Sequence[int] = (2, 3)
                                  ) -> Calibration:
    """A KITTI object / stereo calibration file (``calib/000000.txt``).

    Uses ``P{left}``, ``P{right}``, ``R0_rect`` and ``Tr_velo_to_cam`` (identity when absent).
    """
    left, right = _camera_pair(cameras)
    values = parse_calibration_text(path)
    return Calibration(
        P_left=_take(values, f"P{left}", (3, 4), path),
        P_right=_take(values, f"P{right}", (3, 4), path),
        R_rect=_take(values, "R0_rect", (3, 3), path) if "R0_rect" in values else np.eye(3),
        T_velo_to_cam=(_take(values, "Tr_velo_to_cam", (3, 4), path)
                       if "Tr_velo_to_cam" in values else np.eye(4)),
    )


def read_kitti_odometry_calibration(path: PathLike, *, cameras: Sequence[int] = (2, 3)
                                    ) -> Calibration:
    """A KITTI odometry ``sequences/NN/calib.txt``: ``P0``-``P3`` and ``Tr``.

    ``Tr`` maps Velodyne points straight into the rectified camera 0, so ``R_rect`` is
    identity.
    """
    left, right = _camera_pair(cameras)
    values = parse_calibration_text(path)
    return Calibration(
        P_left=_take(values, f"P{left}", (3, 4), path),
        P_right=_take(values, f"P{right}", (3, 4), path),
        T_velo_to_cam=_take(values, "Tr", (3, 4), path),
    )


def read_calibration(path: PathLike, *, cameras: Sequence[int] = (2, 3)) -> Calibration:
    """Any supported calibration, its format detected from the keys it holds.

    ``path`` is a KITTI raw date folder or ``calib_cam_to_cam.txt`` (``P_rect_02``), a
    KITTI object file (``P2``, ``R0_rect``), a KITTI odometry file (``P2``, ``Tr``), or
    lsn's own format (``P_left``, ``P_right``, optional ``R_rect``, ``T_velo_to_cam`` and
    ``image_size``), as :func:`write_calibration` writes it.
    """
    path = Path(path)
    if path.is_dir():
        return read_kitti_raw_calibration(path, cameras=cameras)
    values = parse_calibration_text(path)
    if "P_left" in values:
        size = values.get("image_size")
        return Calibration(
            P_left=_take(values, "P_left", (3, 4), path),
            P_right=_take(values, "P_right", (3, 4), path),
            R_rect=_take(values, "R_rect", (3, 3), path) if "R_rect" in values else np.eye(3),
            T_velo_to_cam=(_take(values, "T_velo_to_cam", (4, 4), path)
                           if "T_velo_to_cam" in values else np.eye(4)),
            image_size=(int(size[0]), int(size[1])) if size is not None else None,
        )
    if "P_rect_00" in values or "R_rect_00" in values:
        return read_kitti_raw_calibration(path, cameras=cameras)
    if "Tr" in values:
        return read_kitti_odometry_calibration(path, cameras=cameras)
    if "P2" in values or "P0" in values:
        return read_kitti_object_calibration(path, cameras=cameras)
    raise InputError(f"calibration file {str(path)!r}: unknown format, found keys "
                     f"{sorted(values)}; expected {CALIBRATION_FORMATS}")



def as_calibration(calibration: Any, name: str = "calibration") -> Calibration:
    """``calibration`` as a :class:`Calibration`: one as it is, a path read by
    :func:`read_calibration`; anything else an :class:`~lsn.errors.InputTypeError` naming
    ``name`` (the one rule of :func:`lsn.fuse` and :func:`lsn.check_calibration`)."""
    from lsn.errors import InputTypeError

    if isinstance(calibration, (str, Path)):
        return read_calibration(calibration)
    if not isinstance(calibration, Calibration):
        raise InputTypeError(f"{name}: expected an lsn.data.Calibration or a calibration "
                             f"file, got {type(calibration).__name__}")
    return calibration

def write_calibration(path: PathLike, calibration: Calibration) -> None:
    """Write ``calibration`` in lsn's format (``key: numbers`` lines), atomically.

    :func:`read_calibration` reads it back exactly (numbers are written with 17
    significant digits).
    """
    from lsn.files import atomic_write_bytes

    def line(key: str, array: np.ndarray) -> str:
        return f"{key}: " + " ".join(f"{v:.17g}" for v in np.ravel(array)) + "\n"

    text = (line("P_left", calibration.P_left) + line("P_right", calibration.P_right)
            + line("R_rect", calibration.R_rect)
            + line("T_velo_to_cam", calibration.T_velo_to_cam))
    if calibration.image_size is not None:
        text += line("image_size", np.asarray(calibration.image_size))
    atomic_write_bytes(path, text.encode())
