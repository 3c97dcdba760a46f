"""Reading and writing images, disparity and depth maps, point clouds.

File formats:

- KITTI disparity PNG: uint16, ``disparity * 256``, 0 = invalid (:func:`read_disparity_png`,
  :func:`write_disparity_png`). KITTI depth PNG: the same with metres
  (:func:`read_depth_png`, :func:`write_depth_png`).
- ROS's depth images (REP 118): a 16UC1 PNG of millimetres, 0 = invalid
  (:func:`write_depth_mm_png`; Open3D's depth PNG too), and a 32FC1 TIFF of metres, NaN =
  invalid (:func:`write_depth_tiff`).
- PFM: float32, rows stored bottom to top (:func:`read_pfm`, :func:`write_pfm`); Middlebury
  marks unknown disparities with ``inf``.
- Velodyne ``.bin``: float32 ``x, y, z, reflectance`` rows; ``.npy`` with N x 3 or N x 4
  (:func:`read_points`, :func:`write_points`).

:func:`read_image` gives float [0, 1] colour images; :func:`read_raw_image` the stored pixels.
Readers return NumPy arrays in the file's layout (``H x W`` maps, ``H x W x 3`` images).
Writers accept NumPy arrays in that layout or torch tensors in lsn's layout
(``(1, H, W)`` / ``(1, 1, H, W)`` maps, ``(3, H, W)`` / ``(1, 3, H, W)`` images). Every writer is
atomic: the file is written under a temporary name in the same folder and renamed, so a
reader never sees half a file.

PNGs are decoded with kornia's image backend (``kornia_rs``), which reads 16-bit colour PNGs
(Synthia's depth) that Pillow would silently cut to 8 bits; other files go through imageio.
Pictures for people to look at (colour coding, titles, colour bars) are in :mod:`lsn.viz`.
"""

from __future__ import annotations

import os
import warnings
from io import BytesIO
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import torch

from lsn.errors import InputError, InputTypeError
from lsn.files import atomic_write_bytes

PathLike = str | os.PathLike

#: A KITTI Velodyne ``.bin`` point: x, y, z, reflectance as little-endian float32.
VELODYNE_POINT_BYTES = 16

#: What :func:`read_image` reads, for messages.
IMAGE_FORMATS = ("PNG (8- or 16-bit), JPEG, TIFF, BMP, PPM / PGM and the other formats "
                 "Pillow reads")

#: KITTI's 16-bit PNG maps store ``value * 256``.
PNG_SCALE = 256.0
PNG_MAX = 65535 / PNG_SCALE

#: A 16UC1 depth PNG (ROS, Open3D) stores millimetres: ``Z * 1000``, to 65.535 m.
MM_SCALE = 1000.0
MM_PNG_MAX = 65535 / MM_SCALE


# -- helpers ------------------------------------------------------------------------------
def _existing(path: PathLike) -> Path:
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{str(path)!r} is a folder, expected a file")
    if not path.is_file():
        raise FileNotFoundError(f"file {str(path)!r} does not exist")
    return path


def as_map(x: object, name: str = "map") -> np.ndarray:
    """A single-channel map as an ``(H, W)`` float64 array, from NumPy or torch: leading
    size-1 axes dropped (``(1, H, W)``, ``(1, 1, H, W)``); an error naming ``name`` for any
    other shape, and for what is not numbers (bools, strings, objects). The one map check of
    lsn (files, point clouds, Lidar simulation, the CLI)."""
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    if isinstance(x, (str, bytes)) or x is None:
        raise InputTypeError(f"{name}: expected a map (an array), got {type(x).__name__}")
    try:
        array = np.asarray(x)
    except (TypeError, ValueError) as error:
        raise InputTypeError(f"{name}: expected a map (an array), got {type(x).__name__} "
                             f"({error})") from None
    shape = array.shape
    while array.ndim > 2 and array.shape[0] == 1:
        array = array[0]
    if array.ndim != 2:
        raise InputError(f"{name}: expected a map of shape (H, W), (1, H, W) or (1, 1, H, W), "
                         f"got {tuple(shape)}")
    if array.dtype == np.bool_ or not (np.issubdtype(array.dtype, np.floating)
                                       or np.issubdtype(array.dtype, np.integer)):
        raise InputTypeError(f"{name}: expected numbers, got {array.dtype}")
    return array.astype(np.float64)


