"""Loss presets: one per row of the paper's loss ablation (Table 5), and the hard plane
constraint of the supplementary material.

Each is the total loss of Eq. 2 (``lidarstereonet``) with the paper's weights and some terms
off; names list the terms that are on. ``lsn.build_loss("warping-smoothness-lidar")`` builds
one.
"""

from __future__ import annotations

from lsn.losses.lidarstereonet import LidarStereoNetLossSpec
from lsn.losses.plane import PlaneLossSpec
from lsn.config.presets import LOSS_PRESETS


@LOSS_PRESETS.register
def lidar_only() -> LidarStereoNetLossSpec:
    """Table 5, row 1: L_l, the cleaned Lidar points as the only supervision."""
    return LidarStereoNetLossSpec(warping=None, smoothness=None, plane=None)


@LOSS_PRESETS.register
def warping_smoothness() -> LidarStereoNetLossSpec:
    """Table 5, row 2: L_w + L_s, unsupervised stereo without the Lidar loss."""
    return LidarStereoNetLossSpec(lidar=None, plane=None)


@LOSS_PRESETS.register
def warping_smoothness_lidar() -> LidarStereoNetLossSpec:
    """Table 5, row 3: L_w + L_s + L_l, without the plane fitting loss."""
    return LidarStereoNetLossSpec(plane=None)


@LOSS_PRESETS.register
def warping_smoothness_lidar_plane() -> LidarStereoNetLossSpec:
    """Table 5, row 4: L_w + L_s + L_l + L_p, the paper's full loss (Eq. 2)."""
    return LidarStereoNetLossSpec()


@LOSS_PRESETS.register
def hard_plane() -> LidarStereoNetLossSpec:
    """Supplementary, hard versus soft: the full loss with the hard plane constraint."""
    return LidarStereoNetLossSpec(plane=PlaneLossSpec(hard=True))
