"""Lidar geometry: projection into the rectified views, depth and disparity, warping, scan lines.

Section 3.1 of the paper: a Lidar point ``S`` lands in the left image at ``d = P_l T S``
(homogeneous pixels whose third coordinate is the depth ``d``, metres) and its disparity is
``D = B f / d`` (pixels). When several points fall on one pixel the nearest wins (a
z-buffer: :func:`splat`, which draws every sparse map of lsn); points behind the camera or
outside the image are dropped, and so are returns nearer than :data:`MIN_DEPTH` (with a
warning); then the points a nearer one beside them hides from the camera, seen through a
foreground object from the Lidar's offset position, are removed
(:mod:`lsn.data.visibility`; ``remove_hidden=False`` keeps them). The same with ``P_r`` gives the right-view Lidar map
``D_r^s``; when only a left map exists, :func:`forward_warp_disparity` moves it to the right
view, again with a z-buffer.

:func:`reduce_lines` thins a scan to fewer beams and fewer points per beam, the input
sparsity study of the paper's Fig. 6.

Maps are ``(H, W)`` (or ``(1, H, W)`` where noted); points are ``(N, 3)`` or ``(N, 4)``
(x, y, z metres in the Lidar frame, optional reflectance). Pixel ``(u, v)`` is column ``u``,
row ``v``, with pixel centres at integer coordinates. Every public function that takes
points or maps takes NumPy arrays as well as tensors and then returns NumPy arrays.
:func:`project_to_depth` and :func:`zbuffer` are the bare z-buffer (no point removed).
"""

from __future__ import annotations

import functools
import inspect
from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np
import torch
from torch import Tensor

from lsn.checks import check_floating, check_tensor
from lsn.data.calibration import Calibration
from lsn.data.kitti_constants import HDL64_BEAM_ELEVATIONS, KITTI_LINES, KITTI_SEAM_AZIMUTH
from lsn.data.visibility import (HIDDEN_DEPTH_RATIO, HIDDEN_MIN_STRIP, remove_hidden_points,
                                 scan_radius)
from lsn.errors import InputError, InputTypeError, warn_input
from lsn.sides import Side


#: Default minimum depth of a Lidar return, metres: nearer ones are dropped with a warning.
MIN_DEPTH = 0.5


def _accepts_numpy(*names: str):
    """Let a function take NumPy arrays for the arguments ``names`` (as tensors, zero-copy)
    and, when any was given as NumPy, return NumPy arrays in place of the tensors it returns
    (a tensor, a tuple of them, or a :class:`LidarProjection`)."""
    def wrap(function):
        signature = inspect.signature(function)

        @functools.wraps(function)
        def wrapper(*args, **kwargs):
            bound = signature.bind_partial(*args, **kwargs)
            given = False
            for name in names:
                if isinstance(bound.arguments.get(name), np.ndarray):
                    bound.arguments[name] = torch.from_numpy(np.ascontiguousarray(
                        bound.arguments[name]))
                    given = True
            out = function(*bound.args, **bound.kwargs)
            return _to_numpy(out) if given else out
        return wrapper
    return wrap


def _to_numpy(out):
    if isinstance(out, Tensor):
        return out.detach().cpu().numpy()
    if isinstance(out, tuple):
        return tuple(_to_numpy(o) for o in out)
    if isinstance(out, LidarProjection):
        return LidarProjection(**{**out.__dict__, "disparity": _to_numpy(out.disparity)})
    return out


def _check_points(points: object, name: str = "points") -> Tensor:
    if not isinstance(points, Tensor):
        raise InputTypeError(f"{name}: expected a torch.Tensor or a NumPy array, got "
                             f"{type(points).__name__}")
    if points.dim() != 2 or points.shape[1] not in (3, 4):
        raise InputError(f"{name}: expected shape (N, 3) or (N, 4) (x, y, z[, reflectance]), "
                         f"got {tuple(points.shape)}")
    return check_floating(points, name)


def check_size(size: tuple[int, int]) -> tuple[int, int]:
    """``size`` as ``(H, W)`` ints; a ValueError naming ``size`` unless both are positive."""
    height, width = (int(s) for s in size)
    if height < 1 or width < 1:
        raise InputError(f"size: expected a positive (H, W), got {tuple(size)}")
    return height, width


def _check_image_size(height: int, width: int) -> None:
    if int(height) < 1 or int(width) < 1:
        raise InputError(f"height, width: expected positive image sizes, got {height} x {width}")


