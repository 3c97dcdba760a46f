"""Recordings: stereo pairs and Lidar scans from ROS bags (issue 31), read with ``rosbags``
(pure Python, no ROS install; the optional extra ``pip install 'lsn[ros]'``).

:mod:`lsn.recordings.messages` decodes ``sensor_msgs/Image``, ``CompressedImage`` and
``PointCloud2``; :mod:`lsn.recordings.bag` pairs each left image with the right image and the
scan nearest in time (header stamps, within tolerances), counts what it drops for lack of a
partner, and reads each frame's three messages when it is asked for (ROS 1 ``.bag``, ROS 2
``.db3`` or ``.mcap`` bag folders); :mod:`lsn.recordings.calibration` reads the bag's own
calibration: the cameras' ``sensor_msgs/CameraInfo`` and the Lidar -> camera transform of its
tf tree (``/tf_static``, ``/tf``; REP 103's optical frames).
"""

from lsn.recordings.bag import BagFrame, Pairing, bag_frames

__all__ = ["BagFrame", "Pairing", "bag_frames"]
