"""Decoding the ROS messages of a stereo-Lidar recording into lsn's arrays.

- ``sensor_msgs/Image``, every colour and grey encoding cv_bridge names (``rgb8``, ``bgr8``,
  ``rgba8``, ``bgra8``, ``mono8``, ``mono16``, ``rgb16``, ``bgr16``, ``rgba16``, ``bgra16``,
  the 8- and 16-bit ``bayer_*`` patterns, ``yuv422`` / ``uyvy``, ``yuyv``, ``nv12``,
  ``nv21``; and ``8UC1``, ``8UC3`` (BGR, OpenCV's order), ``16UC1`` as grey), decoded by
  ``rosbags-image`` (``pip install 'lsn[ros]'``), and ``CompressedImage`` (JPEG, PNG of 8 or
  16 bits: OpenCV decodes) -> (H, W, 3) RGB, uint8 or uint16 as recorded; :func:`to_unit`
  scales a pair to the float32 [0, 1] that ``lsn infer`` reads from files, a 16-bit pair by
  its bit depth (a 12-bit camera's 0..4095 fills [0, 1], not [0, 1/16]);
- ``sensor_msgs/PointCloud2`` -> float32 (N, 4) x, y, z (m) and intensity, or (N, 3) without
  an intensity field; points with a non-finite coordinate (an organised cloud's empty cells)
  dropped (:func:`lsn.lidar_files.assemble`). Parsed here with one NumPy structured dtype,
  not ``pypcd4.PointCloud.from_msg``: that one ignores ``is_bigendian`` (a big-endian cloud
  reads as garbage), ``row_step`` (a cloud with padded rows is refused) and needs the fields
  listed in offset order.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

from lsn.errors import InputError, size_text

POINT_FIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
"""``sensor_msgs/PointField`` datatype -> NumPy type code."""

GENERIC_ENCODINGS = {"8uc1": "mono8", "8uc3": "bgr8", "16uc1": "mono16"}
"""Encodings without a colour order, read as the cv_bridge encoding named."""


def _data(msg: Any) -> np.ndarray:
    """A message's ``data`` as uint8 bytes (rosbags gives an array; a list or bytes also do)."""
    data = msg.data if isinstance(msg.data, np.ndarray) else bytes(msg.data)
    return np.frombuffer(data, np.uint8)


def _rosbags_image():
    try:
        import rosbags.image.image as image
    except ImportError:
        raise InputError("bag: decoding sensor_msgs/Image needs rosbags-image: pip install "
                         "'lsn[ros]'") from None
    return image