def _image_array(x: object, name: str) -> np.ndarray:
    """An image as ``(H, W)`` or ``(H, W, C)``: torch tensors come as (C, H, W) / (1, C, H, W)."""
    if isinstance(x, torch.Tensor):
        t = x.detach().cpu()
        if t.dim() == 4 and t.shape[0] == 1:
            t = t[0]
        if t.dim() != 3 or t.shape[0] not in (1, 3):
            raise InputError(f"{name}: expected a tensor of shape (3, H, W), (1, 3, H, W) or "
                             f"(1, H, W), got {tuple(x.shape)}")
        array = t.permute(1, 2, 0).numpy()
        return array[..., 0] if array.shape[2] == 1 else array
    array = np.asarray(x)
    if array.ndim == 3 and array.shape[2] == 1:
        array = array[..., 0]
    if array.ndim not in (2, 3) or (array.ndim == 3 and array.shape[2] not in (3, 4)):
        raise InputError(f"{name}: expected an array of shape (H, W) or (H, W, 3), got "
                         f"{tuple(array.shape)}")
    return array


def _png_header(path: Path) -> tuple[int, int] | None:
    """(bit depth, colour type) of a PNG file, or None when it is not a PNG."""
    with open(path, "rb") as handle:
        head = handle.read(26)
    if len(head) < 26 or head[:8] != b"\x89PNG\r\n\x1a\n":
        return None
    return head[24], head[25]


def _unreadable_image(path: Path, header: tuple[int, int] | None, error: Exception) -> str:
    """The message for an image file that did not decode: what it looks like, what is read."""
    size = path.stat().st_size
    with open(path, "rb") as handle:
        head = handle.read(8)
    kinds = {b"\x89PNG": "PNG", b"\xff\xd8\xff": "JPEG", b"II*\x00": "TIFF", b"MM\x00*": "TIFF",
             b"BM": "BMP", b"GIF8": "GIF"}
    kind = "PNG" if header is not None else next(
        (name for magic, name in kinds.items() if head.startswith(magic)), None)
    if kind is None:
        return (f"{str(path)!r}: not a readable image: its {size:,} bytes are in no image "
                f"format lsn reads; lsn reads {IMAGE_FORMATS}: give an image file")
    reason = " ".join(str(error).split("\n")[0].split())[:120]
    return (f"{str(path)!r}: not a readable image: a damaged or truncated {kind} file of "
            f"{size:,} bytes{' (' + reason + ')' if reason else ''}; check that it is complete "
            f"(copy it again); lsn reads {IMAGE_FORMATS}")


def read_raw_image(path: PathLike) -> np.ndarray:
    """The pixels of an image file as stored: (H, W) or (H, W, C), uint8 / uint16 / float."""
    path = _existing(path)
    header = _png_header(path)
    try:
        # kornia_rs decodes 8- and 16-bit grey, RGB and RGBA PNGs; palette and sub-byte
        # PNGs go through imageio (Pillow), whose 8-bit output is exact for them.
        if header is not None and header[0] in (8, 16) and header[1] in (0, 2, 6):
            import kornia_rs

            array = np.asarray(kornia_rs.io.read_image(str(path)))
        else:
            with warnings.catch_warnings():  # imageio's plugin probing warns about plugins
                warnings.simplefilter("ignore")
                array = np.asarray(iio.imread(path))
    except Exception as error:  # decoders raise many kinds (OSError, SyntaxError, ...)
        if isinstance(error, PermissionError):
            raise
        raise InputError(_unreadable_image(path, header, error)) from None
    if array.ndim == 3 and array.shape[2] == 1:
        array = array[..., 0]
    return array