# -- depth <-> disparity -------------------------------------------------------------------
@_accepts_numpy("depth")
def depth_to_disparity(depth: Tensor, focal: float, baseline: float, doffs: float = 0.0
                       ) -> Tensor:
    """Disparity ``D = B f / d - doffs`` (pixels) from depth ``d`` (metres); 0 where ``d <= 0``.

    Args:
        depth: any shape, metres, 0 = unknown.
        focal: ``f``, pixels. baseline: ``B``, metres.
        doffs: principal-point offset ``cx_right - cx_left`` (0 for KITTI; Middlebury's).

    A depth so large that ``B f / d <= doffs`` has no positive disparity and maps to 0.
    """
    depth = check_floating(check_tensor(depth, "depth"), "depth")
    _check_camera(focal, baseline)
    valid = depth > 0
    disparity = baseline * focal / torch.where(valid, depth, torch.ones_like(depth)) - doffs
    return torch.where(valid & (disparity > 0), disparity, torch.zeros_like(depth))


@_accepts_numpy("disparity")
def disparity_to_depth(disparity: Tensor, focal: float, baseline: float, doffs: float = 0.0
                       ) -> Tensor:
    """Depth ``d = B f / (D + doffs)`` (metres) from disparity ``D`` (px); 0 where ``D <= 0``."""
    disparity = check_floating(check_tensor(disparity, "disparity"), "disparity")
    _check_camera(focal, baseline)
    valid = disparity > 0
    shifted = torch.where(valid, disparity + doffs, torch.ones_like(disparity))
    return torch.where(valid & (shifted > 0), baseline * focal / shifted,
                       torch.zeros_like(disparity))


def depth_sigma(disparity: Tensor, disparity_sigma: Tensor, focal: float, baseline: float,
                doffs: float = 0.0) -> Tensor:
    """The depth's standard deviation, m, from the disparity's, px, to first order:
    ``sigma_Z = Z^2 sigma_d / (f B)`` with ``Z = f B / (D + doffs)``; 0 where ``D <= 0``.

    Example:
        >>> depth_sigma(torch.tensor([10.0]), torch.tensor([1.0]), 100.0, 0.5)  # Z = 5 m
        tensor([0.5000])
    """
    depth = disparity_to_depth(disparity, focal, baseline, doffs)
    sigma = check_floating(check_tensor(disparity_sigma, "disparity_sigma"), "disparity_sigma")
    if sigma.shape != depth.shape:
        raise InputError(f"disparity_sigma: expected the disparity's shape {tuple(depth.shape)}"
                         f", got {tuple(sigma.shape)}")
    return depth * depth * sigma / (focal * baseline)


def _check_camera(focal: float, baseline: float) -> None:
    if not (float(focal) > 0 and float(baseline) > 0):
        raise InputError(f"focal, baseline: expected positive numbers (px, m), got "
                         f"{focal}, {baseline}")


# -- z-buffer ----------------------------------------------------------------------------------
def _splat_inside(values: Tensor, rows: Tensor, cols: Tensor, size: tuple[int, int],
                  keep: str) -> tuple[Tensor, Tensor, Tensor]:
    """:func:`splat`, checked, with the mask of the points inside the map and their flat
    pixels ``row * W + col``: ``(inside, flat, map)``."""
    check_tensor(values, "values")
    check_tensor(rows, "rows")
    check_tensor(cols, "cols")
    if values.dim() != 1 or rows.shape != values.shape or cols.shape != values.shape:
        raise InputError(f"values, rows, cols: expected three (N,) tensors, got shapes "
                         f"{tuple(values.shape)}, {tuple(rows.shape)}, {tuple(cols.shape)}")
    for name, index in (("rows", rows), ("cols", cols)):
        if index.is_floating_point() or index.is_complex() or index.dtype == torch.bool:
            raise InputTypeError(f"{name}: expected integer pixel indices, got {index.dtype}")
    if keep not in ("max", "min"):
        raise InputError(f"keep: expected 'max' or 'min', got {keep!r}")
    height, width = check_size(size)
    inside = (rows >= 0) & (rows < height) & (cols >= 0) & (cols < width)
    flat = rows[inside].long() * width + cols[inside].long()
    out = torch.zeros(height * width, dtype=values.dtype, device=values.device)
    out.scatter_reduce_(0, flat, values[inside], reduce="amax" if keep == "max" else "amin",
                        include_self=False)
    return inside, flat, out.view(height, width)


@_accepts_numpy("values", "rows", "cols")
def splat(values: Tensor, rows: Tensor, cols: Tensor, size: tuple[int, int], *,
          keep: Literal["max", "min"] = "max") -> Tensor:
    """A z-buffer: points splatted into an (H, W) map, the nearest one winning each pixel.

    Where several points land on one pixel the largest value wins (``keep="max"``: for a
    disparity, px, or an inverse depth, 1/m) or the smallest (``keep="min"``: for a depth,
    m); points outside the map are dropped. A batch of maps is one ``(B H, W)`` map with rows
    ``b H + v``.

    Args:
        values: (N,) the points' values.
        rows, cols: (N,) integer pixel of each point: row ``v``, column ``u``.
        size: ``(H, W)`` of the map.
        keep: ``"max"`` or ``"min"``.

    Returns:
        (H, W), the dtype and device of ``values``: the winning value, 0 where no point landed.
    """
    return _splat_inside(values, rows, cols, size, keep)[2]


