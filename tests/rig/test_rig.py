"""Your own rig (lsn.rig, issues 31 and 38): rectification against OpenCV's projection of
known 3D points (the pinhole and the fisheye model), KITTI's raw calibration through it (its
rectified cameras, baseline and Lidar projection, its calib_velo_to_cam.txt composed to the
rig's left camera), a real KITTI image unrectified and rectified back, the file formats
(OpenCV, Kalibr, ROS CameraInfo) round trip, the frames of the point cloud, and the errors
(a distortion model OpenCV lacks, a T in millimetres)."""

import shutil

import cv2
import numpy as np
import pytest

from lsn.cli import main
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


def fisheye_rig():
    """A wide-angle rig in cv2.fisheye's model (12 cm baseline)."""
    K1 = np.array([[280.0, 0, 322], [0, 281, 236], [0, 0, 1]])
    K2 = np.array([[285.0, 0, 318], [0, 284, 243], [0, 0, 1]])
    D1, D2 = [0.05, -0.012, 0.004, -0.0008], [0.04, -0.01, 0.003, -0.0006]
    return Rig.from_opencv(K1, D1, K2, D2, rotation(0.8, -1.5, 0.6), [-0.12, 0.002, 0.003],
                           (480, 640), model="fisheye")


def ros_info(K, D, R, P, model="plumb_bob"):
    """A ROS CameraInfo YAML of one camera (640 x 480)."""
    def block(name, m):
        m = np.asarray(m)
        rows, cols = (1, m.size) if m.ndim == 1 else m.shape
        return (f"{name}:\n  rows: {rows}\n  cols: {cols}\n"
                f"  data: {[float(v) for v in m.ravel()]}\n")
    return (f"image_width: 640\nimage_height: 480\ndistortion_model: {model}\n"
            + block("camera_matrix", K) + block("distortion_coefficients", D)
            + block("rectification_matrix", R) + block("projection_matrix", P))


def write_ros_pair(folder, rig, model="plumb_bob", right_model=None):
    """``rig`` as ROS's left.yaml and right.yaml in ``folder``; their paths."""
    paths = folder / "left.yaml", folder / "right.yaml"
    paths[0].write_text(ros_info(rig.K_left, rig.D_left, rig.R1, rig.P1, model))
    paths[1].write_text(ros_info(rig.K_right, rig.D_right, rig.R2, rig.P2, right_model or model))
    return paths