def _encode(array: np.ndarray, path: Path) -> bytes:
    """The file's bytes in the format of its suffix (PNG without one). 8- and 16-bit grey,
    RGB and RGBA PNGs by OpenCV (about 10x Pillow's speed at its default level: 15-20 ms
    against 160-320 ms for a KITTI-sized map or image, which ``lsn infer`` writes five of a
    frame), the rest by imageio."""
    suffix = path.suffix.lower() or ".png"
    channels = 1 if array.ndim == 2 else array.shape[2]
    if suffix == ".png" and array.dtype in (np.uint8, np.uint16) and channels in (1, 3, 4):
        import cv2

        if channels > 1:  # OpenCV stores BGR(A)
            array = cv2.cvtColor(np.ascontiguousarray(array),
                                 cv2.COLOR_RGB2BGR if channels == 3 else cv2.COLOR_RGBA2BGRA)
        done, encoded = cv2.imencode(".png", array)
        if done:
            return encoded.tobytes()
    return iio.imwrite("<bytes>", array, extension=suffix)


def _read_uint16_map(path: PathLike, what: str) -> np.ndarray:
    array = read_raw_image(path)
    if array.dtype != np.uint16 or array.ndim != 2:
        channels = 1 if array.ndim == 2 else array.shape[2]
        raise InputError(f"{str(path)!r}: expected a 16-bit single-channel PNG ({what}, value * "
                         f"256, 0 = invalid), got {array.dtype} with {channels} channel(s)")
    return (array.astype(np.float32) / PNG_SCALE).astype(np.float32)


def _checked_map(values: object, name: str) -> np.ndarray:
    """A map to write, ``(H, W)``: finite (0 = invalid), else an error naming ``name``."""
    array = as_map(values, name)
    if not np.isfinite(array).all():
        raise InputError(f"{name}: expected finite values (0 = invalid), got "
                         f"{int((~np.isfinite(array)).sum())} non-finite")
    return array


def _write_uint16_map(path: PathLike, values: object, name: str, unit: str,
                      scale: float = PNG_SCALE, kind: str = "a KITTI 16-bit PNG") -> None:
    """Write ``values`` (``unit``, 0 = invalid) as a 16-bit PNG of ``round(value * scale)``,
    atomically; a value beyond ``65535 / scale`` is an error naming ``kind``."""
    array = _checked_map(values, name)
    lo, hi = (float(array.min()), float(array.max())) if array.size else (0.0, 0.0)
    if lo < 0 or hi > 65535 / scale:
        raise InputError(f"{name}: {kind} holds 0 to {65535 / scale:.3f} {unit}, got "
                         f"[{lo:.4g}, {hi:.4g}]")
    encoded = np.round(array * scale)
    # A positive value below half a step would round to 0 and turn invalid: keep it valid.
    encoded[(array > 0) & (encoded == 0)] = 1
    atomic_write_bytes(path, _encode(encoded.astype(np.uint16), Path(path)))


# -- images ---------------------------------------------------------------------------------
def read_image(path: PathLike) -> np.ndarray:
    """An image file as float32 ``(H, W, 3)`` in [0, 1].

    8-bit files are divided by 255, 16-bit files by 65535; grey images are repeated over
    three channels; an alpha channel is dropped.
    """
    array = read_raw_image(path)
    if array.dtype == np.uint8:
        image = array.astype(np.float32) / 255.0
    elif array.dtype == np.uint16:
        image = array.astype(np.float32) / 65535.0
    elif array.dtype == np.bool_:
        image = array.astype(np.float32)
    else:
        raise InputError(f"{str(path)!r}: expected an 8- or 16-bit image, got {array.dtype}")
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    elif image.shape[2] == 2:  # grey + alpha
        image = np.repeat(image[..., :1], 3, axis=2)
    elif image.shape[2] == 4:
        image = image[..., :3]
    return np.ascontiguousarray(image, dtype=np.float32)