@_accepts_numpy("values", "rows", "cols")
def splat_index(values: Tensor, rows: Tensor, cols: Tensor, size: tuple[int, int], *,
                keep: Literal["max", "min"] = "max") -> Tensor:
    """The z-buffer of :func:`splat` as the index of the point that wins each pixel.

    Arguments as for :func:`splat`; of points with equal values on one pixel the last wins.

    Returns:
        (H, W) int64: the index (into ``values``) of each pixel's winning point, -1 where no
        point landed.
    """
    inside, flat, best = _splat_inside(values, rows, cols, size, keep)
    index = torch.nonzero(inside).squeeze(1)
    top = values[index] == best.view(-1)[flat]
    out = torch.full((best.numel(),), -1, dtype=torch.int64, device=values.device)
    out.scatter_reduce_(0, flat[top], index[top], reduce="amax")
    return out.view(best.shape)


def _pixel(index: Tensor, limit: int) -> Tensor:
    """Integral float pixel indices (no NaN) as int64, those outside ``[0, limit)`` as -1 or
    ``limit``, which :func:`splat` drops (so that no huge value overflows the conversion)."""
    return index.clamp(-1, limit).long()


# -- projection ------------------------------------------------------------------------------
@_accepts_numpy("points")
def project_points(points: Tensor, projection: Tensor | np.ndarray) -> tuple[Tensor, Tensor]:
    """Project Lidar points through a (3, 4) matrix ``P T``: ``d [u, v, 1] = P T S``.

    Args:
        points: (N, 3) or (N, 4) Lidar points; a fourth column (reflectance) is ignored.
        projection: (3, 4), e.g. :meth:`Calibration.lidar_projection`.

    Returns:
        ``uv`` (N, 2) pixel coordinates and ``depth`` (N,) metres, float64. Points with
        ``depth <= 0`` (behind the camera) have meaningless ``uv``.
    """
    points = _check_points(points)
    P = torch.as_tensor(projection, dtype=torch.float64, device=points.device)
    if P.shape != (3, 4):
        raise InputError(f"projection: expected shape (3, 4), got {tuple(P.shape)}")
    xyz = points[:, :3].to(torch.float64)
    h = xyz @ P[:, :3].T + P[:, 3]
    depth = h[:, 2]
    safe = torch.where(depth > 0, depth, torch.ones_like(depth))
    return h[:, :2] / safe[:, None], depth


@_accepts_numpy("uv", "depth")
def zbuffer(uv: Tensor, depth: Tensor, height: int, width: int) -> Tensor:
    """Splat points into an (H, W) depth map, the nearest point winning each pixel.

    Each point lands on the pixel whose centre is nearest (``round(u)``, ``round(v)``).
    Points with ``depth <= 0``, non-finite coordinates, or outside the image are dropped.

    Returns:
        (H, W) depth in metres, the dtype of ``depth``; 0 where no point landed.
    """
    _check_image_size(height, width)
    check_tensor(uv, "uv")
    check_tensor(depth, "depth")
    if uv.dim() != 2 or uv.shape[1] != 2 or depth.shape != uv.shape[:1]:
        raise InputError(f"uv, depth: expected shapes (N, 2) and (N,), got {tuple(uv.shape)} "
                         f"and {tuple(depth.shape)}")
    col = torch.floor(uv[:, 0] + 0.5).nan_to_num(-1.0)
    row = torch.floor(uv[:, 1] + 0.5).nan_to_num(-1.0)
    row = torch.where(depth > 0, row, -1.0)  # splat drops what lands outside the map
    return splat(depth, _pixel(row, height), _pixel(col, width), (height, width), keep="min")


@_accepts_numpy("points")
def project_to_depth(points: Tensor, projection: Tensor | np.ndarray, height: int, width: int
                     ) -> Tensor:
    """Lidar points to a z-buffered (H, W) depth map (float64 metres, 0 = no point)."""
    uv, depth = project_points(points, projection)
    return zbuffer(uv, depth, height, width)