def kalibr_camchain(rig, model="radtan", camera="pinhole"):
    """``rig`` as a Kalibr camchain.yaml's text."""
    transform = np.eye(4)
    transform[:3, :3], transform[:3, 3] = rig.R, rig.T

    def cam(K, D):
        return (f"  camera_model: {camera}\n  distortion_model: {model}\n"
                f"  distortion_coeffs: {[float(v) for v in D[:4]]}\n"
                f"  intrinsics: {[float(v) for v in (K[0, 0], K[1, 1], K[0, 2], K[1, 2])]}\n"
                f"  resolution: [640, 480]\n")
    return ("cam0:\n" + cam(rig.K_left, rig.D_left) + "cam1:\n  T_cn_cnm1:\n"
            + "".join(f"  - {[float(v) for v in row]}\n" for row in transform)
            + cam(rig.K_right, rig.D_right))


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
    # a Lidar extrinsic given beside it wins
    np.savetxt(tmp_path / "lidar.txt", np.hstack([np.eye(3), [[0.1], [0.2], [0.3]]]))
    other = read_rig(tmp_path / "rig.yaml", lidar=tmp_path / "lidar.txt")
    np.testing.assert_allclose(other.T_lidar_to_left[:3, 3], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(read_extrinsic(np.eye(4)[:3]), np.eye(4))


def test_kalibr_camchain(tmp_path):
    require_module("yaml", "rig")
    rig = synthetic_rig()
    (tmp_path / "camchain.yaml").write_text(kalibr_camchain(rig))
    back = read_rig(tmp_path / "camchain.yaml")
    np.testing.assert_allclose(back.R, rig.R, atol=1e-12)
    np.testing.assert_allclose(back.T, rig.T, atol=1e-12)
    np.testing.assert_allclose(back.D_left, rig.D_left[:4])
    assert back.size == (480, 640)


def test_ros_camera_info_pair(tmp_path):
    require_module("yaml", "rig")
    rig = synthetic_rig()
    back = read_rig(*write_ros_pair(tmp_path, rig))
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


def rectified_views(rig, points):
    """Where the raw cameras of the fisheye ``rig`` see ``points`` (N, 3) m of the left camera
    (cv2.fisheye.projectPoints), for those both see: (raw left, raw right, rectified left,
    rectified right) px, each (M, 2), and the points (M, 3)."""
    views = [cv2.fisheye.projectPoints(points[:, None], rvec, tvec, K, D)[0][:, 0]
             for rvec, tvec, K, D in ((np.zeros(3), np.zeros(3), rig.K_left, rig.D_left),
                                      (cv2.Rodrigues(rig.R)[0], rig.T, rig.K_right,
                                       rig.D_right))]
    seen = np.all([(v > 0) & (v < [640, 480]) for v in views], axis=(0, 2))
    exact = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    rectified = [cv2.fisheye.undistortPoints(v[seen][:, None], K, D, R=R, P=P,
                                             criteria=exact)[:, 0]
                 for v, K, D, R, P in ((views[0], rig.K_left, rig.D_left, rig.R1, rig.P1),
                                       (views[1], rig.K_right, rig.D_right, rig.R2, rig.P2))]
    return views[0][seen], views[1][seen], rectified[0], rectified[1], points[seen]


@pytest.mark.parametrize("source", ["ros", "kalibr", "opencv"])
def test_a_fisheye_rig_is_rectified_with_the_fisheye_model(tmp_path, source):
    require_module("yaml", "rig")
    made = fisheye_rig()
    if source == "ros":  # ROS's own rectification of an equidistant pair
        rig = read_rig(*write_ros_pair(tmp_path, made, "equidistant"))
    elif source == "kalibr":  # pinhole-equi: Bouguet's rectification with cv2.fisheye's
        (tmp_path / "camchain.yaml").write_text(kalibr_camchain(made, "equidistant"))
        rig = read_rig(tmp_path / "camchain.yaml")
    else:
        write_rig(tmp_path / "rig.yaml", made)
        rig = read_rig(tmp_path / "rig.yaml")
    assert rig.model == "fisheye"
    for name in ("R1", "R2", "P1", "P2"):
        np.testing.assert_allclose(getattr(rig, name), getattr(made, name), atol=1e-6)
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(-6, 6, 400), rng.uniform(-4, 4, 400),
                              rng.uniform(2, 12, 400)])
    raw_left, raw_right, left, right, points = rectified_views(rig, points)
    assert len(points) > 300  # wide angle: most of the 400 in both raw images
    # the rectified pair: each point on one row, at the disparity f B / Z
    np.testing.assert_allclose(left[:, 1], right[:, 1], atol=1e-3)
    calib = rig.calibration
    depth = (points @ rig.R1.T)[:, 2]
    np.testing.assert_allclose(left[:, 0] - right[:, 0], calib.focal * calib.baseline / depth,
                               atol=1e-3)
    # and the rectified images are those: the maps read each rectified point from the raw
    # pixel the camera saw it at
    for side, rectified, raw in (("left", left, raw_left), ("right", right, raw_right)):
        inside = np.all((rectified > 1) & (rectified < [638, 478]), axis=1)
        assert inside.sum() > 250
        where = rectified[inside].astype(np.float32)[:, None]
        read = np.column_stack([cv2.remap(m, where[..., 0], where[..., 1],
                                          cv2.INTER_LINEAR).ravel() for m in rig.maps(side)])
        assert np.abs(read - raw[inside]).max() < 0.01


