"""Disparity maps as 3D points in the rectified left camera, and PLY files of them.

The frame is the rectified left camera's own: x right, y down, z forward (along the optical
axis), metres, origin at its optical centre. A pixel ``(u, v)`` (column, row; pixel centres
at whole numbers, ``(0, 0)`` the centre of the top-left pixel) with disparity ``D > 0`` px is
the point

    Z = f B / (D + doffs),   X = (u - cx) Z / f,   Y = (v - cy) Z / f

with ``f`` the focal length (px, the same along both axes, as in a rectified pair), ``B``
the baseline (m), ``(cx, cy)`` the principal point (px) and ``doffs = cx_right - cx_left``
(px; 0 for KITTI, Middlebury's offset otherwise). With a calibration
(:class:`lsn.data.Calibration`) ``f, cx, cy`` are ``P_left[0, 0], P_left[0, 2],
P_left[1, 2]``. KITTI's ``P2`` also has a 4th column, the left camera's offset from the
reference camera 0 (``f tx``, ...): it places camera 2 in camera 0's frame, and the left
camera's own frame used here ignores it (take ``Calibration.velo_to_rect`` and ``P_left``'s
4th column to go on to camera 0 or the Lidar, as :func:`lsn.data.geometry.disparity_to_points`
does).

- :func:`disparity_to_camera_points`: a disparity map to ``(N, 3)`` points, those farther than
  ``max_depth`` (default :data:`lsn.metrics.MAX_DEPTH`, 80 m, as ``lsn infer --max-depth``)
  left out;
- :func:`camera_points_to_disparity`: the inverse, points to a z-buffered disparity map;
- :func:`write_ply` / :func:`read_ply`: binary little-endian PLY files of coloured points
  with an optional per-point confidence (what ``lsn infer --pointcloud`` writes), readable
  by MeshLab, CloudCompare, Open3D. One PLY parser, ``plyfile`` (``pip install 'lsn[ply]'``),
  reads these and the scans of :mod:`lsn.lidar_files`; the writer is lsn's own (a fixed
  header and one array's bytes), so that ``lsn infer --pointcloud`` needs no extra.

Example:
    >>> import numpy as np
    >>> d = np.array([[0.0, 10.0]])
    >>> disparity_to_camera_points(d, focal=100.0, baseline=0.5, cx=0.0, cy=0.0).tolist()
    [[0.05, 0.0, 5.0]]
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lsn.errors import InputError, InputTypeError
from lsn.files import atomic_write_bytes
from lsn.io import as_map
from lsn.metrics import MAX_DEPTH

__all__ = ["camera_points_to_disparity", "disparity_to_camera_points", "read_ply", "write_ply"]

PathLike = str | os.PathLike

_VERTEX = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                    ("red", "u1"), ("green", "u1"), ("blue", "u1")])
_VERTEX_CONFIDENCE = np.dtype(_VERTEX.descr + [("confidence", "<f4")])


# -- checks -------------------------------------------------------------------------------------
def _array(x: Any, name: str) -> np.ndarray:
    """A NumPy array of ``x`` (tensors are moved to the CPU), refusing what is no array."""
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    if isinstance(x, (str, bytes)) or x is None:
        raise InputTypeError(f"{name}: expected an array, got {type(x).__name__}")
    try:
        return np.asarray(x)
    except (TypeError, ValueError) as error:
        raise InputTypeError(f"{name}: expected an array, got {type(x).__name__} "
                             f"({error})") from None


def _points(x: Any) -> np.ndarray:
    """``points`` as an ``(N, 3)`` array of numbers (X, Y, Z metres; not checked finite)."""
    p = _array(x, "points")
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"points: expected shape (N, 3) (X, Y, Z metres), got "
                         f"{tuple(p.shape)}")
    if p.dtype == np.bool_ or not (np.issubdtype(p.dtype, np.floating)
                                   or np.issubdtype(p.dtype, np.integer)):
        raise InputTypeError(f"points: expected numbers, got {p.dtype}")
    return p


def _number(value: Any, name: str, positive: bool = False) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InputTypeError(f"{name}: expected a number, got {value!r}") from None
    if not np.isfinite(number) or (positive and not number > 0):
        raise InputError(f"{name}: expected a {'positive' if positive else 'finite'} number, "
                         f"got {value!r}")
    return number


def _camera(focal: Any, baseline: Any, cx: Any, cy: Any, doffs: Any
            ) -> tuple[float, float, float, float, float]:
    return (_number(focal, "focal", True), _number(baseline, "baseline", True),
            _number(cx, "cx"), _number(cy, "cy"), _number(doffs, "doffs"))


# -- geometry -----------------------------------------------------------------------------------
def disparity_to_camera_points(disparity: Any, focal: float, baseline: float, cx: float,
                               cy: float, doffs: float = 0.0, mask: Any = None, *,
                               max_depth: float | None = MAX_DEPTH, return_mask: bool = False
                               ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Back-project a disparity map into the rectified left camera's frame (see the module).

    Args:
        disparity: ``(H, W)`` (or ``(1, H, W)``, ``(1, 1, H, W)``) left-view disparity, px,
            NumPy or torch; 0 (or less) = no value.
        focal: focal length ``f``, px. baseline: ``B``, m.
        cx, cy: principal point of the left camera, px.
        doffs: ``cx_right - cx_left``, px (0 for KITTI).
        mask: optional ``(H, W)`` bool, True where a point is wanted.
        max_depth: the farthest ``Z`` kept, m (default :data:`lsn.metrics.MAX_DEPTH`, 80 m,
            KITTI's range and ``lsn infer --max-depth``'s default: a disparity of a fraction
            of a pixel, the sky's, is hundreds of metres away); None keeps every depth.
        return_mask: also return the ``(H, W)`` bool selection of the pixels the points are of.

    Returns:
        ``(N, 3)`` float64 ``X, Y, Z`` in metres, one per pixel where ``mask`` holds (all
        pixels without one), ``D > 0``, ``D + doffs > 0`` and ``Z <= max_depth``, in
        row-major pixel order: so ``image[keep]`` (``keep`` that (H, W) selection, the second
        value with ``return_mask``) gives their colours.

    Raises:
        InputError / InputTypeError naming the argument: a map of another layout, a
        non-positive focal, baseline or max_depth, a mask of another shape.
    """
    d = as_map(disparity, "disparity")
    focal, baseline, cx, cy, doffs = _camera(focal, baseline, cx, cy, doffs)
    keep = np.isfinite(d) & (d > 0) & (d + doffs > 0)
    if mask is not None:
        m = _array(mask, "mask")
        if m.shape != d.shape:
            raise InputError(f"mask: expected the disparity's shape {d.shape}, got "
                             f"{tuple(m.shape)}")
        if m.dtype != np.bool_:
            raise InputTypeError(f"mask: expected bool, got {m.dtype}")
        keep &= m
    if max_depth is not None:
        limit = _number(max_depth, "max_depth", True)
        with np.errstate(divide="ignore", invalid="ignore"):  # where D + doffs <= 0: dropped
            keep &= focal * baseline / (d + doffs) <= limit
    row, col = np.nonzero(keep)
    z = focal * baseline / (d[row, col] + doffs)
    x = (col - cx) * z / focal
    y = (row - cy) * z / focal
    points = np.stack([x, y, z], axis=1)
    return (points, keep) if return_mask else points