def to_uint8(image: object, name: str = "image") -> np.ndarray:
    """An image as a contiguous uint8 NumPy array, ``(H, W)`` or ``(H, W, C)``.

    Args:
        image: uint8 (kept as it is) or floating point in [0, 1] (rounded to 8 bits); NumPy
            ``(H, W)`` / ``(H, W, 3)`` or a tensor ``(3, H, W)`` / ``(1, 3, H, W)``.
        name: the argument named in errors.

    Raises:
        TypeError / ValueError naming ``name``: another dtype, layout, non-finite values or
        floats outside [0, 1].
    """
    array = _image_array(image, name)
    if array.dtype == np.uint8:
        return np.ascontiguousarray(array)
    if not np.issubdtype(array.dtype, np.floating):
        raise InputTypeError(f"{name}: expected uint8 or floats in [0, 1], got {array.dtype}")
    if not np.isfinite(array).all():
        raise InputError(f"{name}: expected finite values, got "
                         f"{int((~np.isfinite(array)).sum())} non-finite (nan or inf)")
    lo, hi = float(array.min()), float(array.max())
    if lo < 0 or hi > 1:
        raise InputError(f"{name}: expected floats in [0, 1], got [{lo:.4g}, {hi:.4g}]")
    return np.rint(np.asarray(array, dtype=np.float64) * 255.0).astype(np.uint8)


def write_image(path: PathLike, image: object) -> None:
    """Write an 8-bit image, atomically; the format follows the suffix (``.png``, ``.jpg``).

    Args:
        image: uint8 as is, or floating point in [0, 1] (rounded to 8 bits); NumPy
            ``(H, W)`` / ``(H, W, 3)`` or a tensor ``(3, H, W)`` / ``(1, 3, H, W)``.
    """
    array = _image_array(image, "image")
    if array.dtype != np.uint8:
        array = np.asarray(array, dtype=np.float64)
        if not np.isfinite(array).all():
            raise InputError("image: expected finite values, got nan or inf")
        lo, hi = float(array.min()), float(array.max())
        if lo < 0 or hi > 1:
            raise InputError(f"image: expected uint8 or floats in [0, 1], got [{lo:.4g}, {hi:.4g}]")
        array = np.round(array * 255.0).astype(np.uint8)
    atomic_write_bytes(path, _encode(array, Path(path)))


# -- disparity and depth PNGs -------------------------------------------------------------------
def read_disparity_png(path: PathLike) -> np.ndarray:
    """A KITTI disparity PNG as float32 ``(H, W)`` pixels, 0 = invalid."""
    return _read_uint16_map(path, "disparity")


def write_disparity_png(path: PathLike, disparity: object) -> None:
    """Write a disparity map (pixels, 0 = invalid) as a KITTI 16-bit PNG, atomically.

    Values are stored as ``round(D * 256)``; a positive disparity below 1/512 px is stored
    as 1 so it stays valid. Accepts NumPy ``(H, W)`` or a tensor ``(1, H, W)``/``(1, 1, H, W)``.
    """
    _write_uint16_map(path, disparity, "disparity", "px")


def read_depth_png(path: PathLike) -> np.ndarray:
    """A KITTI depth PNG (depth completion's ``velodyne_raw`` / ``groundtruth``) as float32
    ``(H, W)`` metres, 0 = invalid."""
    return _read_uint16_map(path, "depth")


def write_depth_png(path: PathLike, depth: object) -> None:
    """Write a depth map (metres, 0 = invalid) as a KITTI 16-bit depth PNG, atomically."""
    _write_uint16_map(path, depth, "depth", "m")


def write_depth_mm_png(path: PathLike, depth: object) -> None:
    """Write a depth map (NumPy ``(H, W)`` or a tensor ``(1, H, W)`` / ``(1, 1, H, W)``,
    metres, 0 = invalid) as a 16UC1 PNG of millimetres, ROS's (REP 118) and Open3D's depth
    image, atomically: ``round(Z * 1000)``, 0 = invalid, a positive depth below 0.5 mm stored
    as 1; it holds 0 to :data:`MM_PNG_MAX` (65.535 m): a farther depth is an error (write it
    as 0)."""
    _write_uint16_map(path, depth, "depth", "m", MM_SCALE, "a 16UC1 millimetre PNG")


