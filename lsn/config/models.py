"""Model presets: one per row of the paper's tables that the core architecture covers.

Each function returns a fresh :class:`~lsn.config.modelspec.ModelSpec`; ``lsn.build_model(name)``
builds it (names are registered with ``-`` for ``_``). Rows that differ only in the loss
(Table 5) are loss presets; the feedback-loop modes of Table 4 are model presets, since the
mode is the model spec's ``feedback`` field.
"""

from __future__ import annotations

from lsn.config.modelspec import ModelSpec
from lsn.config.presets import MODEL_PRESETS

LITE_GUIDANCE = "hint_plane"
"""The guidance of the lite preset: ``none``, ``gaussian`` or ``hint_plane`` (see
``docs/performance.md`` for what was measured)."""


def _lite(**matching) -> ModelSpec:
    return ModelSpec(
        image_encoder={"type": "psm", "channels": 16, "width": 8, "blocks": (1, 2, 1, 1),
                       "pool_sizes": (32, 16, 8, 4)},
        lidar_encoder={"type": "sparse_conv", "channels": 8},
        matching={"type": "hourglass", "max_disparity": 96, "channels": 8, "hourglasses": 1,
                  **matching},
    )


@MODEL_PRESETS.register
def lidarstereonet() -> ModelSpec:
    """LidarStereoNet, 'Our method, Stereo + Lidar' (Table 1; supplementary Table 1)."""
    return ModelSpec()


@MODEL_PRESETS.register
def lidarstereonet_lite() -> ModelSpec:
    """LidarStereoNet-lite: the same architecture, sized to train in minutes on 2 CPU cores."""
    return _lite(guidance=LITE_GUIDANCE)


@MODEL_PRESETS.register
def lidarstereonet_stereo_only() -> ModelSpec:
    """'Our method, Stereo' (Tables 1, 2) and 'No Fusion' (Table 6): no Lidar branch."""
    return ModelSpec(lidar_encoder="none")


@MODEL_PRESETS.register
def lidarstereonet_early_fusion() -> ModelSpec:
    """'Early fusion' (Table 6): the Lidar disparity as a fourth image channel."""
    return ModelSpec(lidar_encoder="none", fusion="early")


@MODEL_PRESETS.register
def lidarstereonet_dense_lidar() -> ModelSpec:
    """The 'standard CNN' Lidar branch of Section 4.1: a dense ResNet instead of sparse convs."""
    return ModelSpec(lidar_encoder="dense_resnet")


@MODEL_PRESETS.register
def lidarstereonet_guided() -> ModelSpec:
    """The paper's model with Guided Stereo's Gaussian modulation of the volume (not a row)."""
    return ModelSpec(matching={"type": "hourglass", "guidance": "gaussian"})


@MODEL_PRESETS.register
def lidarstereonet_hint_plane() -> ModelSpec:
    """The paper's model with a Lidar hint plane in the volume (not a paper row)."""
    return ModelSpec(matching={"type": "hourglass", "guidance": "hint_plane"})


@MODEL_PRESETS.register
def lidarstereonet_type1() -> ModelSpec:
    """'Type 1' (Table 4): the raw Lidar as input and in the Lidar loss; no Verify pass.

    Table 4's 'Full model' is the ``lidarstereonet`` preset (``feedback.mode = "full"``).
    """
    return ModelSpec(feedback={"mode": "type1"})


@MODEL_PRESETS.register
def lidarstereonet_type2() -> ModelSpec:
    """'Type 2' (Table 4): the raw Lidar as input, the Lidar loss on the cleaned points only."""
    return ModelSpec(feedback={"mode": "type2"})