@dataclass(frozen=True)
class LidarProjection:
    """One view's Lidar disparity map and what became of the points (:func:`project_lidar`).

    Attributes:
        disparity: (1, H, W) float32 px, 0 = no point (a NumPy array if the points were).
        view: ``"left"`` or ``"right"``.
        points: points given.
        drawn: pixels holding a point in ``disparity``.
        hidden: points removed as hidden by nearer ones (:func:`lsn.data.visibility.
            hidden_points`); 0 with ``remove_hidden=False``.
        near: returns that land in the image but nearer than ``min_depth`` (dropped).
        beyond: returns that land in the image with a disparity of at least the image's
            width (their match lies beyond the other image; dropped).
        dropped_range: ``(nearest, farthest)`` depth, metres, of the ``near`` and ``beyond``
            returns; None when there are none.
        outside: points behind the camera or outside the image (dropped silently: most of a
            360-degree scan is).
    """

    disparity: Tensor
    view: str
    points: int
    drawn: int
    hidden: int
    near: int
    beyond: int
    dropped_range: tuple[float, float] | None
    outside: int

    def warning(self, min_depth: float = MIN_DEPTH) -> str | None:
        """The message :func:`lidar_to_disparity` warns with, None when nothing was dropped
        for being too near."""
        if not (self.near or self.beyond):
            return None
        parts = []
        if self.near:
            parts.append(f"{self.near} nearer than min_depth={min_depth:g} m")
        if self.beyond:
            parts.append(f"{self.beyond} with a disparity of at least the image's width")
        low, high = self.dropped_range
        return (f"lidar ({self.view} view): dropped {' and '.join(parts)} (depths "
                f"{low:.3g} to {high:.3g} m) of {self.points} points; the rest is projected")


def lidar_offset(calibration: Calibration, view: Side = "left") -> float:
    """The Lidar's distance from ``view``'s camera centre, metres: the norm of the Lidar's
    origin in that camera's frame, ``P[:, :3]^-1 (P T)[:, 3]`` (``P`` the view's projection,
    ``T`` the Lidar-to-rectified transform). 0 when the points are given in that camera's
    frame (identity ``T``, left view). KITTI: 0.29 m from the left colour camera, 0.55 m
    from the right one."""
    projection = calibration.projection(view)
    origin = np.linalg.solve(projection[:, :3], calibration.lidar_projection(view)[:, 3])
    return float(np.linalg.norm(origin))


@_accepts_numpy("points")
def project_lidar(points: Tensor, calibration: Calibration, height: int, width: int,
                  view: Side = "left", *, remove_hidden: bool = True,
                  min_depth: float = MIN_DEPTH, radius: int | None = None,
                  depth_ratio: float = HIDDEN_DEPTH_RATIO, min_strip: float = HIDDEN_MIN_STRIP
                  ) -> LidarProjection:
    """A Lidar scan to one view's disparity map, with the count of what was dropped.

    ``d = P T S`` with the view's projection (:func:`project_points`); points behind the
    camera or outside the (H, W) image are dropped; so are returns nearer than
    ``min_depth`` metres and those whose disparity ``B f / d - doffs`` is at least ``width``
    px (the frame is never refused for them: :func:`lidar_to_disparity` warns). The
    nearest point wins each pixel (:func:`zbuffer`); with ``remove_hidden`` the points that
    nearer points around them hide (seen through a foreground object from the Lidar's
    offset position) are then removed (:func:`lsn.data.visibility.hidden_points`: a
    neighbour within ``radius`` px nearer by more than ``depth_ratio`` that opens a
    see-through strip of ``min_strip`` windows, with the rig's ``doffs`` and this view's
    :func:`lidar_offset` over the baseline).

    Args:
        points: (N, 3) or (N, 4) Lidar points, metres, torch or NumPy.
        calibration: the rig; height, width: the image, px; view: ``"left"`` or ``"right"``.
        remove_hidden: False keeps every point the z-buffer keeps.
        min_depth: metres, >= 0.
        radius: px, the hidden-point window; None (the default): the scan's own spacing in
            this image (:func:`lsn.data.visibility.scan_radius` of the projected points).
        depth_ratio: >= 1, how much farther than a neighbour a hidden point is.
        min_strip: >= 0, the narrowest see-through strip removed, in window radii.

    Returns:
        :class:`LidarProjection` (its ``disparity`` a NumPy array if ``points`` was one).
    """
    points = _check_points(points)
    _check_image_size(height, width)
    if not float(min_depth) >= 0:
        raise InputError(f"min_depth: expected a depth >= 0 m, got {min_depth}")
    uv, depth = project_points(points, calibration.lidar_projection(view))
    col = torch.floor(uv[:, 0] + 0.5)
    row = torch.floor(uv[:, 1] + 0.5)
    inside = ((depth > 0) & torch.isfinite(uv).all(1) & (row >= 0) & (row < height)
              & (col >= 0) & (col < width))
    near = inside & (depth < float(min_depth))
    focal, baseline, doffs = calibration.focal, calibration.baseline, calibration.doffs
    disparity = baseline * focal / torch.where(depth > 0, depth, torch.ones_like(depth)) - doffs
    beyond = inside & ~near & (disparity >= width)
    dropped = near | beyond
    keep = inside & ~dropped
    depth_map = zbuffer(uv[keep], depth[keep], height, width)
    disparity_map = depth_to_disparity(depth_map, focal, baseline, doffs).to(torch.float32)
    hidden = 0
    if remove_hidden:
        if radius is None:
            radius = scan_radius(uv[keep])
        disparity_map, hidden = remove_hidden_points(
            disparity_map, radius=radius, depth_ratio=depth_ratio, min_strip=min_strip,
            offset_ratio=lidar_offset(calibration, view) / baseline, doffs=doffs)
    span = None
    if bool(dropped.any()):
        span = (float(depth[dropped].min()), float(depth[dropped].max()))
    return LidarProjection(disparity=disparity_map[None], view=view, points=len(points),
                           drawn=int((disparity_map > 0).sum()), hidden=hidden,
                           near=int(near.sum()), beyond=int(beyond.sum()), dropped_range=span,
                           outside=int((~inside).sum()))


