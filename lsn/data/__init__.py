"""Data: Lidar geometry, calibration, datasets yielding lsn's sample dicts.

- :mod:`lsn.data.sample`: the sample contract, :func:`collate`, the dataset base class.
- :mod:`lsn.data.calibration`: :class:`Calibration` and the KITTI readers.
- :mod:`lsn.data.geometry`: projection (``d = P T S``), z-buffer (:func:`~lsn.data.geometry.splat`),
  depth <-> disparity, forward warping to the right view, scan-line reduction.
- :mod:`lsn.data.kitti_constants`: KITTI's cameras and Velodyne in numbers.
- The simulated Lidar: :mod:`lsn.data.noise` (its spec, presets and
  :func:`~lsn.data.noise.simulate_lidar`) of :mod:`lsn.data.lidar_points`,
  :mod:`lsn.data.lidar_beams` (where the beams land, the see-through effect) and
  :mod:`lsn.data.lidar_errors` (reflective surfaces, rolling shutter, misalignment, noise).
- Datasets: :mod:`lsn.data.kitti` (raw, odometry, object, 2015, 2012, 141, depth
  completion), :mod:`lsn.data.middlebury` (2014), :mod:`lsn.data.middlebury_classic` (2001,
  2003, 2005/2006), :mod:`lsn.data.eth3d`, :mod:`lsn.data.synthia`, :mod:`lsn.data.folder`
  (your own rig).
- :mod:`lsn.data.validation`: the real validation scenes with ground truth and their Lidar.
"""

from lsn.data.calibration import (Calibration, pinhole_calibration, read_calibration,
                                  read_kitti_object_calibration, read_kitti_odometry_calibration,
                                  read_kitti_raw_calibration, write_calibration)
from lsn.data.eth3d import ETH3D
from lsn.data.folder import StereoFolder
from lsn.data.interleave import Interleave
from lsn.data.geometry import (LidarProjection, depth_to_disparity, disparity_to_depth,
                               disparity_to_points, forward_warp_disparity, lidar_disparity_maps,
                               lidar_to_disparity, project_lidar, project_points, reduce_lines,
                               scan_lines, zbuffer)
from lsn.data.visibility import hidden_points, remove_hidden_points
from lsn.data.kitti import (Kitti141, Kitti2012, Kitti2015, Kitti2015Scans,
                            KittiDepthCompletion, KittiObject, KittiOdometry, KittiRaw)
from lsn.data.middlebury import Middlebury, read_middlebury_calibration
from lsn.data.middlebury_classic import MiddleburyClassic
from lsn.data.sample import (Sample, StereoDataset, check_sample, collate, make_sample,
                             sample_data_dir)
from lsn.data.segments import superpixels
from lsn.data.synthetic import SyntheticScenes
from lsn.data.synthia import Synthia

__all__ = [
    "Calibration", "ETH3D", "Interleave", "Kitti141", "Kitti2012", "Kitti2015", "Kitti2015Scans",
    "KittiDepthCompletion", "KittiObject", "LidarProjection", "KittiOdometry", "KittiRaw", "Middlebury",
    "MiddleburyClassic", "Sample", "StereoDataset", "StereoFolder", "SyntheticScenes", "Synthia",
    "check_sample", "collate", "depth_to_disparity", "disparity_to_depth", "disparity_to_points",
    "forward_warp_disparity", "lidar_disparity_maps", "lidar_to_disparity", "make_sample",
    "pinhole_calibration", "project_lidar", "project_points", "read_calibration", "read_kitti_object_calibration",
    "read_kitti_odometry_calibration", "read_kitti_raw_calibration",
    "read_middlebury_calibration", "reduce_lines", "sample_data_dir", "scan_lines", "superpixels",
    "remove_hidden_points", "hidden_points", "write_calibration", "zbuffer",
]
