"""Inputs in the user's formats, checked once at the door, as lsn's tensors.

- :func:`as_image`, :func:`as_disparity`: NumPy arrays (read-only ones too, as
  ``np.asarray(PIL.Image)`` gives) or tensors in the layouts users have (``H x W x 3``
  uint8 photographs, ``H x W`` disparity maps) to ``(1, 3, H, W)`` in [0, 1] and
  ``(1, 1, H, W)`` pixels, with one clear error per mistake;
- :func:`prepare_pair`: a pair and its Lidar maps, checked against each other (with a
  warning for a pair that looks swapped, or a Lidar map in another unit), at a working
  scale.

These are the value checks of lsn's public doors (:func:`lsn.fuse`, :func:`lsn.predict`,
``lsn infer``): the network and the losses check shapes only.
"""

from __future__ import annotations

import weakref
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from lsn.errors import InputError, InputTypeError, size_text, warn_input
from lsn.pipeline.pair_check import swapped_pair_message
from lsn.pipeline.resize import resize_sparse_disparity, scaled_size


def _describe(x: Any) -> str:
    if isinstance(x, Tensor):
        return f"a {x.dtype} tensor of shape {tuple(x.shape)}"
    if isinstance(x, np.ndarray):
        return f"a {x.dtype} array of shape {x.shape}"
    return type(x).__name__


def _as_tensor(x: Any, name: str, what: str) -> tuple[Tensor, bool]:
    """``x`` as a tensor, and whether it came as a NumPy-style (channels-last) array."""
    if isinstance(x, Tensor):
        return x.detach(), False
    if x is None or isinstance(x, (str, bytes, Path)):
        raise InputTypeError(f"{name}: expected {what} as a NumPy array or torch.Tensor, got "
                        f"{_describe(x)}" + (" (read files with lsn.io first)"
                                              if isinstance(x, (str, Path)) else ""))
    try:
        array = np.asarray(x)
    except Exception:
        array = None
    if array is None or array.dtype == object or array.dtype.kind not in "biuf":
        raise InputTypeError(f"{name}: expected {what} as a NumPy array or torch.Tensor, got "
                        f"{_describe(x)}")
    if array.dtype == np.uint16:  # torch has few uint16 kernels: scale here
        array = array.astype(np.float32) / 65535.0 if what == "an image" else array.astype(
            np.float32)
    elif array.dtype.kind == "f" and array.dtype not in (np.float32, np.float64):
        array = array.astype(np.float32)
    array = np.ascontiguousarray(array)
    if not array.flags.writeable:  # torch warns about sharing memory it may not write
        array = array.copy()
    return torch.from_numpy(array), True


def as_image(x: Any, name: str = "image") -> Tensor:
    """An image as lsn's ``(1, 3, H, W)`` float32 tensor in [0, 1].

    Accepted: NumPy (or anything ``np.asarray`` takes, e.g. a PIL image) ``H x W x 3``
    (an alpha channel ``H x W x 4`` is dropped) or ``H x W`` grey (repeated over three
    channels); tensors ``(3, H, W)``, ``(1, 3, H, W)``, ``(H, W)`` or ``(1, H, W)`` grey.
    uint8 is divided by 255, uint16 by 65535; floating point must already be in [0, 1].
    A tensor stays on its device.

    Raises:
        TypeError / ValueError naming ``name``: wrong type, layout, non-finite values or
        floats outside [0, 1].
    """
    t, channels_last = _as_tensor(x, name, "an image")
    shape = tuple(t.shape)
    if channels_last:
        if t.dim() == 3 and t.shape[2] in (1, 3, 4):
            t = t[..., :3].permute(2, 0, 1)
        elif t.dim() != 2:
            raise InputError(f"{name}: expected an image array of shape (H, W, 3) or (H, W), "
                             f"got shape {shape}")
    else:
        if t.dim() == 4 and t.shape[0] == 1:
            t = t[0]
        if not (t.dim() == 2 or (t.dim() == 3 and t.shape[0] in (1, 3))):
            raise InputError(f"{name}: expected an image tensor of shape (3, H, W), (1, 3, H, W) "
                             f"or (H, W), got shape {shape}")
    if t.dim() == 2:
        t = t[None]
    if t.shape[0] == 1:
        t = t.expand(3, -1, -1)
    if t.shape[-2] < 1 or t.shape[-1] < 1:
        raise InputError(f"{name}: expected a non-empty image, got shape {shape}")
    if t.dtype == torch.bool:
        raise InputTypeError(f"{name}: expected uint8, uint16 or floats in [0, 1], got bool")
    if t.dtype == torch.uint8:
        t = t.to(torch.float32) / 255.0
    elif t.dtype == torch.uint16:
        t = t.to(torch.float32) / 65535.0
    elif not t.is_floating_point():
        raise InputTypeError(f"{name}: expected uint8, uint16 or floats in [0, 1], got {t.dtype}")
    else:
        if not bool(torch.isfinite(t).all()):
            raise InputError(f"{name}: expected finite values, got "
                             f"{int((~torch.isfinite(t)).sum())} nan or inf")
        lo, hi = float(t.min()), float(t.max())
        if lo < 0.0 or hi > 1.0:
            raise InputError(f"{name}: expected floats in [0, 1], got [{lo:.4g}, {hi:.4g}] "
                             "(pass uint8 images as uint8, or divide by 255)")
    return t.to(torch.float32)[None].contiguous()


