"""Classical stereo matchers, registered in ``lsn.CLASSICAL``; each built-in is imported here:
``sgbm`` (OpenCV's SGBM) and ``census-sgm`` (census + SGM in torch, guided by the Lidar).

Baselines, priors and proxy labels for the network (:class:`lsn.losses.ProxyLoss`) come
from them. A matcher is called as ``matcher(left, right, max_disparity)`` on NumPy images
and returns a :class:`ClassicalDisparity` of the left view; one whose ``takes_lidar`` is
True also takes ``lidar_left=`` (an (H, W) disparity map, px, 0 = no point) and is guided by
it (:func:`match` calls either kind).

Not matchers, so not registered: :mod:`lsn.classical.ip_basic`, the classical depth completion
from the Lidar alone (IP-Basic, Ku et al., CRV 2018), a "Lidar only" baseline, and
:mod:`lsn.classical.fill`, the hole fills of a sparse map (the merges' background fill).
"""

from lsn.classical.base import ClassicalDisparity, both_views, match
from lsn.classical.census_sgm import CensusSGM, CensusSGMSpec
from lsn.classical.sgbm import SGBM, SGBMSpec, num_disparities, sgbm_pair

# the functions ``sgbm`` and ``ip_basic`` stay in their modules (``from lsn.classical.sgbm
# import sgbm``), so that ``lsn.classical.sgbm`` is the module, not a function that shadows it
__all__ = ["CensusSGM", "CensusSGMSpec", "ClassicalDisparity", "SGBM", "SGBMSpec", "both_views",
           "match", "num_disparities", "sgbm_pair"]
