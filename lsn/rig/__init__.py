"""Your own rig: an unrectified stereo pair calibrated with OpenCV, Kalibr or ROS, and its
Lidar (issue 31). :class:`Rig` rectifies it (:mod:`lsn.rig.rig`); :func:`read_rig` reads it
from the files those tools write, :func:`write_rig` writes OpenCV's (:mod:`lsn.rig.formats`).
"""

from lsn.rig.formats import read_extrinsic, read_rig, write_rig
from lsn.rig.rig import Rig

__all__ = ["Rig", "read_extrinsic", "read_rig", "write_rig"]
