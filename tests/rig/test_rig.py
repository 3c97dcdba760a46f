"""Your own rig (lsn.rig, issue 31): rectification against OpenCV's projection of known 3D
points, KITTI's raw calibration through it (its rectified cameras, baseline and Lidar
projection), a real KITTI image unrectified and rectified back, the file formats (OpenCV,
Kalibr, ROS CameraInfo) round trip, the frames of the point cloud, and the errors."""

import cv2
import numpy as np
import pytest

from lsn.rig import Rig, read_extrinsic, read_rig, write_rig
from kitti_rig import kitti_raw, unrectify
from shared_data import require_module


def rotation(*degrees):
    return cv2.Rodrigues(np.radians(np.asarray(degrees, np.float64)))[0]


def synthetic_rig(**options):
    K1 = np.array([[500.0, 0, 330], [0, 505, 238], [0, 0, 1]])
    K2 = np.array([[510.0, 0, 318], [0, 512, 244], [0, 0, 1]])
    D1 = np.array([-0.28, 0.09, 0.001, -0.0005, -0.01])
    D2 = np.array([-0.26, 0.07, -0.0008, 0.0004, -0.008])
    lidar = np.eye(4)
    lidar[:3, :3] = rotation(90, -90, 0) @ rotation(0.5, 0, 0)
    lidar[:3, 3] = [0.05, -0.2, -0.1]
    return Rig.from_opencv(K1, D1, K2, D2, rotation(0.8, -1.5, 0.6), [-0.3, 0.004, 0.006],
                           (480, 640), T_lidar_to_left=lidar, **options)


def test_rectification_puts_each_point_on_one_row_at_its_disparity():
    rig = synthetic_rig()
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(-2, 2, 200), rng.uniform(-1.5, 1.5, 200),
                              rng.uniform(3, 30, 200)])
    # where the raw cameras see them (OpenCV's model, distortion included) ...
    raw_left = cv2.projectPoints(points, np.zeros(3), np.zeros(3), rig.K_left, rig.D_left)[0]
    rvec = cv2.Rodrigues(rig.R)[0]
    raw_right = cv2.projectPoints(points, rvec, rig.T, rig.K_right, rig.D_right)[0]
    # ... and where the rectified pair does: the same row, disparity f B / Z (the distortion
    # inverted to convergence, for the points both raw images see)
    seen = np.all((raw_left[:, 0] > 0) & (raw_left[:, 0] < [640, 480])
                  & (raw_right[:, 0] > 0) & (raw_right[:, 0] < [640, 480]), axis=1)
    assert seen.sum() > 100
    exact = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    left = cv2.undistortPoints(raw_left[seen], rig.K_left, rig.D_left, R=rig.R1, P=rig.P1,
                               criteria=exact)[:, 0]
    right = cv2.undistortPoints(raw_right[seen], rig.K_right, rig.D_right, R=rig.R2, P=rig.P2,
                                criteria=exact)[:, 0]
    np.testing.assert_allclose(left[:, 1], right[:, 1], atol=0.01)
    depth = (points[seen] @ rig.R1.T)[:, 2]
    calib = rig.calibration
    np.testing.assert_allclose(left[:, 0] - right[:, 0], calib.focal * calib.baseline / depth,
                               atol=0.01)
    assert calib.baseline == pytest.approx(np.linalg.norm(rig.T))
    assert calib.image_size == (480, 640)