def test_a_distortion_model_opencv_lacks_is_refused_by_name(tmp_path):
    require_module("yaml", "rig")
    rig = synthetic_rig()
    with pytest.raises(ValueError, match=r"rig: '.*left.yaml' distortion_model: expected a "
                       r"distortion model of OpenCV's \(plumb_bob, rational_polynomial, radtan, "
                       r"none, equidistant, fisheye\), got 'fov'"):
        read_rig(*write_ros_pair(tmp_path, rig, "fov"))
    with pytest.raises(ValueError, match=r"right: '.*right.yaml' distortion_model: expected the "
                       r"left camera's model \('plumb_bob'.*got 'equidistant'"):
        read_rig(*write_ros_pair(tmp_path, rig, "plumb_bob", "equidistant"))
    # ROS's rational_polynomial is OpenCV's 8-coefficient model
    eight = Rig.from_opencv(rig.K_left, np.r_[rig.D_left, 0.01, 0.002, 0.001], rig.K_right,
                            np.r_[rig.D_right, 0.01, 0.002, 0.001], rig.R, rig.T, rig.size)
    back = read_rig(*write_ros_pair(tmp_path, eight, "rational_polynomial"))
    assert back.model == "pinhole" and back.D_left.size == 8
    for model, camera, field in (("fov", "pinhole", "cam0.distortion_model"),
                                 ("radtan", "omni", "cam0.camera_model")):
        (tmp_path / "camchain.yaml").write_text(kalibr_camchain(rig, model, camera))
        with pytest.raises(ValueError, match=rf"rig: '.*camchain.yaml' {field}: expected .*, "
                           rf"got '({model}|{camera})'"):
            read_rig(tmp_path / "camchain.yaml")
    storage = cv2.FileStorage(str(tmp_path / "rig.yaml"), cv2.FILE_STORAGE_WRITE)
    for key, value in (("K1", rig.K_left), ("D1", rig.D_left), ("K2", rig.K_right),
                       ("D2", rig.D_right), ("R", rig.R), ("T", rig.T), ("image_width", 640),
                       ("image_height", 480), ("distortion_model", "kannala_brandt")):
        storage.write(key, value)
    storage.release()
    with pytest.raises(ValueError, match=r"rig: '.*rig.yaml' distortion_model: expected .* got "
                       r"'kannala_brandt'"):
        read_rig(tmp_path / "rig.yaml")
    with pytest.raises(ValueError, match=r"D_left \(D1\): expected 4 finite distortion "
                       r"coefficients of the fisheye model \(cv2.fisheye's k1 k2 k3 k4\), got 5"):
        Rig.from_opencv(rig.K_left, rig.D_left, rig.K_right, rig.D_right, rig.R, rig.T,
                        rig.size, model="fisheye")
    with pytest.raises(ValueError, match=r"model: expected one of pinhole, fisheye"):
        Rig.from_opencv(rig.K_left, rig.D_left, rig.K_right, rig.D_right, rig.R, rig.T,
                        rig.size, model="omni")


def test_a_baseline_in_another_unit_is_refused(tmp_path, capsys):
    rig = synthetic_rig()
    args = dict(K1=rig.K_left, D1=rig.D_left, K2=rig.K_right, D2=rig.D_right, R=rig.R,
                size=rig.size)
    # KITTI's cameras 0 and 1, 0.537 m apart, calibrated in millimetres
    storage = cv2.FileStorage(str(tmp_path / "mm.yaml"), cv2.FILE_STORAGE_WRITE)
    for key, value in (("K1", rig.K_left), ("D1", rig.D_left), ("K2", rig.K_right),
                       ("D2", rig.D_right), ("R", rig.R), ("T", np.array([-537.0, 4.8, -12.5])),
                       ("image_width", 640), ("image_height", 480)):
        storage.write(key, value)
    storage.release()
    message = (r"rig: '.*mm.yaml': T: expected a baseline \|T\| of 0.01 to 5 m, got 537.167 "
               r"\(looks like millimetres: 0.5372 m\)")
    with pytest.raises(ValueError, match=message):
        read_rig(tmp_path / "mm.yaml")
    with pytest.raises(ValueError, match=r"got 12 \(looks like millimetres: 0.012 m; or "
                       r"chessboard squares\?"):
        Rig.from_opencv(**args, T=[-12.0, 0, 0])
    with pytest.raises(ValueError, match=r"got 7 \(looks like centimetres: 0.07 m; or "
                       r"chessboard squares\?"):
        Rig.from_opencv(**args, T=[-7.0, 0, 0])
    with pytest.raises(ValueError, match=r"got 0.002 \(T must be in metres\)"):
        Rig.from_opencv(**args, T=[-0.002, 0, 0])
    # the command says so in one line, before any frame is read
    code = main(["check-calibration", "--left", "l.png", "--right", "r.png", "--lidar", "s.bin",
                 "--rig", str(tmp_path / "mm.yaml")])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "looks like millimetres: 0.5372 m" in err