def as_disparity(x: Any, name: str = "disparity") -> Tensor | None:
    """A disparity map as lsn's ``(1, 1, H, W)`` float32 tensor in pixels; None stays None.

    Accepted: NumPy ``H x W`` (or ``1 x H x W``), tensors ``(H, W)``, ``(1, H, W)`` or
    ``(1, 1, H, W)``; 0 means no point (a sparse Lidar map is mostly zeros).

    Raises:
        TypeError / ValueError naming ``name``: wrong type or layout, NaN, inf or
        negative values.
    """
    if x is None:
        return None
    t, _ = _as_tensor(x, name, "a disparity map (H, W) in pixels")
    shape = tuple(t.shape)
    while t.dim() > 2 and t.shape[0] == 1:
        t = t[0]
    if t.dim() != 2:
        raise InputError(f"{name}: expected a disparity map of shape (H, W), (1, H, W) or "
                         f"(1, 1, H, W), got shape {shape}")
    if t.dtype == torch.bool:
        raise InputTypeError(f"{name}: expected disparities in pixels, got a bool map")
    t = t.to(torch.float32)
    if not bool(torch.isfinite(t).all()):
        raise InputError(f"{name}: expected finite disparities (0 = no point), got "
                         f"{int((~torch.isfinite(t)).sum())} nan or inf")
    if bool((t < 0).any()):
        raise InputError(f"{name}: expected disparities >= 0 px (0 = no point), got a minimum "
                         f"of {float(t.min()):.4g}")
    return t[None, None].contiguous()


def as_points(x: Any, name: str = "points") -> Tensor:
    """A point cloud as ``(N, 3)`` float64 x, y, z in metres (a 4th column, the
    reflectance, is dropped).

    Accepted: NumPy arrays or tensors ``(N, 3)`` or ``(N, 4)`` (KITTI's Velodyne rows).

    Raises:
        TypeError / ValueError naming ``name``: wrong type or layout, no points, NaN or inf.
    """
    t, _ = _as_tensor(x, name, "points (N, 3) or (N, 4) in metres")
    if t.dim() != 2 or t.shape[1] not in (3, 4):
        raise InputError(f"{name}: expected points of shape (N, 3) or (N, 4) (x, y, z metres "
                         f"[, reflectance]), got shape {tuple(t.shape)}")
    if t.dtype == torch.bool or not (t.is_floating_point() or t.dtype in (torch.int32,
                                                                          torch.int64)):
        raise InputTypeError(f"{name}: expected float coordinates, got {t.dtype}")
    if t.shape[0] == 0:
        raise InputError(f"{name}: expected at least one point, got an empty cloud")
    t = t[:, :3].to(torch.float64)
    if not bool(torch.isfinite(t).all()):
        raise InputError(f"{name}: expected finite coordinates, got "
                         f"{int((~torch.isfinite(t)).any(dim=1).sum())} points with nan or inf")
    return t.contiguous()


def lidar_maps_from_points(points: Any, calibration: Any, size: tuple[int, int],
                           name: str = "lidar_left") -> tuple[Tensor, Tensor]:
    """The left and right Lidar disparity maps ``(1, 1, H, W)`` px of a point cloud in the
    Lidar's frame (:func:`as_points`), projected with ``calibration`` (a
    :class:`lsn.data.Calibration`, or a calibration file :func:`lsn.data.read_calibration`
    reads) into images of ``size = (H, W)``; z-buffered (the nearest point wins a pixel)."""
    from lsn.data.calibration import as_calibration
    from lsn.data.geometry import lidar_disparity_maps

    cloud = as_points(points, name)
    calibration = as_calibration(calibration)
    check_calibration_size(calibration, size)
    maps = lidar_disparity_maps(cloud, calibration, *size)
    if not any(bool((m > 0).any()) for m in maps):
        warn_input(f"{name}: none of the {cloud.shape[0]} points projects into the "
                   f"{size_text(*size)} images (is the calibration the camera's?)")
    return maps[0][None].float(), maps[1][None].float()