def lidar_to_disparity(points: Tensor, calibration: Calibration, height: int, width: int,
                       view: Side = "left", *, remove_hidden: bool = True,
                       min_depth: float = MIN_DEPTH, radius: int | None = None,
                       depth_ratio: float = HIDDEN_DEPTH_RATIO,
                       min_strip: float = HIDDEN_MIN_STRIP) -> Tensor:
    """The Lidar disparity map ``D^s`` of one view: (1, H, W) float32 pixels, 0 = no point.

    ``d = P T S`` with the view's projection, nearest point per pixel, ``D = B f / d``,
    then (``remove_hidden``, the default) without the points nearer ones hide. Returns
    nearer than ``min_depth`` m or with ``D >= width`` are dropped with a warning that
    counts them. A NumPy ``points`` gives a NumPy map. :func:`project_lidar` is the same
    with the counts (hidden points removed, near returns dropped) returned.
    """
    projection = project_lidar(points, calibration, height, width, view,
                               remove_hidden=remove_hidden, min_depth=min_depth,
                               radius=radius, depth_ratio=depth_ratio, min_strip=min_strip)
    _warn_dropped([projection], min_depth)
    return projection.disparity


def _warn_dropped(projections: list[LidarProjection], min_depth: float) -> None:
    """One warning for the views' near returns (the same points in both views of a rig:
    the one with the most dropped is told)."""
    worst = max(projections, key=lambda p: p.near + p.beyond)
    message = worst.warning(min_depth)
    if message is not None:
        warn_input(message)


def lidar_disparity_maps(points: Tensor, calibration: Calibration, height: int, width: int,
                         *, remove_hidden: bool = True, min_depth: float = MIN_DEPTH,
                         radius: int | None = None, depth_ratio: float = HIDDEN_DEPTH_RATIO,
                         min_strip: float = HIDDEN_MIN_STRIP) -> tuple[Tensor, Tensor]:
    """``(D_l^s, D_r^s)``: the left and right Lidar disparity maps, each (1, H, W) float32,
    each projected with :func:`project_lidar` (so hidden points are removed in each view,
    by default); one warning counts the returns dropped as too near. NumPy points give
    NumPy maps."""
    kwargs = dict(remove_hidden=remove_hidden, min_depth=min_depth, radius=radius,
                  depth_ratio=depth_ratio, min_strip=min_strip)
    views = [project_lidar(points, calibration, height, width, view, **kwargs)
             for view in ("left", "right")]
    _warn_dropped(views, min_depth)
    return views[0].disparity, views[1].disparity


@_accepts_numpy("disparity")
def disparity_to_points(disparity: Tensor, calibration: Calibration, view: Side = "left"
                        ) -> Tensor:
    """Back-project a disparity map to Lidar-frame points: the inverse of the projection.

    Each pixel ``(u, v)`` with ``D > 0`` gives depth ``d = B f / (D + doffs)`` and the point
    ``S`` with ``P T S = d [u, v, 1]``.

    Args:
        disparity: (H, W) or (1, H, W) pixels, 0 = none.

    Returns:
        (N, 3) float64 points (x, y, z metres), in row-major pixel order.
    """
    disparity = check_floating(check_tensor(disparity, "disparity"), "disparity")
    if disparity.dim() == 3 and disparity.shape[0] == 1:
        disparity = disparity[0]
    if disparity.dim() != 2:
        raise InputError(f"disparity: expected shape (H, W) or (1, H, W), got "
                         f"{tuple(disparity.shape)}")
    depth = disparity_to_depth(disparity.to(torch.float64), calibration.focal,
                               calibration.baseline, calibration.doffs)
    row, col = torch.nonzero(depth > 0, as_tuple=True)
    d = depth[row, col]
    P = torch.as_tensor(calibration.projection(view), dtype=torch.float64,
                        device=disparity.device)
    pixels = torch.stack([col.to(d.dtype) * d, row.to(d.dtype) * d, d], dim=1)
    rect = torch.linalg.solve(P[:, :3], (pixels - P[:, 3]).T).T  # rectified camera frame
    to_velo = torch.linalg.inv(torch.as_tensor(calibration.velo_to_rect, dtype=torch.float64,
                                               device=disparity.device))
    return rect @ to_velo[:3, :3].T + to_velo[:3, 3]