def test_kitti_raw_calibration_through_the_rig():
    root, raw, kitti_rotations, kitti = kitti_raw()
    # KITTI's own rectification (its R_rect_00 R_0i^T): KITTI's rectified cameras, baseline
    # and Lidar projection
    rig = Rig.from_opencv(**raw, rectification=kitti_rotations)
    calib = rig.calibration
    np.testing.assert_allclose(calib.P_left[:, :3], kitti.P_left[:, :3])
    assert calib.baseline == pytest.approx(kitti.baseline, abs=1e-3)  # 0.5327 m
    scan = np.fromfile(root / "2011_09_26_drive_sample_sync" / "velodyne_points" / "data"
                       / "0000000001.bin", np.float32).reshape(-1, 4)
    points = np.column_stack([scan[:, :3], np.ones(len(scan))])
    front = scan[:, 0] > 5

    def pixels(c, view):
        h = points[front] @ c.lidar_projection(view).T
        return h[:, :2] / h[:, 2:]

    for view in ("left", "right"):  # KITTI's P_rect carries camera 2's offset from camera 0
        assert np.abs(pixels(calib, view) - pixels(kitti, view)).max() < 0.6
    # Bouguet's rectification of the same rig (OpenCV's): the baseline, KITTI's camera as
    # asked, and rectified axes within 0.35 deg of KITTI's, which rectified its four cameras
    # to camera 0's baseline rather than to this pair's
    rig = Rig.from_opencv(**raw)
    assert rig.calibration.baseline == pytest.approx(kitti.baseline, abs=1e-3)
    np.testing.assert_allclose(rig.P1[:, :3], kitti.P_left[:, :3])
    angle = np.degrees(np.linalg.norm(cv2.Rodrigues(rig.R1 @ kitti_rotations[0].T)[0]))
    assert 0.05 < angle < 0.35


def test_a_kitti_image_unrectified_and_rectified_back():
    root, raw, kitti_rotations, _ = kitti_raw()
    rig = Rig.from_opencv(**raw, rectification=kitti_rotations)
    drive = root / "2011_09_26_drive_sample_sync"
    rectified = [cv2.imread(str(drive / f"image_0{i}" / "data" / "0000000001.png"))
                 for i in (2, 3)]
    raws = unrectify(rig, *rectified)
    left, right = rig.rectify(*raws)
    assert left.shape == rectified[0].shape and left.dtype == np.uint8
    inner = (slice(40, 335), slice(60, 1180))
    for back, original in ((left, rectified[0]), (right, rectified[1])):
        error = np.abs(back[inner].astype(float) - original[inner].astype(float))
        assert error.mean() < 4.0, error.mean()  # two bilinear resamplings
    with pytest.raises(ValueError, match=r"left: expected a raw image of the rig's size"):
        rig.rectify(rectified[0], rectified[1])


def test_points_in_the_frame_asked_for():
    rig = synthetic_rig()
    rng = np.random.default_rng(1)
    lidar = np.column_stack([rng.uniform(2, 20, 50), rng.uniform(-3, 3, 50),
                             rng.uniform(-1, 1, 50)])
    camera = lidar @ rig.T_lidar_to_left[:3, :3].T + rig.T_lidar_to_left[:3, 3]
    rectified = camera @ rig.R1.T
    calib = rig.calibration
    np.testing.assert_allclose(calib.points_to(rectified, "camera"), camera, atol=1e-9)
    np.testing.assert_allclose(calib.points_to(rectified, "lidar"), lidar, atol=1e-9)
    assert calib.points_to(rectified, "rectified") is not None
    with pytest.raises(ValueError, match="frame: expected one of rectified, camera, lidar"):
        calib.points_to(rectified, "world")