def write_depth_tiff(path: PathLike, depth: object) -> None:
    """Write a depth map (NumPy ``(H, W)`` or a tensor ``(1, H, W)`` / ``(1, 1, H, W)``,
    metres, 0 = invalid) as a 32FC1 TIFF of metres, atomically: float32, an invalid pixel
    stored as NaN (REP 118's "no value" for float depth). Readers: OpenCV's
    ``cv2.imread(path, cv2.IMREAD_UNCHANGED)``, ``imageio``, ``tifffile``."""
    array = _checked_map(depth, "depth")
    if array.size and float(array.min()) < 0:
        raise InputError(f"depth: expected metres >= 0 (0 = invalid), got {float(array.min()):.4g}")
    stored = np.where(array > 0, array, np.nan).astype(np.float32)
    atomic_write_bytes(path, _encode(stored, Path(path)))


CONFIDENCE_PNG_SCALE = 65535
"""A confidence c in [0, 1] is stored in a 16-bit PNG as ``round(c * 65535)``."""


def read_confidence_png(path: PathLike) -> np.ndarray:
    """A confidence PNG (:func:`write_confidence_png`) as float32 ``(H, W)`` in [0, 1]."""
    array = read_raw_image(path)
    if array.dtype != np.uint16 or array.ndim != 2:
        channels = 1 if array.ndim == 2 else array.shape[2]
        raise InputError(f"{str(path)!r}: expected a 16-bit single-channel confidence PNG "
                         f"(c * {CONFIDENCE_PNG_SCALE}), got {array.dtype} with {channels} "
                         "channel(s)")
    return (array.astype(np.float64) / CONFIDENCE_PNG_SCALE).astype(np.float32)


def write_confidence_png(path: PathLike, confidence: object) -> None:
    """Write a confidence map in [0, 1] (NumPy ``(H, W)`` or a tensor ``(1, H, W)`` /
    ``(1, 1, H, W)``) as a 16-bit grey PNG of ``round(c * 65535)``, atomically."""
    array = as_map(confidence, "confidence").astype(np.float64)
    if not np.isfinite(array).all() or (array.size and not 0 <= array.min() <= array.max() <= 1):
        raise InputError("confidence: expected finite values in [0, 1]")
    encoded = np.round(array * CONFIDENCE_PNG_SCALE).astype(np.uint16)
    atomic_write_bytes(path, _encode(encoded, Path(path)))


# -- PFM -----------------------------------------------------------------------------------
def read_pfm(path: PathLike) -> np.ndarray:
    """A PFM file as float32 ``(H, W)`` (``Pf``) or ``(H, W, 3)`` (``PF``), top row first.

    Values are returned as stored (Middlebury's ``inf`` for unknown stays ``inf``).
    """
    data = _existing(path).read_bytes()
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < 4:
        while pos < len(data) and data[pos:pos + 1].isspace():
            pos += 1
        start = pos
        while pos < len(data) and not data[pos:pos + 1].isspace():
            pos += 1
        if start == pos:
            raise InputError(f"{str(path)!r}: truncated PFM header")
        tokens.append(data[start:pos])
    pos += 1  # the single whitespace character that ends the header
    kind = tokens[0]
    if kind not in (b"PF", b"Pf"):
        raise InputError(f"{str(path)!r}: expected a PFM file starting with 'PF' or 'Pf', got "
                         f"{kind[:8]!r}")
    try:
        width, height, scale = int(tokens[1]), int(tokens[2]), float(tokens[3])
    except ValueError as error:
        raise InputError(f"{str(path)!r}: malformed PFM header {b' '.join(tokens)!r}") from error
    channels = 3 if kind == b"PF" else 1
    count = width * height * channels
    dtype = np.dtype("<f4") if scale < 0 else np.dtype(">f4")
    if len(data) - pos < count * 4:
        raise InputError(f"{str(path)!r}: expected {count * 4} bytes of PFM data for "
                         f"{width} x {height} x {channels}, got {len(data) - pos}")
    values = np.frombuffer(data, dtype=dtype, count=count, offset=pos)
    shape = (height, width, 3) if channels == 3 else (height, width)
    return np.ascontiguousarray(values.reshape(shape)[::-1], dtype=np.float32)


