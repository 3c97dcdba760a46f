"""Classical stereo matchers, registered in ``lsn.CLASSICAL``; each built-in is imported here:
``sgbm`` (OpenCV's SGBM) and ``census-sgm`` (census + SGM in torch, guided by the Lidar).

Baselines, priors and proxy labels for the network (:class:`lsn.losses.ProxyLoss`) come
from them. A matcher is called as ``matcher(left, right, max_disparity)`` on NumPy images
and returns a :class:`ClassicalDisparity` of the left view.
"""

from lsn.classical.base import ClassicalDisparity, both_views
from lsn.classical.census_sgm import CensusSGM, CensusSGMSpec
from lsn.classical.sgbm import SGBM, SGBMSpec, num_disparities, sgbm_pair

# the function ``sgbm`` stays in its module (``from lsn.classical.sgbm import sgbm``), so that
# ``lsn.classical.sgbm`` is the module, not a function that shadows it
__all__ = ["CensusSGM", "CensusSGMSpec", "ClassicalDisparity", "SGBM", "SGBMSpec", "both_views", "num_disparities",
           "sgbm_pair"]