def test_opencv_file_round_trip(tmp_path):
    rig = synthetic_rig()
    write_rig(tmp_path / "rig.yaml", rig)
    back = read_rig(tmp_path / "rig.yaml")
    for name in ("K_left", "D_left", "K_right", "D_right", "R", "T", "T_lidar_to_left", "P1",
                 "P2", "R1", "R2"):
        np.testing.assert_allclose(getattr(back, name), getattr(rig, name), atol=1e-12)
    assert back.size == rig.size
    # a Lidar extrinsic given beside it wins; KITTI's velo_to_cam format is read
    (tmp_path / "velo.txt").write_text("R: 1 0 0 0 1 0 0 0 1\nT: 0.1 0.2 0.3\n")
    other = read_rig(tmp_path / "rig.yaml", lidar=tmp_path / "velo.txt")
    np.testing.assert_allclose(other.T_lidar_to_left[:3, 3], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(read_extrinsic(np.eye(4)[:3]), np.eye(4))


def test_kalibr_camchain(tmp_path):
    require_module("yaml", "rig")
    rig = synthetic_rig()
    transform = np.eye(4)
    transform[:3, :3], transform[:3, 3] = rig.R, rig.T

    def cam(K, D):
        return (f"  camera_model: pinhole\n  distortion_model: radtan\n"
                f"  distortion_coeffs: {[float(v) for v in D[:4]]}\n"
                f"  intrinsics: {[float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])]}\n"
                f"  resolution: [640, 480]\n")
    text = ("cam0:\n" + cam(rig.K_left, rig.D_left) + "cam1:\n  T_cn_cnm1:\n"
            + "".join(f"  - {[float(v) for v in row]}\n" for row in transform) + cam(rig.K_right, rig.D_right))
    (tmp_path / "camchain.yaml").write_text(text)
    back = read_rig(tmp_path / "camchain.yaml")
    np.testing.assert_allclose(back.R, rig.R, atol=1e-12)
    np.testing.assert_allclose(back.T, rig.T, atol=1e-12)
    np.testing.assert_allclose(back.D_left, rig.D_left[:4])
    assert back.size == (480, 640)


def test_ros_camera_info_pair(tmp_path):
    require_module("yaml", "rig")
    rig = synthetic_rig()

    def info(K, D, R, P):
        def block(name, m):
            m = np.asarray(m)
            rows, cols = (1, m.size) if m.ndim == 1 else m.shape
            return (f"{name}:\n  rows: {rows}\n  cols: {cols}\n"
                    f"  data: {[float(v) for v in m.ravel()]}\n")
        return ("image_width: 640\nimage_height: 480\ndistortion_model: plumb_bob\n"
                + block("camera_matrix", K) + block("distortion_coefficients", D)
                + block("rectification_matrix", R) + block("projection_matrix", P))
    (tmp_path / "left.yaml").write_text(info(rig.K_left, rig.D_left, rig.R1, rig.P1))
    (tmp_path / "right.yaml").write_text(info(rig.K_right, rig.D_right, rig.R2, rig.P2))
    back = read_rig(tmp_path / "left.yaml", tmp_path / "right.yaml")
    for name in ("R", "T", "R1", "R2", "P1", "P2"):
        np.testing.assert_allclose(getattr(back, name), getattr(rig, name), atol=1e-6)
    with pytest.raises(ValueError, match="is one ROS CameraInfo; pass the right camera's"):
        read_rig(tmp_path / "left.yaml")


def test_bad_rigs_are_named():
    good = synthetic_rig()
    args = dict(K1=good.K_left, D1=good.D_left, K2=good.K_right, D2=good.D_right, R=good.R,
                T=good.T, size=(480, 640))
    with pytest.raises(ValueError, match="T: expected the right camera to the right"):
        Rig.from_opencv(**{**args, "T": -good.T})
    with pytest.raises(ValueError, match=r"R: expected a rotation \(orthonormal, det \+1\)"):
        Rig.from_opencv(**{**args, "R": good.R * 1.1})
    with pytest.raises(ValueError, match=r"D_left \(D1\): expected 4, 5, 8, 12 or 14 finite distortion"):
        Rig.from_opencv(**{**args, "D1": [0.1, 0.2, 0.3]})
    with pytest.raises(ValueError, match=r"size: expected \(H, W\)"):
        Rig.from_opencv(**{**args, "size": 480})
    with pytest.raises(ValueError, match="rectified_camera: expected"):
        Rig.from_opencv(**args, rectification=(good.R1, good.R2))


def test_bad_files_are_named(tmp_path):
    with pytest.raises(ValueError, match="rig: expected a calibration file, got"):
        read_rig(tmp_path / "missing.yaml")
    storage = cv2.FileStorage(str(tmp_path / "half.yaml"), cv2.FILE_STORAGE_WRITE)
    storage.write("K1", np.eye(3))
    storage.release()
    with pytest.raises(ValueError, match="lacks D1, K2, D2, R, T"):
        read_rig(tmp_path / "half.yaml")
    (tmp_path / "bad.txt").write_text("1 2 3\n")
    with pytest.raises(ValueError, match="lidar: expected a 3 x 4 or 4 x 4 transform"):
        read_extrinsic(tmp_path / "bad.txt")