def _rgb(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) of a grey (H, W) or (H, W, 1) image, contiguous."""
    if image.ndim == 2:
        image = image[..., None]
    return np.ascontiguousarray(np.broadcast_to(image, image.shape[:2] + (3,))
                                if image.shape[2] == 1 else image)


def decode_image(msg: Any, topic: str = "image") -> np.ndarray:
    """A ``sensor_msgs/Image`` as (H, W, 3) RGB: uint8 for 8-bit encodings, uint16 (the
    recorded values, unscaled) for 16-bit ones. Rows longer than the pixels (``step``) are
    cut to them first: rosbags-image reads the data as if unpadded."""
    image = _rosbags_image()
    encoding = str(msg.encoding).lower()
    encoding = GENERIC_ENCODINGS.get(encoding, encoding)
    readable = ", ".join(sorted(image.ENCODINGMAP)) + ", 8UC1, 8UC3, 16UC1"
    if encoding not in image.ENCODINGMAP:
        raise InputError(f"{topic}: image encoding {msg.encoding!r} is not read; expected one "
                         f"of {readable}")
    bits, _, dtype, channels = image.ENCODINGMAP[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    row = width * channels * np.dtype(dtype).itemsize
    data = _data(msg)
    if step < row or data.size < height * step:
        raise InputError(f"{topic}: image data of {data.size} bytes, expected {height} rows of "
                         f"step {step} >= {row} bytes ({width} px of {msg.encoding})")
    rows = data[:height * step].reshape(height, step)[:, :row]
    tight = SimpleNamespace(encoding=encoding, height=height, width=width, step=row,
                            is_bigendian=bool(msg.is_bigendian), data=rows.tobytes())
    try:
        pixels = image.image_to_cvimage(tight, "rgb16" if bits == 16 else "rgb8")
    except Exception as error:  # rosbags-image's and OpenCV's errors for a malformed image
        raise InputError(f"{topic}: cannot decode the {msg.encoding!r} image of "
                         f"{size_text(height, width)} ({type(error).__name__}: {error})"
                         ) from None
    return _rgb(pixels)


def decode_compressed(msg: Any, topic: str = "image") -> np.ndarray:
    """A ``sensor_msgs/CompressedImage`` (JPEG, PNG) as (H, W, 3) RGB, uint8 or uint16 as
    the file holds it (OpenCV's ``imdecode`` unchanged: rosbags-image's decoder cuts a 16-bit
    PNG to 8 bits)."""
    import cv2

    buffer = _data(msg)
    image = cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED)
    if image is None or image.dtype not in (np.uint8, np.uint16):
        raise InputError(f"{topic}: cannot decode the compressed image (format "
                         f"{msg.format!r}, {buffer.size} bytes) as 8- or 16-bit JPEG or PNG")
    if image.ndim == 3 and image.shape[2] in (3, 4):
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2RGB if image.shape[2] == 4 else
                             cv2.COLOR_BGR2RGB)
    return _rgb(image)


def to_unit(images: list[np.ndarray], bit_depth: int | None = None,
            names: tuple[str, ...] = ("left", "right")) -> tuple[list[np.ndarray], int | None]:
    """The images of one frame (uint8 or uint16 (H, W, 3), as decoded) as float32 (H, W, 3)
    in [0, 1], and the bits the 16-bit ones were scaled by.

    uint8 images are divided by 255. uint16 images are divided by ``2**bits - 1``, one
    ``bits`` for all of them (a pair keeps its images' relative brightness): ``bit_depth``
    (1..16) where given, else the fewest bits, 8 at least, that hold their largest value (a
    12-bit camera's 4095: 12; divided by 65535 such a camera's image would keep 16 of the 256
    grey levels of an 8-bit one). ``names``, one per image, name them in errors.

    Returns:
        ``([float32 (H, W, 3)], bits)``, ``bits`` None where no image is 16-bit.

    Raises:
        InputError naming ``bit_depth`` (not 1..16, or a value above ``2**bit_depth - 1``)
        or the image (neither uint8 nor uint16).
    """
    if bit_depth is not None and (isinstance(bit_depth, bool) or not isinstance(
            bit_depth, (int, np.integer)) or not 1 <= bit_depth <= 16):
        raise InputError(f"bit_depth: expected the camera's bits, 1 to 16, got {bit_depth!r}")
    largest = {}
    for name, image in zip(names, images, strict=True):
        if image.dtype not in (np.uint8, np.uint16):
            raise InputError(f"{name}: expected a uint8 or uint16 image, got {image.dtype}")
        if image.dtype == np.uint16:
            largest[name] = int(image.max(initial=0))
    bits = None
    if largest and bit_depth is None:
        bits = max(8, max(largest.values()).bit_length())
    elif largest:
        bits = int(bit_depth)
        over = [f"{value} in {name}" for name, value in largest.items() if value >> bits]
        if over:
            raise InputError(f"bit_depth: {bits}-bit images hold 0 to {(1 << bits) - 1}, got "
                             f"{', '.join(over)}: give the camera's bit depth (or none, to take "
                             "it from the images)")
    return [image.astype(np.float32) / np.float32(255 if image.dtype == np.uint8
                                                  else (1 << bits) - 1)
            for image in images], bits


def decode_pointcloud2(msg: Any, topic: str = "points") -> np.ndarray:
    """A ``sensor_msgs/PointCloud2`` as float32 (N, 4) or (N, 3) (see the module)."""
    from lsn.lidar_files import assemble, intensity_field

    fields = {f.name: f for f in msg.fields}
    if not {"x", "y", "z"} <= set(fields):
        raise InputError(f"{topic}: a PointCloud2 without x, y, z fields (it has "
                         f"{sorted(fields)})")
    intensity = intensity_field(fields)
    names = ["x", "y", "z"] + ([intensity] if intensity else [])
    order = ">" if msg.is_bigendian else "<"
    for name in names:
        if fields[name].datatype not in POINT_FIELD_TYPES:
            raise InputError(f"{topic}: field {name!r} has PointField datatype "
                             f"{fields[name].datatype}, expected 1-8")
    dtype = np.dtype({"names": names,
                      "formats": [order + POINT_FIELD_TYPES[fields[n].datatype] for n in names],
                      "offsets": [int(fields[n].offset) for n in names],
                      "itemsize": int(msg.point_step)})
    data = _data(msg)
    height, width, row_step = int(msg.height), int(msg.width), int(msg.row_step)
    if data.size < height * row_step or row_step < width * int(msg.point_step):
        raise InputError(f"{topic}: PointCloud2 data of {data.size} bytes, expected {height} rows "
                         f"of {row_step} >= {width} x {msg.point_step}")
    rows = data[:height * row_step].reshape(height, row_step)[:, :width * int(msg.point_step)]
    points = np.ascontiguousarray(rows).view(dtype).reshape(-1)
    xyz = np.column_stack([points[a].astype(np.float64) for a in "xyz"])
    return assemble(topic, xyz, points[intensity] if intensity else None)
