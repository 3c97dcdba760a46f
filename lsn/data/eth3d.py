"""ETH3D two-view stereo: grey indoor and outdoor pairs with PFM ground truth (no Lidar).

The two-view training scenes come in Middlebury 2014's format: each scene folder holds
``im0.png`` (left), ``im1.png`` (right), ``calib.txt`` (``cam0``, ``cam1``, ``baseline`` in
millimetres, ``doffs``; :func:`lsn.data.middlebury.read_middlebury_calibration`), the ground
truth ``disp0GT.pfm`` (``disp0.pfm`` in some copies) with ``inf`` where unknown, and
``mask0nocc.png`` (255 = non-occluded). The images are grey, stored as RGB.
"""

from __future__ import annotations

from lsn.data.middlebury import Middlebury
from lsn.config.registries import DATASETS


@DATASETS.register_as("eth3d")
class ETH3D(Middlebury):
    """ETH3D two-view scenes (e.g. ``two_view_training``).

    Samples: ``gt_left`` from ``disp0GT.pfm`` or ``disp0.pfm`` (``inf`` -> 0), ``gt_noc_left``
    the same where ``mask0nocc.png`` is 255 (when the file is there); ``focal``, ``baseline``
    (m) and ``doffs`` from ``calib.txt``; images (3, H, W) with three equal channels; empty
    Lidar maps. ETH3D has no right-view ground truth.

    Args:
        root: the folder of scene folders (or one scene folder).
        scenes: scene names to use (all by default), e.g. ``["terrace_2s"]``.
    """
