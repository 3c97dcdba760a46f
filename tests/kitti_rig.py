"""KITTI's raw calibration as an unrectified rig, and a rectified KITTI pair made raw again:
what the tests of lsn.rig and of ``lsn infer --rig`` start from (issue 31)."""

import cv2
import numpy as np

from lsn.data.calibration import parse_calibration_text, read_kitti_raw_calibration
from shared_data import require_shared_data


def kitti_raw():
    root = require_shared_data("kitti_raw") / "kitti_raw" / "2011_09_26"
    c = parse_calibration_text(root / "calib_cam_to_cam.txt")
    velo = parse_calibration_text(root / "calib_velo_to_cam.txt")
    cam0 = np.eye(4)
    cam0[:3, :3], cam0[:3, 3] = velo["R"].reshape(3, 3), velo["T"]
    to_cam2 = np.eye(4)
    to_cam2[:3, :3], to_cam2[:3, 3] = c["R_02"].reshape(3, 3), c["T_02"]
    R02, R03 = c["R_02"].reshape(3, 3), c["R_03"].reshape(3, 3)
    P2 = c["P_rect_02"].reshape(3, 4)
    raw = dict(K1=c["K_02"].reshape(3, 3), D1=c["D_02"], K2=c["K_03"].reshape(3, 3),
               D2=c["D_03"], R=R03 @ R02.T, T=c["T_03"] - R03 @ R02.T @ c["T_02"],
               size=(512, 1392), T_lidar_to_left=to_cam2 @ cam0, rectified_size=(375, 1242),
               rectified_camera=(P2[0, 0], P2[0, 2], P2[1, 2]))
    R_rect = c["R_rect_00"].reshape(3, 3)
    return root, raw, (R_rect @ R02.T, R_rect @ R03.T), read_kitti_raw_calibration(root)


def unrectify(rig, left, right):
    """The raw images the rig's cameras would have taken of a rectified pair: for every raw
    pixel, the rectified pixel it sees (the inverse of the rectification's maps)."""
    h, w = rig.size
    rows, cols = np.mgrid[:h, :w].astype(np.float32)
    pixels = np.stack([cols, rows], -1).reshape(-1, 1, 2)
    raws = []
    for image, K, D, R, P in ((left, rig.K_left, rig.D_left, rig.R1, rig.P1),
                              (right, rig.K_right, rig.D_right, rig.R2, rig.P2)):
        where = cv2.undistortPoints(pixels, K, D, R=R, P=P).reshape(h, w, 2)
        raws.append(cv2.remap(image, where[..., 0], where[..., 1], cv2.INTER_LINEAR))
    return raws