CENTRE_TOLERANCE = 0.25
"""The farthest a calibration's principal point may be from the image's centre, a share of
the image's width (height): real rectified cameras have it near the centre (KITTI: cx 609.6
in 1242 px, 0.49 W; cy 172.9 in 375 px, 0.46 H), where a calibration of images twice the
size puts it at the far edge (cx 609.6 in 621 px, 0.98 W)."""


def check_calibration_size(calibration: Any, size: tuple[int, int]) -> None:
    """An InputError naming ``calibration`` when it was made for images of another size than
    ``size = (H, W)``: the size its file states (``image_size``), or else a principal point
    outside the image, or outside its middle (:data:`CENTRE_TOLERANCE`: then the size it
    suits is named)."""
    height, width = size
    stated = calibration.image_size
    cx, cy = float(calibration.P_left[0, 2]), float(calibration.P_left[1, 2])
    if stated is not None:
        if tuple(stated) == (height, width):
            return
        expected = f"images of {size_text(*stated)}, the size it states"
    elif not (0 <= cx < width and 0 <= cy < height):
        expected = f"other images (its principal point ({cx:.1f}, {cy:.1f}) px is outside these)"
    elif abs(cx / width - 0.5) > CENTRE_TOLERANCE or abs(cy / height - 0.5) > CENTRE_TOLERANCE:
        expected = (f"images of about {size_text(round(2 * cy), round(2 * cx))} (its principal "
                    f"point ({cx:.1f}, {cy:.1f}) px is at their centre)")
    else:
        return
    raise InputError(f"calibration: made for {expected}, got images of {size_text(*size)}; "
                     "resized images need the calibration scaled with them (or give the "
                     "full-size images: lsn.fuse's scale= and lsn infer's --scale resize both)")


def refuse_same_view(left: Any, right: Any) -> None:
    """An InputError naming ``right`` when the pair's two images hold the same pixels (the
    same file given twice): no rig sees a textured scene pixel for pixel alike from two
    places. A featureless pair (one grey level) is let through: it matches at any
    disparity, and tells nothing of a mistake."""
    same = torch.equal(left, right) if isinstance(left, Tensor) else np.array_equal(left, right)
    if same and bool(left.max() > left.min()):
        raise InputError("right: expected the right camera's image, got the same pixels as "
                         "left (the same image given twice?): stereo needs the two views of "
                         "a rig")


#: The images :func:`prepare_pair` returned (id -> weak reference): given to it again (as
#: :func:`lsn.fuse` gives its checked, resized pair to :func:`lsn.predict`), they are not
#: warned about twice, nor their Lidar maps, whose disparities the resizing scaled.
_PREPARED: dict[int, weakref.ref] = {}


def _prepared(x: Any) -> bool:
    ref = _PREPARED.get(id(x)) if isinstance(x, Tensor) else None
    return ref is not None and ref() is x


def _refuse_point_cloud(x: Any, name: str, size: tuple[int, int]) -> None:
    """An error naming ``name`` when a Lidar map ``x`` is an ``N x 3`` / ``N x 4`` point
    cloud (a raw scan given without ``calibration=``) rather than a map of ``size``."""
    if x is None:
        return
    try:
        shape = tuple(int(n) for n in np.shape(x))
    except Exception:  # as_disparity says what is wrong with it
        return
    if len(shape) != 2 or shape[1] not in (3, 4) or shape == tuple(size):
        return
    columns = "x, y, z" + (", reflectance" if shape[1] == 4 else "")
    raise InputError(
        f"{name}: expected a disparity map of left's size, {size_text(*size)}, got shape "
        f"{shape}, which looks like a point cloud (N x {shape[1]}: {columns}); pass the "
        "rig's calibration with it, lsn.fuse(..., calibration=...) (an lsn.data.Calibration "
        "or a calibration file), which projects it, or project it first with "
        "lsn.data.lidar_to_disparity(points, calibration, H, W)")