def test_kittis_velo_to_cam_is_composed_to_the_rigs_left_camera(tmp_path, capsys):
    root, raw, kitti_rotations, kitti = kitti_raw()
    by_R_02_T_02 = raw.pop("T_lidar_to_left")  # Lidar -> camera 2 through R_02, T_02
    velo = root / "calib_velo_to_cam.txt"
    # what lsn's KITTI loader projects a scan with: Lidar -> rectified camera 0 (R_rect_00) ->
    # rectified camera 2 (P_rect_02's offset), m
    to_rectified_2 = kitti.velo_to_rect.copy()
    to_rectified_2[:3, 3] += np.linalg.solve(kitti.P_left[:, :3], kitti.P_left[:, 3])
    rectifying = np.eye(4)  # KITTI's of camera 2: R_rect_00 R_02^T
    rectifying[:3, :3] = kitti_rotations[0]
    for rectification in (kitti_rotations, None):  # KITTI's rotations, Bouguet's
        write_rig(tmp_path / "rig.yaml", Rig.from_opencv(**raw, rectification=rectification))
        rig = read_rig(tmp_path / "rig.yaml", lidar=velo)
        # to the physical camera 2 (camera 0 is 6 cm and 0.44 deg away), whatever the
        # rectification: the one KITTI's rectification puts where the loader does ...
        np.testing.assert_allclose(rectifying @ rig.T_lidar_to_left, to_rectified_2, atol=1e-6)
        # ... within 0.5 mm of camera 2 placed by R_02, T_02
        np.testing.assert_allclose(rig.T_lidar_to_left, by_R_02_T_02, atol=5e-4)
    # so a rig of KITTI's raw calibration projects a scan as the loader does
    rig = Rig.from_opencv(**raw, rectification=kitti_rotations,
                          T_lidar_to_left=rig.T_lidar_to_left)
    np.testing.assert_allclose(rig.calibration.lidar_projection("left"),
                               kitti.lidar_projection("left"), atol=1e-3)
    # without the calib_cam_to_cam.txt, or for a camera it lacks, it is refused
    shutil.copy(velo, tmp_path / "calib_velo_to_cam.txt")
    alone = (r"lidar: '.*calib_velo_to_cam.txt' is KITTI's calib_velo_to_cam.txt \(R:, T:\), "
             r"which maps the Lidar to KITTI's camera 0, not to the rig's left camera: expected "
             r"KITTI's calib_cam_to_cam.txt beside it")
    with pytest.raises(ValueError, match=alone):
        read_rig(tmp_path / "rig.yaml", lidar=tmp_path / "calib_velo_to_cam.txt")
    write_rig(tmp_path / "other.yaml", synthetic_rig())
    with pytest.raises(ValueError, match=r"expected the rig's left camera to be one camera of "
                       r"'.*calib_cam_to_cam.txt' \(its K1 within 1 px of one of K_00 .. K_03\), "
                       r"got K1 = \[\[500.0"):
        read_rig(tmp_path / "other.yaml", lidar=velo)
    code = main(["check-calibration", "--left", "l.png", "--right", "r.png", "--lidar", "s.bin",
                 "--rig", str(tmp_path / "rig.yaml"), "--lidar-extrinsic",
                 str(tmp_path / "calib_velo_to_cam.txt")])
    err = capsys.readouterr().err
    assert code == 2 and "which maps the Lidar to KITTI's camera 0" in err, err


@pytest.mark.parametrize("source, key", [("ros", "rectification_matrix"),
                                         ("ros", "image_width"), ("ros", "camera_matrix"),
                                         ("kalibr", "intrinsics"), ("kalibr", "resolution")])
def test_a_file_without_a_key_it_needs_is_named(tmp_path, capsys, source, key):
    """Issue 43, item 2: a KeyError before; the key and the file, in one line, through
    read_rig and through check-calibration's --rig."""
    require_module("yaml", "rig")
    rig = synthetic_rig()
    if source == "ros":
        left, right = write_ros_pair(tmp_path, rig)
        text = left.read_text()
        start = text.index(f"{key}:")
        end = text.find("\n", start) if key == "image_width" else text.find("\n", text.find(
            "data:", start))
        left.write_text(text[:start] + text[end + 1:])
        args, where = (left, right), f"rig: '{left}' lacks {key}; expected a ROS CameraInfo"
    else:
        text = "".join(line for line in kalibr_camchain(rig).splitlines(keepends=True)
                       if not line.strip().startswith(f"{key}:"))
        (tmp_path / "camchain.yaml").write_text(text)
        args = (tmp_path / "camchain.yaml",)
        where = f"rig: '{args[0]}' cam0 lacks {key}; expected a Kalibr camchain camera"
    with pytest.raises(ValueError) as caught:
        read_rig(*args)
    assert where in str(caught.value)
    capsys.readouterr()
    code = main(["check-calibration", "--left", "l.png", "--right", "r.png", "--lidar", "s.bin",
                 "--rig", str(args[0]), *(["--rig-right", str(args[1])] if len(args) > 1
                                           else [])])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and where in err, err