def camera_points_to_disparity(points: Any, focal: float, baseline: float, cx: float,
                               cy: float, size: tuple[int, int], doffs: float = 0.0
                               ) -> np.ndarray:
    """Project points of the rectified left camera's frame into its disparity map: the
    inverse of :func:`disparity_to_camera_points`.

    A point ``(X, Y, Z)`` with ``Z > 0`` lands on the pixel nearest to
    ``(u, v) = (f X / Z + cx, f Y / Z + cy)`` with disparity ``D = f B / Z - doffs``; where
    several land on one pixel the nearest (smallest ``Z``) wins. Points behind the camera,
    outside the image or with ``D <= 0`` are dropped.

    Args:
        points: ``(N, 3)`` X, Y, Z metres (NumPy or torch; more columns are refused).
        focal, baseline, cx, cy, doffs: as for :func:`disparity_to_camera_points`.
        size: ``(H, W)`` of the map, px.

    Returns:
        ``(H, W)`` float64 disparity, px, 0 where no point landed.
    """
    p = _points(points)
    focal, baseline, cx, cy, doffs = _camera(focal, baseline, cx, cy, doffs)
    try:
        height, width = (int(s) for s in size)
    except (TypeError, ValueError):
        raise InputError(f"size: expected (H, W), got {size!r}") from None
    if height < 1 or width < 1:
        raise InputError(f"size: expected positive (H, W), got {size!r}")
    from lsn.data.geometry import zbuffer

    p = torch.from_numpy(p.astype(np.float64))
    x, y, z = p.unbind(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = torch.stack([focal * x / z + cx, focal * y / z + cy], 1)
    # the z-buffer keeps the nearest point of each pixel; a point with D <= 0 is dropped
    depth = torch.where(torch.isfinite(p).all(1) & (focal * baseline / z - doffs > 0), z, 0.0)
    nearest = zbuffer(uv, depth, height, width).numpy()
    with np.errstate(divide="ignore"):
        return np.where(nearest > 0, focal * baseline / nearest - doffs, 0.0)


# -- PLY ----------------------------------------------------------------------------------------
FRAME_COMMENTS = {
    "rectified": "rectified left camera frame, x right, y down, z forward, metres",
    "camera": "unrectified reference camera frame (the rig's left camera), metres",
    "lidar": "Lidar frame, metres",
}
"""The PLY's comment line for each frame of :meth:`lsn.data.calibration.Calibration.points_to`."""


def write_ply(path: PathLike, points: Any, colors: Any, confidence: Any = None, *,
              frame: str = "rectified") -> None:
    """Write coloured points as a binary little-endian PLY file, atomically.

    The file holds one ``vertex`` element with the properties ``float x, y, z`` and
    ``uchar red, green, blue``, then ``float confidence`` when it is given, packed in that
    order (19 or 15 bytes a point)::

        ply
        format binary_little_endian 1.0
        comment lsn: rectified left camera frame, x right, y down, z forward, metres
        element vertex N
        property float x
        ...
        end_header

    Args:
        path: the file to write (its folder is created).
        points: ``(N, 3)`` X, Y, Z metres, finite (stored as float32).
        colors: ``(N, 3)`` RGB, uint8 (or integers in 0..255, or floats in [0, 1], rounded).
        confidence: optional ``(N,)`` per-point confidence in [0, 1] (stored as float32).
        frame: the points' frame, named in the header's comment (:data:`FRAME_COMMENTS`).

    Raises:
        InputError / InputTypeError naming the argument: wrong shapes, lengths that differ,
        non-finite points, colours out of range.
    """
    p = _points(points)
    if not np.isfinite(p).all():
        raise InputError(f"points: expected finite coordinates, got "
                         f"{int((~np.isfinite(p)).any(axis=1).sum())} points with nan or inf")
    count = p.shape[0]
    c = _array(colors, "colors")
    if c.shape != (count, 3):
        raise InputError(f"colors: expected shape ({count}, 3) (RGB of each point), got "
                         f"{tuple(c.shape)}")
    if c.dtype != np.uint8:
        if np.issubdtype(c.dtype, np.integer) and c.dtype != np.bool_:
            if c.size and (c.min() < 0 or c.max() > 255):
                raise InputError(f"colors: expected integers in 0..255, got "
                                 f"[{c.min()}, {c.max()}]")
            c = c.astype(np.uint8)
        elif np.issubdtype(c.dtype, np.floating):
            if c.size and not (np.isfinite(c).all() and c.min() >= 0 and c.max() <= 1):
                raise InputError("colors: expected uint8, or floats in [0, 1], got values "
                                 "outside [0, 1] (or nan)")
            c = np.round(c.astype(np.float64) * 255).astype(np.uint8)
        else:
            raise InputTypeError(f"colors: expected uint8, got {c.dtype}")
    dtype = _VERTEX
    if confidence is not None:
        conf = _array(confidence, "confidence")
        if conf.shape != (count,):
            raise InputError(f"confidence: expected shape ({count},) (one value a point), "
                             f"got {tuple(conf.shape)}")
        if conf.dtype == np.bool_ or not (np.issubdtype(conf.dtype, np.floating)
                                          or np.issubdtype(conf.dtype, np.integer)):
            raise InputTypeError(f"confidence: expected numbers, got {conf.dtype}")
        dtype = _VERTEX_CONFIDENCE
    rows = np.empty(count, dtype)
    for i, axis in enumerate("xyz"):
        rows[axis] = p[:, i]
    for i, channel in enumerate(("red", "green", "blue")):
        rows[channel] = c[:, i]
    if confidence is not None:
        rows["confidence"] = conf
    header = ["ply", "format binary_little_endian 1.0",
              f"comment lsn: {FRAME_COMMENTS[frame]}",
              f"element vertex {count}"]
    header += [f"property {'float' if dtype[name].kind == 'f' else 'uchar'} {name}"
               for name in dtype.names]
    header.append("end_header")
    atomic_write_bytes(path, ("\n".join(header) + "\n").encode("ascii") + rows.tobytes())


def read_ply(path: PathLike) -> dict[str, np.ndarray]:
    """Read a PLY point cloud, such as :func:`write_ply` writes, through plyfile (ASCII or
    binary of either byte order; ``pip install 'lsn[ply]'``).

    The ``vertex`` element must have scalar properties ``x, y, z`` (float or double, one
    type) and ``red, green, blue`` (uchar); an optional ``confidence`` (float or double) is
    read too, other properties and elements (faces) are ignored.

    Returns:
        ``{"points": (N, 3), "colors": (N, 3) uint8}`` plus ``"confidence": (N,)`` when the
        file has it: the arguments of :func:`write_ply` (``write_ply(p, **read_ply(q))``
        copies a file). Values keep their stored types, in the machine's byte order
        (float32 for what :func:`write_ply` writes).

    Raises:
        FileNotFoundError: no such file.
        InputError naming the file: plyfile cannot read it (not PLY, a damaged or truncated
            file), no vertex element, a missing property or one of another type; or plyfile
            is not installed.
    """
    from lsn.lidar_files.ply import read_vertices

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"file {str(path)!r} does not exist")
    rows = read_vertices(path)
    where = f"{str(path)!r}"
    names = list(rows.dtype.names or ())
    expected = {"x": "f", "y": "f", "z": "f", "red": "u1", "green": "u1", "blue": "u1"}
    missing = [n for n in expected if n not in names]
    if missing:
        raise InputError(f"{where}: the vertex element lacks the properties {missing} (has "
                         f"{names}); expected x, y, z and red, green, blue")
    for name, want in expected.items():
        have = rows.dtype[name]
        if (want == "f" and have.kind != "f") or (want == "u1" and have != np.uint8):
            raise InputError(f"{where}: vertex property {name!r} is {have}; expected "
                             f"{'float or double' if want == 'f' else 'uchar'}")
    if len({rows.dtype[a] for a in "xyz"}) != 1:
        raise InputError(f"{where}: vertex properties x, y, z have different types")
    if "confidence" in names and rows.dtype["confidence"].kind != "f":
        raise InputError(f"{where}: vertex property 'confidence' is "
                         f"{rows.dtype['confidence']}; expected float or double")
    out = {"points": np.stack([rows[a] for a in "xyz"], axis=1),
           "colors": np.stack([rows[c] for c in ("red", "green", "blue")], axis=1)}
    if "confidence" in names:
        out["confidence"] = rows["confidence"].copy()
    return out