def _warn_sub_pixel_lidar(x: Tensor | None, name: str) -> None:
    """A warning when every point of a Lidar map ``x`` is below 1 px, which no real scan
    gives (on KITTI 1 px is about 390 m away): a map in another unit."""
    if x is None:
        return
    points = x[x > 0]
    if points.numel() == 0 or float(points.max()) >= 1.0:
        return
    warn_input(f"{name}: expected disparities in pixels, got only values below 1 px (max "
               f"{float(points.max()):.3g} px over {points.numel()} points), which no real "
               "scan gives; probably a map in another unit: a disparity PNG saved without the "
               "x 256 (and read with lsn.io.read_disparity_png, which divides by 256), a "
               "disparity normalised by the image width, or an inverse depth (1/m); give "
               "disparities in pixels (a scan: its points with calibration=)")


def prepare_pair(left: Any, right: Any, lidar_left: Any = None, lidar_right: Any = None,
                 scale: float = 1.0) -> tuple[list[Tensor], list[Tensor | None], tuple[int, int]]:
    """Checked inputs of one pair at ``scale`` times their size.

    Args:
        left, right: anything :func:`as_image` takes, the same size, both grey (KITTI 2012)
            or both in colour: a grey view beside a colour one is refused.
        lidar_left, lidar_right: anything :func:`as_disparity` takes (px, 0 = no point), or
            None; a right map needs a left one. An ``N x 3`` / ``N x 4`` point cloud is
            refused (it needs a calibration to be projected).
        scale: images resized with antialiasing, Lidar points moved with
            :func:`resize_sparse_disparity` (their disparities scaled with the width).

    Returns:
        ``([left, right], [lidar_left, lidar_right], (H, W))``: images (1, 3, h, w) in [0, 1],
        Lidar maps (1, 1, h, w) or None, and the input size H x W.

    Warns (:class:`lsn.errors.InputWarning`, at the caller's line outside lsn): a pair that
    looks swapped (:mod:`lsn.pipeline.pair_check`); a Lidar map whose every point is below
    1 px (a map in another unit).
    """
    rechecked = _prepared(left) and _prepared(right)  # lsn.fuse's own call of predict
    images = [as_image(left, "left"), as_image(right, "right")]
    size = tuple(images[0].shape[-2:])
    for name, x in (("lidar_left", lidar_left), ("lidar_right", lidar_right)):
        _refuse_point_cloud(x, name, size)
    lidars = [as_disparity(lidar_left, "lidar_left"), as_disparity(lidar_right, "lidar_right")]
    for name, x in (("right", images[1]), ("lidar_left", lidars[0]), ("lidar_right", lidars[1])):
        if x is not None and tuple(x.shape[-2:]) != size:
            raise InputError(f"{name}: expected the size of left, {size_text(*size)}, "
                             f"got {size_text(*x.shape[-2:])}")
    if lidars[0] is None and lidars[1] is not None:
        raise InputError("lidar_left: expected a map when lidar_right is given, got None")
    if not rechecked:
        refuse_same_view(images[0], images[1])
    for name, x in (("lidar_left", lidars[0]), ("lidar_right", lidars[1])):
        if x is not None and float(x.max()) >= size[1]:
            raise InputError(
                f"{name}: expected disparities below the image's width ({size[1]} px), got up "
                f"to {float(x.max()):.6g} px; a KITTI 16-bit disparity PNG holds 256 x the "
                "disparity: divide it by 256, or read it with lsn.io.read_disparity_png")
    for name, x in (("lidar_left", lidars[0]), ("lidar_right", lidars[1])):
        if not rechecked:
            _warn_sub_pixel_lidar(x, name)
    grey = [bool(((x[:, 1:] - x[:, :1]) == 0).all()) for x in images]  # the same 3 channels
    if grey[0] != grey[1]:
        kinds = ["grey" if g else "colour" for g in grey]
        raise InputError(f"right: expected a {kinds[0]} image like left, got a {kinds[1]} one "
                         "(a pair is matched in one colour space: convert both to grey, or "
                         "give both in colour)")
    swapped = None if rechecked else swapped_pair_message(images[0], images[1])
    if swapped is not None:
        warn_input(swapped)
    small = scaled_size(size[0], size[1], scale)
    if small != size:
        images = [F.interpolate(x, size=small, mode="bilinear", align_corners=False,
                                antialias=True).clamp(0.0, 1.0) for x in images]
        lidars = [None if x is None else resize_sparse_disparity(x, small) for x in lidars]
    for x in images:
        _PREPARED[id(x)] = weakref.ref(x, lambda _, key=id(x): _PREPARED.pop(key, None))
    return images, lidars, size
