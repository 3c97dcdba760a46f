"""Is the Lidar's extrinsic right? A check of a rig's Lidar-camera calibration (issues 31, 38):
:func:`check_calibration` (:mod:`lsn.alignment.check`) scores how well one frame's scan agrees
with its images, by stereo (:mod:`lsn.alignment.stereo_agreement`) and by edges
(:mod:`lsn.alignment.edges`), over a search of corrections of the extrinsic;
:func:`check_recording` (:mod:`lsn.alignment.recording`) does it over several frames of a
recording, with intervals, and tries the scans of the neighbouring frames (a Lidar out of step).
"""

from lsn.alignment.check import CalibrationCheck, check_calibration
from lsn.alignment.recording import RecordedFrame, RecordingCheck, check_recording

__all__ = ["CalibrationCheck", "check_calibration", "RecordedFrame", "RecordingCheck",
           "check_recording"]
