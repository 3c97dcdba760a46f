"""Decoding the ROS messages of a stereo-Lidar recording into lsn's arrays.

- ``sensor_msgs/Image`` (``rgb8``, ``bgr8``, ``rgba8``, ``bgra8``, ``mono8``, ``mono16``,
  ``8UC1``, ``8UC3``, ``16UC1``, the ``bayer_*8`` patterns) and ``CompressedImage`` (JPEG,
  PNG: OpenCV decodes) -> float32 (H, W, 3) RGB in [0, 1], what ``lsn infer`` reads from files;
- ``sensor_msgs/PointCloud2`` -> float32 (N, 4) x, y, z (m) and intensity, or (N, 3) without
  an intensity field; points with a non-finite coordinate (an organised cloud's empty cells)
  dropped (:func:`lsn.lidar_files.assemble`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lsn.errors import InputError

POINT_FIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
"""``sensor_msgs/PointField`` datatype -> NumPy type code."""

# OpenCV names its Bayer codes by the second row's pattern: ROS's rggb is OpenCV's BayerBG
BAYER = {"bayer_rggb8": "COLOR_BayerBG2RGB", "bayer_bggr8": "COLOR_BayerRG2RGB",
             "bayer_gbrg8": "COLOR_BayerGR2RGB", "bayer_grbg8": "COLOR_BayerGB2RGB"}


def _data(msg: Any) -> np.ndarray:
    """A message's ``data`` as uint8 bytes (rosbags gives an array; a list or bytes also do)."""
    data = msg.data if isinstance(msg.data, np.ndarray) else bytes(msg.data)
    return np.frombuffer(data, np.uint8)


def _rgb(image: np.ndarray, scale: float) -> np.ndarray:
    image = image.astype(np.float32) / scale
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    return np.ascontiguousarray(image)


def decode_image(msg: Any, topic: str = "image") -> np.ndarray:
    """A ``sensor_msgs/Image`` as float32 (H, W, 3) RGB in [0, 1]."""
    import cv2

    encoding = str(msg.encoding).lower()
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    data = _data(msg)
    channels = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1, "8uc1": 1, "8uc3": 3,
                "mono16": 1, "16uc1": 1, **{k: 1 for k in BAYER}}.get(encoding)
    if channels is None:
        raise InputError(f"{topic}: image encoding {msg.encoding!r} is not read; expected one of "
                         f"rgb8, bgr8, rgba8, bgra8, mono8, mono16, 8UC1, 8UC3, 16UC1, "
                         f"{', '.join(BAYER)}")
    depth = 2 if encoding in ("mono16", "16uc1") else 1
    if data.size < height * step or step < width * channels * depth:
        raise InputError(f"{topic}: image data of {data.size} bytes, expected {height} rows of "
                         f"step {step} >= {width * channels * depth}")
    rows = data[:height * step].reshape(height, step)[:, :width * channels * depth]
    if depth == 2:
        pixels = rows.copy().view(">u2" if msg.is_bigendian else "<u2").reshape(height, width)
        return _rgb(pixels, 65535.0)
    pixels = rows.reshape(height, width, channels) if channels > 1 else rows.reshape(height,
                                                                                   width)
    if encoding in BAYER:
        return _rgb(cv2.cvtColor(np.ascontiguousarray(pixels), getattr(cv2, BAYER[encoding])),
                    255.0)
    if encoding in ("bgr8", "8uc3"):
        pixels = pixels[..., ::-1]
    elif encoding == "bgra8":
        pixels = pixels[..., 2::-1]
    elif encoding == "rgba8":
        pixels = pixels[..., :3]
    return _rgb(pixels, 255.0)


def decode_compressed(msg: Any, topic: str = "image") -> np.ndarray:
    """A ``sensor_msgs/CompressedImage`` (JPEG, PNG) as float32 (H, W, 3) RGB in [0, 1]."""
    import cv2

    buffer = _data(msg)
    image = cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InputError(f"{topic}: cannot decode the compressed image (format "
                         f"{msg.format!r}, {buffer.size} bytes)")
    scale = 65535.0 if image.dtype == np.uint16 else 255.0
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2RGB if image.shape[2] == 4 else
                             cv2.COLOR_BGR2RGB)
    return _rgb(image, scale)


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
