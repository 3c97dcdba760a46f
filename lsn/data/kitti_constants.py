"""KITTI's rig in numbers: its colour cameras and its Velodyne HDL-64E, each defined once.

A module of its own (no imports) so that geometry, the Lidar simulation and the datasets
share them without import cycles. The 16-bit PNG scale of KITTI's disparity and depth maps
(value x 256) is :data:`lsn.io.PNG_SCALE`, beside the readers and writers.
"""

KITTI_IMAGE_SIZE = (375, 1242)
"""``(H, W)`` of a rectified colour frame of the 2011_09_26 drives, pixels."""

KITTI_FOCAL = 721.5377
"""Focal length of the rectified colour cameras of :data:`KITTI_IMAGE_SIZE` frames, pixels."""

KITTI_FOCAL_BY_WIDTH = {KITTI_IMAGE_SIZE[1]: KITTI_FOCAL, 1241: 718.856, 1224: 707.0493,
                        1238: 718.3351, 1226: 707.0912}
"""Focal length (px) of each KITTI image width (one per recording day): what the authors'
released evaluation used when a frame comes without its calibration file."""

KITTI_BASELINE = 0.54
"""Nominal baseline of the colour cameras, metres."""

KITTI_LINES = 64
"""Beams (scan lines) of KITTI's Velodyne HDL-64E."""

HDL64_ELEVATION = (2.0, -24.8)
"""Elevation of the highest and lowest of the 64 beams of a Velodyne HDL-64E, degrees."""

HDL64_AZIMUTH_STEP = 0.18
"""Azimuth between two points of one beam of an HDL-64E at 10 Hz, degrees (KITTI)."""

KITTI_SEAM_AZIMUTH = 0.0
"""Azimuth (degrees, ``atan2(y, x)`` in the Lidar frame) where KITTI cuts each revolution of
its Velodyne into rings: straight ahead."""

KITTI_LIDAR_OFFSET = (0.057, -0.075, -0.269)
"""Centre of KITTI's Velodyne in the left colour camera's frame (x right, y down,
z forward), metres: ``R_rect T_velo_to_cam`` and ``P2`` of the 2011_09_26 calibration."""

HDL64_BEAM_ELEVATIONS = (
    2.80, 2.43, 2.21, 1.71, 1.47, 1.05, 0.78, 0.40, 0.05, -0.35, -0.64, -0.98, -1.35, -1.69,
    -2.01, -2.35, -2.66, -3.05, -3.33, -3.70, -3.98, -4.35, -4.67, -4.98, -5.40, -5.72, -6.02,
    -6.32, -6.71, -7.08, -7.30, -7.69, -8.33, -8.87, -9.33, -9.74, -10.21, -10.81, -11.29,
    -11.72, -12.18, -12.59, -13.14, -13.63, -14.22, -14.66, -15.15, -15.52, -16.13, -16.65,
    -17.21, -17.67, -18.16, -18.58, -19.03, -19.56, -20.08, -20.70, -21.20, -21.61, -22.05,
    -22.66, -23.18, -23.68)
"""Median elevation of each of KITTI's 64 Velodyne beams, top to bottom, degrees
(``atan2(z, sqrt(x^2 + y^2))`` in the Lidar frame): measured on the two full scans of the
shared KITTI object frames (each beam's median in the two differs by at most 0.25 deg; beams
are 0.3-0.6 deg apart). A scan cropped to the cameras' view lacks its lowest beams (they hit
the road below the image); :func:`lsn.data.geometry.scan_lines` places the beams it finds
among the 64 by this table."""