# -- forward warping ---------------------------------------------------------------------------
@_accepts_numpy("disparity")
def forward_warp_disparity(disparity: Tensor,
                           direction: Literal["left_to_right", "right_to_left"] = "left_to_right"
                           ) -> Tensor:
    """Move a sparse disparity map to the other view, the nearest point winning each pixel.

    A left pixel ``(u, v)`` with disparity ``D > 0`` is the right pixel ``(u - D, v)`` with the
    same disparity (``u + D`` from right to left); the target column is rounded to the nearest
    pixel. Where several land on one pixel the largest disparity (nearest point) wins, so
    occluded points disappear; targets outside the image are dropped.

    Args:
        disparity: (..., H, W) pixels, 0 = none, e.g. (B, 1, H, W).
        direction: ``"left_to_right"`` or ``"right_to_left"``.

    Returns:
        The warped map, same shape, dtype and device.
    """
    disparity = check_floating(check_tensor(disparity, "disparity"), "disparity")
    if disparity.dim() < 2:
        raise InputError(f"disparity: expected shape (..., H, W), got {tuple(disparity.shape)}")
    if direction not in ("left_to_right", "right_to_left"):
        raise InputError(f"direction: expected 'left_to_right' or 'right_to_left', got "
                         f"{direction!r}")
    height, width = disparity.shape[-2:]
    flat = disparity.reshape(-1, height, width)
    batch, row, col = torch.nonzero(flat > 0, as_tuple=True)
    value = flat[batch, row, col]
    sign = -1.0 if direction == "left_to_right" else 1.0
    target = torch.floor(col.to(value.dtype) + sign * value + 0.5)
    out = splat(value, batch * height + row, _pixel(target, width),
                (flat.shape[0] * height, width))
    return out.view(disparity.shape)


# -- scan lines (Fig. 6) -------------------------------------------------------------------------
def _angles(points: Tensor) -> tuple[Tensor, Tensor]:
    """Azimuth ``atan2(y, x)`` and elevation ``atan2(z, sqrt(x^2 + y^2))``, degrees, float64."""
    x, y, z = (points[:, i].to(torch.float64) for i in range(3))
    return torch.rad2deg(torch.atan2(y, x)), torch.rad2deg(torch.atan2(z, torch.hypot(x, y)))


