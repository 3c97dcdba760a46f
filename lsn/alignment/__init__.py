"""Is the Lidar's extrinsic right? A check of a rig's Lidar-camera calibration from one frame
(issue 31): :func:`check_calibration` (:mod:`lsn.alignment.check`) scores how well a scan agrees
with the images, by stereo (:mod:`lsn.alignment.stereo_agreement`) and by edges
(:mod:`lsn.alignment.edges`), over a search of small corrections of the extrinsic.
"""

from lsn.alignment.check import CalibrationCheck, check_calibration

__all__ = ["CalibrationCheck", "check_calibration"]
