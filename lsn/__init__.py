"""lsn: dense depth from a stereo camera and a sparse, noisy Lidar.

An implementation of LidarStereoNet (Cheng et al., "Noise-Aware Unsupervised Deep
Lidar-Stereo Fusion", CVPR 2019) with its unsupervised training, as a library of
registered, interchangeable components.

    >>> import lsn
    >>> net = lsn.create_model("lidarstereonet-lite", pretrained=True)
    >>> disparity = lsn.fuse(left, right, lidar_left)                          # doctest: +SKIP
"""

from lsn._version import __version__
from lsn.errors import InputError, InputTypeError, LsnError
from lsn.config.spec import Spec, SpecError
from lsn.config.registry import PluginError, RegistryError, UnknownComponentError
from lsn.config.registries import (CLASSICAL, COMPLETION, ENCODERS, FILTERS, LOSSES, MATCHING,
                                   MERGES)

# The built-in components register themselves as their packages are imported; ``from lsn
# import`` (not ``import lsn.x``), so that no name ``lsn`` is left inside the package.
from lsn import encoders, matching, losses, filters  # noqa: E402,F401
from lsn import classical  # noqa: E402,F401  (OpenCV is imported on first use)
from lsn import completion  # noqa: E402,F401  (the depth-completion baselines)
from lsn import merging  # noqa: E402,F401  (lsn.fuse's merges: "confidence", "learned")

from lsn.config.modelspec import ModelSpec  # noqa: E402
from lsn.config.presets import FILTER_PRESETS, LOSS_PRESETS, MODEL_PRESETS  # noqa: E402
from lsn.build import build_filter, build_loss, build_model, model_spec  # noqa: E402
from lsn.config import models as _models  # noqa: E402,F401  (registers the model presets)
from lsn.checkpoint import CheckpointError  # noqa: E402
from lsn.factory import create_model, list_models  # noqa: E402
from lsn.pipeline.inference import PredictResult, predict  # noqa: E402
from lsn.pipeline.fusion import FuseResult, fuse  # noqa: E402
from lsn.rig import Rig, read_rig  # noqa: E402  (your own rig: OpenCV, Kalibr, ROS)
from lsn.alignment import check_calibration  # noqa: E402  (does the Lidar agree?)
from lsn.memory import keep_freed_memory  # noqa: E402  (frame after frame: the lsn command's)

__all__ = [
    "CLASSICAL", "COMPLETION", "ENCODERS", "FILTERS", "LOSSES", "MATCHING", "MERGES", "FILTER_PRESETS", "LOSS_PRESETS",
    "MODEL_PRESETS", "CheckpointError", "FuseResult", "InputError", "InputTypeError",
    "PredictResult", "Rig", "read_rig", "check_calibration",
    "LsnError", "ModelSpec", "PluginError", "RegistryError", "Spec", "SpecError",
    "UnknownComponentError", "__version__", "build_filter", "build_loss", "build_model",
    "create_model", "fuse", "keep_freed_memory", "list_models", "model_spec", "predict",
]