def _group_median(values: Tensor, group: Tensor, count: int) -> Tensor:
    """The (lower) median of ``values`` in each of ``count`` non-empty groups."""
    order = torch.argsort(values, stable=True)
    order = order[torch.argsort(group[order], stable=True)]
    sizes = torch.bincount(group, minlength=count)
    starts = torch.cumsum(sizes, 0) - sizes
    return values[order[starts + (sizes - 1) // 2]]


def _rings_from_scan_order(azimuth: Tensor, seam: float, jitter: float = 5.0) -> Tensor:
    """Ring (revolution) of each point of a spinning scan stored in firing order, from 0.

    The unwrapped rotation angle grows through the scan (steps backwards by less than
    ``jitter`` degrees count as none; a larger backward step is the unseen part of a
    revolution of a scan cropped to a field of view). A ring ends where the rotation
    crosses the ``seam`` azimuth. Points in no order turn hundreds of times.
    """
    if len(azimuth) < 2:
        return torch.zeros(len(azimuth), dtype=torch.long, device=azimuth.device)
    step = torch.remainder(azimuth[1:] - azimuth[:-1] + 180.0, 360.0) - 180.0
    if float(torch.median(step)) < 0:  # the sensor turns the other way
        azimuth, step, seam = -azimuth, -step, -seam
    step = torch.remainder(step, 360.0)
    step = torch.where(step > 360.0 - jitter, torch.zeros_like(step), step)
    theta = torch.cat([azimuth[:1], azimuth[0] + torch.cumsum(step, 0)])
    ring = torch.floor((theta - seam) / 360.0).long()
    return ring - ring[0]


def _rings_from_elevation(elevation: Tensor, lines: int, iterations: int = 30) -> Tensor:
    """``lines`` clusters of elevation angles (1-D k-means from quantiles), for unordered points."""
    quantiles = (torch.arange(lines, dtype=elevation.dtype, device=elevation.device) + 0.5) / lines
    centres = torch.quantile(elevation, quantiles)
    label = torch.zeros(len(elevation), dtype=torch.long, device=elevation.device)
    for _ in range(iterations):
        centres = torch.sort(centres).values
        label = torch.bucketize(elevation, (centres[1:] + centres[:-1]) / 2)
        sums = torch.zeros_like(centres).index_add_(0, label, elevation)
        counts = torch.bincount(label, minlength=lines).to(elevation.dtype)
        updated = torch.where(counts > 0, sums / counts.clamp(min=1), centres)
        if torch.equal(updated, centres):
            break
        centres = updated
    return label


MAX_BEAM_MISFIT = 0.5
"""Degrees: the most the found beams' median elevations may spread about the sensor's table
(after one common offset) for :func:`scan_lines` to place them (KITTI's cropped scans:
0.15-0.28)."""


def _beam_table(beam_elevations: Sequence[float] | None | str, lines: int) -> np.ndarray | None:
    """The sensor's beam elevations (degrees, top to bottom) for ``lines`` beams, or None."""
    if isinstance(beam_elevations, str):  # "kitti": the HDL-64E's, for 64 beams only
        return np.asarray(HDL64_BEAM_ELEVATIONS) if lines == KITTI_LINES else None
    if beam_elevations is None:
        return None
    table = np.asarray(beam_elevations, np.float64)
    if table.shape != (lines,) or not np.all(np.diff(table) < 0):
        raise InputError(f"beam_elevations: expected {lines} elevations in degrees from the "
                         f"highest beam down, got {table.tolist()}")
    return table


def _first_beam(centres: np.ndarray, table: np.ndarray) -> int:
    """The sensor beam of the highest of ``centres`` (found beams' median elevations, degrees,
    top to bottom, fewer than the table's): the consecutive run of the table they fit best,
    up to one common offset (a cropped view changes every beam's median a little alike)."""
    runs = range(len(table) - len(centres) + 1)
    misfit = [np.std(centres - table[s:s + len(centres)]) for s in runs]
    best = int(np.argmin(misfit))
    if misfit[best] > MAX_BEAM_MISFIT:
        raise InputError(f"points: found {len(centres)} beams, fewer than the sensor's "
                         f"{len(table)}, and no run of its beam_elevations fits them (rms "
                         f"{misfit[best]:.2f} deg, more than {MAX_BEAM_MISFIT} deg): not a scan "
                         "cropped to a view; pass the number of beams it has as lines")
    return best


@_accepts_numpy("points")
def scan_lines(points: Tensor, lines: int = KITTI_LINES, *, seam: float = KITTI_SEAM_AZIMUTH,
               method: Literal["auto", "scan", "elevation"] = "auto",
               beam_elevations: Sequence[float] | None | str = "kitti") -> Tensor:
    """The beam (scan line) of every point, 0 = the highest beam, ``lines - 1`` the lowest.

    Beams are told apart and ordered by their elevation angle. Between neighbouring beams
    of a Velodyne HDL-64E there is about 0.4 deg, less than the spread of one beam's measured
    elevation (laser offsets, motion compensation), so for a scan stored in firing order
    (KITTI's ``.bin`` files) the rings are first cut from the order (one revolution each,
    cut at the ``seam`` azimuth) and then ranked by their median elevation; rings beyond
    ``lines`` (a revolution split by the cut) are merged with their nearest neighbour in
    elevation. Points in no particular order are clustered by elevation alone.

    Args:
        points: (N, 3) or (N, 4) Lidar points, Lidar frame.
        lines: number of beams of the sensor (64 for KITTI's HDL-64E).
        seam: azimuth (degrees, ``atan2(y, x)``) where the sensor's revolutions are cut.
        method: ``"scan"`` (firing order), ``"elevation"`` (clustering), or ``"auto"``:
            ``"scan"`` when the points turn about ``lines`` times, else ``"elevation"``.
        beam_elevations: the sensor's ``lines`` beam elevations, degrees, highest first, to
            place the beams of a scan cropped to a view that lacks some (a scan cropped to the
            cameras' view has no azimuth wrap, but its beams still follow one another in
            firing order, and KITTI's crop keeps the top 48): the found beams take the
            consecutive run of the table their median elevations fit best up to one offset.
            ``"kitti"`` (the default): the HDL-64E's
            (:data:`~lsn.data.kitti_constants.HDL64_BEAM_ELEVATIONS`) when ``lines`` is 64;
            None: fewer beams than ``lines`` is an error.

    Returns:
        (N,) int64 beam indices.
    """
    points = _check_points(points)
    if int(lines) < 1:
        raise InputError(f"lines: expected a positive number of beams, got {lines}")
    if method not in ("auto", "scan", "elevation"):
        raise InputError(f"method: expected 'auto', 'scan' or 'elevation', got {method!r}")
    azimuth, elevation = _angles(points)
    if len(points) == 0:
        return torch.zeros(0, dtype=torch.long, device=points.device)
    ring = _rings_from_scan_order(azimuth, seam) if method != "elevation" else None
    if ring is not None and method == "auto" and int(ring[-1]) + 1 > 2 * lines:
        ring = None  # hundreds of revolutions: not a scan in firing order
    if ring is None:
        ring = _rings_from_elevation(elevation, lines)
    present = torch.bincount(ring) > 0
    ring = (torch.cumsum(present.long(), 0) - 1)[ring]  # drop empty rings
    count = int(present.sum())
    table = _beam_table(beam_elevations, lines)
    if count < lines and table is None:
        raise InputError(f"points: found {count} beams, fewer than lines={lines}; pass the "
                         "sensor's number of beams, or its beam_elevations")
    median = _group_median(elevation, ring, count)
    groups = [[int(r)] for r in torch.argsort(median, descending=True)]  # top to bottom
    centres = [float(median[g[0]]) for g in groups]
    if count < lines:  # a scan cropped to a view: its beams placed among the sensor's
        first = _first_beam(np.asarray(centres), table)
        beam_of_ring = torch.empty(count, dtype=torch.long, device=ring.device)
        for beam, group in enumerate(groups):
            beam_of_ring[group] = first + beam
        return beam_of_ring[ring]
    while len(groups) > lines:  # merge the two neighbouring rings nearest in elevation
        i = int(np.argmin(np.asarray(centres[:-1]) - np.asarray(centres[1:])))
        groups[i] += groups.pop(i + 1)
        centres.pop(i + 1)
        members = torch.isin(ring, torch.tensor(groups[i], device=ring.device))
        centres[i] = float(torch.median(elevation[members]))
    beam_of_ring = torch.empty(count, dtype=torch.long, device=ring.device)
    for beam, group in enumerate(groups):
        beam_of_ring[group] = beam
    return beam_of_ring[ring]


def kept_beams(lines: int, total_lines: int = KITTI_LINES) -> Tensor:
    """(total_lines,) bool: the beams :func:`reduce_lines` keeps of ``total_lines`` for
    ``lines``: beam ``floor((i + 0.5) * total_lines / lines)`` for ``i < lines``."""
    chosen = torch.floor((torch.arange(lines, dtype=torch.float64) + 0.5) * total_lines / lines)
    wanted = torch.zeros(total_lines, dtype=torch.bool)
    wanted[chosen.long()] = True
    return wanted


@_accepts_numpy("points")
def reduce_lines(points: Tensor, lines: int, *, total_lines: int = KITTI_LINES,
                 horizontal_step: int = 1, seam: float = KITTI_SEAM_AZIMUTH,
                 method: Literal["auto", "scan", "elevation"] = "auto") -> Tensor:
    """Thin a scan to ``lines`` of its ``total_lines`` beams and every ``horizontal_step``-th
    point along each beam (the paper's Fig. 6: 64, 32, 16, 8, 4, 2, 1 or 0 lines).

    The kept beams are spread evenly over the elevation range, centred: beam
    ``floor((i + 0.5) * total_lines / lines)`` for ``i < lines`` (64 -> 1 keeps beam 32, near
    the horizon; 64 -> 32 keeps every other beam). Along a beam, points are taken in azimuth
    order and every ``horizontal_step``-th is kept.

    Args:
        points: (N, 3) or (N, 4) Lidar points; see :func:`scan_lines` for ``seam``, ``method``.
        lines: beams to keep, 0 to ``total_lines``.
        total_lines: beams of the sensor.
        horizontal_step: keep one point in this many along each beam (1 = all).

    Returns:
        (M, C) the kept points, in their original order.
    """
    points = _check_points(points)
    if not 0 <= int(lines) <= int(total_lines):
        raise InputError(f"lines: expected 0 to total_lines={total_lines}, got {lines}")
    if int(horizontal_step) < 1:
        raise InputError(f"horizontal_step: expected a positive integer, got {horizontal_step}")
    if lines == 0 or len(points) == 0:
        return points[:0]
    if lines == total_lines and horizontal_step == 1:
        return points
    beam = scan_lines(points, total_lines, seam=seam, method=method)
    keep = kept_beams(lines, total_lines).to(points.device)[beam]
    if horizontal_step > 1:
        azimuth, _ = _angles(points)
        order = torch.argsort(azimuth, stable=True)
        order = order[torch.argsort(beam[order], stable=True)]
        sizes = torch.bincount(beam, minlength=total_lines)
        starts = torch.cumsum(sizes, 0) - sizes
        rank = torch.empty_like(beam)
        rank[order] = torch.arange(len(beam), device=beam.device) - starts[beam[order]]
        keep &= rank % int(horizontal_step) == 0
    return points[keep]