def write_pfm(path: PathLike, array: object, scale: float = 1.0) -> None:
    """Write float32 ``(H, W)`` or ``(H, W, 3)`` (or a ``(1, H, W)`` tensor) as PFM, atomically.

    Little-endian; ``scale`` is stored as the header's magnitude (readers ignore it here).
    """
    if isinstance(array, torch.Tensor):
        values = as_map(array, "array")
    else:
        values = np.asarray(array, dtype=np.float64)
        if values.ndim == 3 and values.shape[2] == 1:
            values = values[..., 0]
    if values.ndim not in (2, 3) or (values.ndim == 3 and values.shape[2] != 3):
        raise InputError(f"array: expected shape (H, W) or (H, W, 3), got {tuple(values.shape)}")
    if not scale > 0:
        raise InputError(f"scale: expected a positive number, got {scale}")
    kind = b"PF" if values.ndim == 3 else b"Pf"
    height, width = values.shape[:2]
    header = kind + f"\n{width} {height}\n{-float(scale):g}\n".encode()
    body = np.ascontiguousarray(values[::-1], dtype="<f4").tobytes()
    atomic_write_bytes(path, header + body)


# -- point clouds ------------------------------------------------------------------------------
#: The most a Lidar's point may be away, m (no Lidar reaches 1 km), and the least a non-zero
#: coordinate may be (1e-10 m: what the low half of a float64 read as a float32 gives).
LIDAR_RANGE = 1000.0
LEAST_COORDINATE = 1e-10
#: The share of a scan's points that may fail a test of :func:`_implausible` (stray returns).
STRAY_SHARE = 0.01
#: Another layout reads a scan whose reflectance is negative when its consecutive points are
#: at most this share as far apart (a Lidar writes its points in scan order, neighbours one
#: after the other; read in the wrong layout, x, y and z change places from row to row).
ORDER_GAIN = 0.5
NEGATIVE_REFLECTANCE = "with a negative reflectance"

#: Layouts a ``.bin`` scan is written in by mistake: name -> (dtype, values a point).
BIN_LAYOUTS = {"float64 rows of 4": ("<f8", 4), "float32 rows of 3": ("<f4", 3),
               "float64 rows of 3": ("<f8", 3)}


def _implausible(points: np.ndarray) -> str | None:
    """What makes ``points`` (N, 3|4) no Lidar scan ("37% of the points NaN or inf"), or None
    when each test fails for at most :data:`STRAY_SHARE` of them: finite, within
    :data:`LIDAR_RANGE`, no coordinate a tiny non-zero, and a reflectance >= 0 (KITTI's is in
    [0, 1], other Lidars' intensities in 0-255 or more: never negative)."""
    values = points.astype(np.float64)
    xyz = values[:, :3]
    with np.errstate(invalid="ignore", over="ignore"):
        tests = {"NaN or inf": ~np.isfinite(values).all(axis=1),
                 f"beyond {LIDAR_RANGE:g} m": (np.abs(xyz) > LIDAR_RANGE).any(axis=1),
                 f"with a coordinate of 0 to {LEAST_COORDINATE:g} m": (
                     (xyz != 0) & (np.abs(xyz) < LEAST_COORDINATE)).any(axis=1)}
        if values.shape[1] == 4:
            tests[NEGATIVE_REFLECTANCE] = values[:, 3] < 0
    for what, failed in tests.items():
        if failed.mean() > STRAY_SHARE:
            return f"{failed.mean():.0%} of the points {what}"
    return None


def _step(points: np.ndarray) -> float:
    """The median distance between consecutive points of ``points`` (N, 3|4), m."""
    return float(np.median(np.abs(np.diff(points[:, :3].astype(np.float64), axis=0)).sum(1)))


