"""A :class:`~lsn.rig.rig.Rig` from the files rigs are calibrated into.

:func:`read_rig` reads

- an **OpenCV** ``cv2.FileStorage`` file (YAML, XML or JSON) as a stereo calibration script
  writes it: ``K1``, ``D1``, ``K2``, ``D2``, ``R``, ``T`` (``x_r = R x_l + T``, the unit of
  ``T`` is the file's; lsn assumes metres), the raw size as ``image_width`` and
  ``image_height`` (or ``image_size`` / ``imageSize`` as OpenCV's (W, H)), and optionally
  ``T_lidar_to_left`` (4 x 4 or 3 x 4) and the rectification asked for (``alpha``,
  ``rectified_width`` and ``rectified_height``, ``rectified_camera`` [f, cx, cy], ``R1`` and
  ``R2``: :class:`~lsn.rig.rig.Rig`'s options), and for a ``cv2.fisheye`` calibration
  ``distortion_model: fisheye`` (or OpenCV's calibration sample's ``fisheye_model: 1``).
  :func:`write_rig` writes this format.
- a **Kalibr** camchain (``camchain.yaml``: ``cam0``, ``cam1`` with ``camera_model:
  pinhole``, ``intrinsics`` [fu, fv, pu, pv], ``distortion_model`` ``radtan`` or
  ``equidistant``, ``distortion_coeffs``, ``resolution`` [W, H] and ``cam1.T_cn_cnm1``, the
  transform from cam0 to cam1).
- a pair of **ROS** ``sensor_msgs/CameraInfo`` YAMLs (``camera_calibration``'s
  ``left.yaml`` and ``right.yaml``: ``distortion_model``, ``camera_matrix``,
  ``distortion_coefficients``, ``rectification_matrix`` R1 / R2, ``projection_matrix`` P1 /
  P2 with ``P2[0, 3] = -f B``): the stereo R, T are those of the rectification,
  ``R = R2^T R1``, ``T = -R2^T (B, 0, 0)``, and the rectification (R1, R2, f, cx, cy) is
  ROS's own, so the images match ``stereo_image_proc``'s. :func:`ros_rig` reads the same
  fields from two messages of a recording (:mod:`lsn.recordings.calibration`).

The distortion models are OpenCV's two (:data:`DISTORTION_MODELS`): ``plumb_bob``,
``rational_polynomial`` and ``radtan`` are ``cv2``'s radial-tangential model,
``equidistant`` and ``fisheye`` are ``cv2.fisheye``'s; any other (``fov``, Kalibr's ``omni``
camera, ...) is refused by name.

Kalibr's and ROS's files are plain YAML that OpenCV's reader refuses (block sequences at the
key's indentation): they need PyYAML, an optional extra (``pip install 'lsn[rig]'``).

A Lidar extrinsic (``lidar=``) is a 4 x 4 (or 3 x 4) array, a text file of 12 or 16
numbers, KITTI's ``calib_velo_to_cam.txt`` (``R:``, ``T:``), or a key ``T_lidar_to_left`` of
the rig file; it maps Lidar points to the physical (unrectified) left camera's frame, the one
of ``K1``, metres. KITTI's file maps to KITTI's camera 0 instead: it is composed with the
``calib_cam_to_cam.txt`` beside it (:func:`read_extrinsic`).
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from lsn.errors import InputError
from lsn.rig.rig import Rig

PathLike = str | os.PathLike

RIG_FORMATS = ("an OpenCV FileStorage file (K1, D1, K2, D2, R, T, image_width, image_height)",
               "a Kalibr camchain (cam0, cam1 with T_cn_cnm1)",
               "a ROS CameraInfo YAML with right= the right camera's")

#: The distortion model names of the files (ROS CameraInfo's, Kalibr's, an OpenCV file's
#: ``distortion_model``) -> the :class:`~lsn.rig.rig.Rig`'s ``model``.
DISTORTION_MODELS = {"plumb_bob": "pinhole", "rational_polynomial": "pinhole",
                     "radtan": "pinhole", "none": "pinhole", "equidistant": "fisheye",
                     "fisheye": "fisheye"}


def _yaml(path: Path) -> dict:
    try:
        import yaml
    except ImportError:
        raise InputError(f"rig: {str(path)!r} is plain YAML (Kalibr or ROS), which needs PyYAML: "
                         f"pip install 'lsn[rig]'") from None
    try:
        with open(path) as handle:
            text = handle.read()
        # OpenCV's "%YAML:1.0" header is not YAML 1.1's directive
        found = yaml.safe_load(text.replace("%YAML:1.0", "%YAML 1.1", 1))
    except yaml.YAMLError as error:
        raise InputError(f"rig: {str(path)!r} is not readable YAML ({error})") from None
    if not isinstance(found, dict):
        raise InputError(f"rig: {str(path)!r}: expected a mapping at the top, got "
                         f"{type(found).__name__}")
    return found


def _opencv(path: Path) -> dict[str, Any] | None:
    """The file's top-level numbers by OpenCV's reader, or None where it cannot parse it."""
    import cv2

    try:
        storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError):
        return None
    try:
        if not storage.isOpened():
            return None
        root = storage.root()
        out: dict[str, Any] = {}
        for key in root.keys():
            node = root.getNode(key)
            if node.isMap():
                mat = node.mat()  # an !!opencv-matrix; another mapping is not a number
                if mat is not None:
                    out[key] = mat
            elif node.isSeq():
                out[key] = [node.at(i).real() for i in range(node.size())]
            elif node.isReal() or node.isInt():
                out[key] = node.real()
            elif node.isString():
                out[key] = node.string()
        return out
    except cv2.error:  # parsed, but not OpenCV's kind of file (a ROS CameraInfo's mappings)
        return None
    finally:
        storage.release()


def _key(mapping: Any, key: str, where: str, expected: str) -> Any:
    """``mapping[key]``; a mapping without it is refused naming the key, ``where`` it was
    looked for (``rig: 'left.yaml'``) and ``expected`` (the format's fields)."""
    if not isinstance(mapping, dict) or key not in mapping:
        raise InputError(f"{where} lacks {key}; expected {expected}")
    return mapping[key]


#: A ROS CameraInfo's and a Kalibr camchain's fields, for messages.
ROS_FIELDS = ("a ROS CameraInfo (image_width, image_height, camera_matrix, "
              "distortion_coefficients, rectification_matrix, projection_matrix)")
KALIBR_FIELDS = "a Kalibr camchain camera (intrinsics [fu, fv, pu, pv], resolution [W, H])"


def _data_of(value: Any) -> Any:
    """The numbers of a ROS-style ``{rows, cols, data}`` (or ``value`` itself, a list)."""
    return value.get("data") if isinstance(value, dict) else value


def _matrix_of(value: Any, rows: int, cols: int, name: str) -> np.ndarray:
    """A ROS-style ``{rows, cols, data}`` or a nested list as a (rows, cols) array."""
    array = np.asarray(_data_of(value), np.float64)
    if array.size != rows * cols:
        raise InputError(f"{name}: expected {rows} x {cols} numbers, got {array.size}")
    return array.reshape(rows, cols)


def _model_of(name: Any, where: str) -> str:
    """The Rig's model of a file's distortion model ``name``; ``where`` names the field."""
    model = DISTORTION_MODELS.get(str(name).lower())
    if model is None:
        raise InputError(f"{where}: expected a distortion model of OpenCV's "
                         f"({', '.join(DISTORTION_MODELS)}), got {name!r}")
    return model


def _pair_model(left: Any, right: Any, where_left: str, where_right: str) -> str:
    """The one model of two cameras' distortion model names (the Rig rectifies both with one
    model)."""
    model = _model_of(left, where_left)
    if _model_of(right, where_right) != model:
        raise InputError(f"{where_right}: expected the left camera's model ({left!r}: OpenCV "
                         f"rectifies a pair with one model), got {right!r}")
    return model


#: What a Lidar extrinsic must map to, for messages.
EXTRINSIC_FRAME = ("the Lidar -> the rig's left camera transform (to the physical, "
                   "unrectified camera of K1, m)")


def _kitti_velo_to_left(path: Path, keys: dict[str, np.ndarray], K_left: Any) -> np.ndarray:
    """KITTI's ``calib_velo_to_cam.txt`` (Lidar -> KITTI's unrectified camera 0) composed with
    the ``calib_cam_to_cam.txt`` beside it into the (4, 4) Lidar -> camera ``i`` transform, m,
    where camera ``i`` is the one whose ``K_0i`` is ``K_left`` (within 1 px): through KITTI's
    rectified camera 0 (``R_rect_00``), the rectified camera ``i`` (the offset in
    ``P_rect_0i``) and back to the physical camera ``i`` (``R_0i R_rect_00^T``), so the
    rectified scan is where KITTI's own ``P_rect_0i R_rect_00`` puts it."""
    from lsn.data.calibration import _take, parse_calibration_text

    velo = np.eye(4)
    velo[:3, :3], velo[:3, 3] = _take(keys, "R", (3, 3), path), _take(keys, "T", (1, 3), path)
    cam_to_cam = path.parent / "calib_cam_to_cam.txt"
    if not cam_to_cam.is_file():
        raise InputError(f"lidar: {str(path)!r} is KITTI's calib_velo_to_cam.txt (R:, T:), "
                         f"which maps the Lidar to KITTI's camera 0, not to the rig's left "
                         f"camera: expected KITTI's calib_cam_to_cam.txt beside it to compose "
                         f"the two, got none in {str(path.parent)!r}; or give "
                         f"{EXTRINSIC_FRAME} as 12 or 16 numbers")
    cam = parse_calibration_text(cam_to_cam)
    K = None if K_left is None else np.asarray(K_left, np.float64).reshape(3, 3)
    found = [i for i in range(4) if K is not None and f"K_0{i}" in cam
             and np.abs(_take(cam, f"K_0{i}", (3, 3), cam_to_cam) - K).max() < 1.0]
    if len(found) != 1:
        raise InputError(f"lidar: {str(path)!r} maps the Lidar to KITTI's camera 0; expected "
                         f"the rig's left camera to be one camera of {str(cam_to_cam)!r} (its "
                         f"K1 within 1 px of one of K_00 .. K_03), got K1 = "
                         f"{None if K is None else K.round(4).tolist()}; or give "
                         f"{EXTRINSIC_FRAME} as 12 or 16 numbers")
    i = found[0]
    R_rect = _take(cam, "R_rect_00", (3, 3), cam_to_cam)
    P = _take(cam, f"P_rect_0{i}", (3, 4), cam_to_cam)
    to_rectified = np.eye(4)  # camera 0 -> rectified camera i
    to_rectified[:3, :3], to_rectified[:3, 3] = R_rect, np.linalg.solve(P[:, :3], P[:, 3])
    to_camera = np.eye(4)  # rectified camera i -> camera i
    to_camera[:3, :3] = _take(cam, f"R_0{i}", (3, 3), cam_to_cam) @ R_rect.T
    return to_camera @ to_rectified @ velo


def read_extrinsic(value: Any, K_left: Any = None) -> np.ndarray:
    """The (4, 4) Lidar -> left camera transform, m (to the rig's physical, unrectified left
    camera) from a (3, 4) or (4, 4) array, a text file of 12 or 16 numbers, or KITTI's
    ``calib_velo_to_cam.txt``, which maps to KITTI's camera 0: it is composed with the
    ``calib_cam_to_cam.txt`` beside it to the KITTI camera whose intrinsics are ``K_left``
    ((3, 3) px, the rig's ``K1``), and refused without them."""
    if isinstance(value, (str, os.PathLike)):
        path = Path(value)
        if not path.is_file():
            raise InputError(f"lidar: expected a Lidar extrinsic file, got {str(path)!r} "
                             f"(not found)")
        from lsn.data.calibration import parse_calibration_text

        keys = parse_calibration_text(path)
        if "R" in keys and "T" in keys:
            value = _kitti_velo_to_left(path, keys, K_left)
        else:
            try:
                value = np.loadtxt(path, dtype=np.float64, comments="#", delimiter=None)
            except ValueError as error:
                raise InputError(f"lidar: {str(path)!r}: expected 12 or 16 numbers or KITTI's "
                                 f"R: and T: lines ({error})") from None
    array = np.asarray(value, np.float64)
    if array.size not in (12, 16):
        raise InputError(f"lidar: expected a 3 x 4 or 4 x 4 transform (12 or 16 numbers), got "
                         f"{array.size}")
    array = array.reshape(-1, 4)
    return np.vstack([array[:3], [0.0, 0.0, 0.0, 1.0]])


def _rig(where: str, *args: Any, **options: Any) -> Rig:
    """``Rig(*args, **options)``, its errors prefixed by ``where`` (``rig: 'stereo.yaml'``)."""
    try:
        return Rig(*args, **options)
    except InputError as error:
        raise InputError(f"{where}: {error}") from None


def _from_opencv_keys(found: dict[str, Any], path: Path, options: dict) -> Rig:
    missing = [k for k in ("K1", "D1", "K2", "D2", "R", "T") if k not in found]
    if missing:
        raise InputError(f"rig: {str(path)!r} lacks {', '.join(missing)}; expected "
                         f"{RIG_FORMATS[0]}")
    if "image_width" in found and "image_height" in found:
        size = (int(found["image_height"]), int(found["image_width"]))
    else:
        wh = next((found[k] for k in ("image_size", "imageSize", "size") if k in found), None)
        if wh is None:
            raise InputError(f"rig: {str(path)!r} lacks the image size (image_width and "
                             f"image_height, or image_size as (W, H))")
        w, h = np.ravel(wh)[:2]
        size = (int(h), int(w))
    lidar = found.get("T_lidar_to_left")
    if lidar is not None:
        options.setdefault("T_lidar_to_left", read_extrinsic(lidar))
    # what write_rig adds: the rectification asked for
    if "rectified_width" in found and "rectified_height" in found:
        options.setdefault("rectified_size", (int(found["rectified_height"]),
                                              int(found["rectified_width"])))
    if "rectified_camera" in found:
        options.setdefault("rectified_camera", tuple(np.ravel(found["rectified_camera"])[:3]))
    if "alpha" in found:
        options.setdefault("alpha", float(found["alpha"]))
    if "R1" in found and "R2" in found:
        options.setdefault("rectification", (np.asarray(found["R1"]).reshape(3, 3),
                                             np.asarray(found["R2"]).reshape(3, 3)))
    name = found.get("distortion_model", "fisheye" if found.get("fisheye_model") else "radtan")
    options.setdefault("model", _model_of(name, f"rig: {str(path)!r} distortion_model"))
    return _rig(f"rig: {str(path)!r}", np.asarray(found["K1"]).reshape(3, 3), found["D1"],
                np.asarray(found["K2"]).reshape(3, 3), found["D2"],
                np.asarray(found["R"]).reshape(3, 3), found["T"], size, **options)


def _from_kalibr(found: dict, path: Path, options: dict) -> Rig:
    cams = []
    for name in ("cam0", "cam1"):
        cam = found[name]
        where = f"rig: {str(path)!r} {name}"
        if not isinstance(cam, dict):
            raise InputError(f"{where}: expected {KALIBR_FIELDS}, got {type(cam).__name__}")
        if cam.get("camera_model", "pinhole") != "pinhole":
            raise InputError(f"{where}.camera_model: expected Kalibr's "
                             f"pinhole (with radtan or equidistant distortion: OpenCV's "
                             f"models), got {cam.get('camera_model')!r}")
        fu, fv, pu, pv = _matrix_of(_key(cam, "intrinsics", where, KALIBR_FIELDS), 1, 4,
                                    f"{where}.intrinsics").ravel()
        w, h = _matrix_of(_key(cam, "resolution", where, KALIBR_FIELDS), 1, 2,
                          f"{where}.resolution").ravel().astype(int)
        cams.append((np.array([[fu, 0, pu], [0, fv, pv], [0, 0, 1]]),
                     cam.get("distortion_coeffs", [0, 0, 0, 0]), (h, w)))
    if "T_cn_cnm1" not in found["cam1"]:
        raise InputError(f"rig: {str(path)!r}: cam1 lacks T_cn_cnm1 (cam0 -> cam1)")
    transform = _matrix_of(found["cam1"]["T_cn_cnm1"], 4, 4, "cam1.T_cn_cnm1")
    options.setdefault("model", _pair_model(
        *(found[name].get("distortion_model", "radtan") for name in ("cam0", "cam1")),
        *(f"rig: {str(path)!r} {name}.distortion_model" for name in ("cam0", "cam1"))))
    return _rig(f"rig: {str(path)!r}", cams[0][0], cams[0][1], cams[1][0], cams[1][1],
                transform[:3, :3], transform[:3, 3], cams[0][2], **options)


def ros_rig(left: dict, right: dict, where: str, where_right: str, **options: Any) -> Rig:
    """A :class:`~lsn.rig.rig.Rig` from the two cameras' ROS ``sensor_msgs/CameraInfo`` in
    ``camera_calibration``'s YAML layout (``image_width``, ``image_height`` px,
    ``distortion_model``, ``camera_matrix`` K (3, 3) px, ``distortion_coefficients`` D,
    ``rectification_matrix`` R1 / R2 (3, 3), ``projection_matrix`` P1 / P2 (3, 4) px, each
    matrix a ``{data: [...]}`` or a nested list): a pair of files, or of messages
    (:mod:`lsn.recordings.calibration`). ``where`` and ``where_right`` name the two in errors
    (``rig: 'left.yaml'``, ``--right-info '/right/camera_info'``); ``options``: the
    :class:`Rig`'s."""
    def field(info: dict, key: str, place: str) -> Any:
        return _key(info, key, place, ROS_FIELDS)

    K1 = _matrix_of(field(left, "camera_matrix", where), 3, 3, "camera_matrix")
    K2 = _matrix_of(field(right, "camera_matrix", where_right), 3, 3, "right camera_matrix")
    D1, D2 = (np.ravel(np.asarray(_data_of(field(info, "distortion_coefficients", place)),
                                  np.float64))
              for info, place in ((left, where), (right, where_right)))  # the Rig checks them
    R1 = _matrix_of(field(left, "rectification_matrix", where), 3, 3, "rectification_matrix")
    R2 = _matrix_of(field(right, "rectification_matrix", where_right), 3, 3,
                    "right rectification_matrix")
    P1 = _matrix_of(field(left, "projection_matrix", where), 3, 4, "projection_matrix")
    P2 = _matrix_of(field(right, "projection_matrix", where_right), 3, 4,
                    "right projection_matrix")
    baseline = -P2[0, 3] / P2[0, 0]
    if not baseline > 0:
        raise InputError(f"{where_right}: its projection_matrix has P[0, 3] = {P2[0, 3]:.6g}, "
                         f"expected -f B < 0 (is it the right camera's?)")
    R = R2.T @ R1
    T = -R2.T @ np.array([baseline, 0.0, 0.0])
    size = (int(field(left, "image_height", where)), int(field(left, "image_width", where)))
    options.setdefault("rectified_camera", (P1[0, 0], P1[0, 2], P1[1, 2]))
    options.setdefault("rectification", (R1, R2))
    options.setdefault("model", _pair_model(
        *(info.get("distortion_model", "plumb_bob") for info in (left, right)),
        f"{where} distortion_model", f"{where_right} distortion_model"))
    return _rig(where, K1, D1, K2, D2, R, T, size, **options)


def read_rig(path: PathLike, right: PathLike | None = None, *, lidar: Any = None,
             **options: Any) -> Rig:
    """A :class:`~lsn.rig.rig.Rig` from ``path`` (see the module for the formats; ``right``:
    the right camera's ROS CameraInfo YAML), with the Lidar extrinsic ``lidar`` (see
    :func:`read_extrinsic`, to the rig's left camera; overrides the file's) and
    :class:`Rig`'s ``options``."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"rig: expected a calibration file, got {str(path)!r} (not found)")
    rig = _read_rig_file(path, right, options)
    if lidar is None:
        return rig
    return replace(rig, T_lidar_to_left=read_extrinsic(lidar, rig.K_left))


def _read_rig_file(path: Path, right: PathLike | None, options: dict) -> Rig:
    if right is not None:
        return ros_rig(_yaml(path), _yaml(Path(right)), f"rig: {str(path)!r}",
                       f"right: {str(Path(right))!r}", **options)
    found = _opencv(path)
    if found is not None and "K1" in found:
        return _from_opencv_keys(found, path, options)
    found = _yaml(path)
    if "cam0" in found and "cam1" in found:
        return _from_kalibr(found, path, options)
    if "camera_matrix" in found:
        raise InputError(f"rig: {str(path)!r} is one ROS CameraInfo; pass the right camera's "
                         f"as right=")
    if "K1" in found:
        return _from_opencv_keys(found, path, options)
    raise InputError(f"rig: {str(path)!r}: unknown format, found keys {sorted(found)}; "
                     f"expected {', or '.join(RIG_FORMATS)}")


def write_rig(path: PathLike, rig: Rig) -> None:
    """Write ``rig`` as an OpenCV FileStorage YAML (:func:`read_rig` reads it back),
    atomically."""
    import tempfile

    import cv2

    from lsn.files import atomic_write_bytes

    path = Path(path)
    with tempfile.TemporaryDirectory() as folder:
        scratch = os.path.join(folder, "rig.yaml")
        storage = cv2.FileStorage(scratch, cv2.FILE_STORAGE_WRITE)
        for key, value in (("K1", rig.K_left), ("D1", rig.D_left), ("K2", rig.K_right),
                           ("D2", rig.D_right), ("R", rig.R), ("T", rig.T.reshape(3, 1))):
            storage.write(key, np.asarray(value, np.float64).reshape(value.shape[0], -1)
                          if value.ndim > 1 else np.asarray(value, np.float64).reshape(1, -1))
        storage.write("image_width", rig.size[1])
        storage.write("image_height", rig.size[0])
        if rig.model == "fisheye":
            storage.write("distortion_model", "fisheye")
        if rig.T_lidar_to_left is not None:
            storage.write("T_lidar_to_left", rig.T_lidar_to_left)
        storage.write("alpha", float(rig.alpha))
        if rig.rectified_size != rig.size:
            storage.write("rectified_width", rig.rectified_size[1])
            storage.write("rectified_height", rig.rectified_size[0])
        if rig.rectified_camera is not None:
            storage.write("rectified_camera", np.asarray(rig.rectified_camera,
                                                         np.float64).reshape(1, 3))
        if rig.rectification is not None:
            storage.write("R1", rig.R1)
            storage.write("R2", rig.R2)
        storage.release()
        atomic_write_bytes(path, Path(scratch).read_bytes())