def _refuse_implausible_scan(path: Path, points: np.ndarray) -> None:
    """An InputError when the float32 rows of 4 of the ``.bin`` at ``path`` are no Lidar scan,
    naming the layouts of :data:`BIN_LAYOUTS` that read it as one (:func:`_implausible`). A
    negative reflectance alone is let through unless another layout reads the points in scan
    order (:data:`ORDER_GAIN`): an unordered or made-up scan can have one."""
    wrong = _implausible(points)
    if wrong is None:
        return
    raw, fits = points.tobytes(), []
    for name, (dtype, width) in BIN_LAYOUTS.items():
        if len(raw) % (np.dtype(dtype).itemsize * width):
            continue
        other = np.frombuffer(raw, dtype=dtype).reshape(-1, width)
        if _implausible(other) is None and (not wrong.endswith(NEGATIVE_REFLECTANCE)
                                            or _step(other) <= ORDER_GAIN * _step(points)):
            fits.append(name)
    if wrong.endswith(NEGATIVE_REFLECTANCE) and not fits:
        return
    guess = (f"it reads as a scan in {' or '.join(fits)}: convert it to float32 rows of 4 "
             "(or save an N x 3 array as .npy)" if fits else
             "it is probably no Lidar scan")
    raise InputError(f"{str(path)!r}: expected KITTI Velodyne float32 rows of 4 (x, y, z m, "
                     f"reflectance), got {wrong} read that way; {guess}")


def read_points(path: PathLike) -> np.ndarray:
    """A point cloud as float32 ``(N, 4)`` (x, y, z metres, reflectance) or ``(N, 3)``.

    ``.bin``: KITTI Velodyne format, float32 rows of 4; a file that reads as no scan that way
    (:func:`_implausible`) is refused, naming the layout it reads as. ``.txt``: rows of 3 or 4
    numbers (KITTI raw's text scans). ``.npy``: an N x 3 or N x 4 array.
    ``.pcd``, ``.ply``, ``.las``, ``.laz``: :mod:`lsn.lidar_files` (optional extras).
    """
    path = _existing(path)
    from lsn.lidar_files import SUFFIXES, read_scan

    if path.suffix.lower() in SUFFIXES:
        return read_scan(path)
    if path.suffix.lower() == ".npy":
        points = np.load(path, allow_pickle=False)
    elif path.suffix.lower() == ".txt":  # KITTI raw's velodyne_points as text: x y z r rows
        try:
            points = np.loadtxt(path, dtype=np.float32, ndmin=2)
        except ValueError as error:
            raise InputError(f"{str(path)!r}: expected text rows of 3 or 4 numbers (x, y, z "
                             f"m[, reflectance]), got {' '.join(str(error).split())}") from None
    else:
        size = path.stat().st_size
        if size % VELODYNE_POINT_BYTES:
            raise InputError(
                f"{str(path)!r}: expected KITTI Velodyne float32 rows of 4 (x, y, z, "
                f"reflectance: {VELODYNE_POINT_BYTES} bytes a point), got {size:,} bytes, not a "
                f"multiple of {VELODYNE_POINT_BYTES} ({size // VELODYNE_POINT_BYTES:,} points and "
                f"{size % VELODYNE_POINT_BYTES} byte(s) over): the file is probably truncated (an "
                "interrupted copy or download); copy it again"
                + ("" if size % 12 else " (or it holds rows of 3, x, y, z: write those as .npy)"))
        points = np.fromfile(path, dtype="<f4").reshape(-1, 4)
        _refuse_implausible_scan(path, points)
    if points.ndim != 2 or points.shape[1] not in (3, 4):
        raise InputError(f"{str(path)!r}: expected points of shape (N, 3) or (N, 4), got "
                         f"{tuple(points.shape)}")
    return np.ascontiguousarray(points, dtype=np.float32)


def write_points(path: PathLike, points: object) -> None:
    """Write ``(N, 4)`` points as KITTI ``.bin`` (float32), or any ``(N, 3|4)`` as ``.npy``."""
    if isinstance(points, torch.Tensor):
        points = points.detach().cpu().numpy()
    array = np.asarray(points, dtype=np.float32)
    if array.ndim != 2 or array.shape[1] not in (3, 4):
        raise InputError(f"points: expected shape (N, 3) or (N, 4), got {tuple(array.shape)}")
    path = Path(path)
    if path.suffix.lower() == ".npy":
        buffer = BytesIO()
        np.save(buffer, array, allow_pickle=False)
        atomic_write_bytes(path, buffer.getvalue())
        return
    if array.shape[1] != 4:
        raise InputError(f"points: a KITTI .bin file holds (N, 4) rows, got {tuple(array.shape)}; "
                         "write .npy for N x 3")
    atomic_write_bytes(path, array.astype("<f4").tobytes())

