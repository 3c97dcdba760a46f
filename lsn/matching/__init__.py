"""Matching heads of lsn; each built-in is imported here, explicitly.

A matching head takes the fused features of the reference and the other view,
``(B, C, H/4, W/4)`` each (``C`` passed by the model as ``in_channels``), and returns the
reference view's disparity maps ``(B, 1, H, W)`` in pixels: ``head(reference, other, *,
view="left" | "right", lidar=None)``. It exposes ``max_disparity`` (px) and
``size_multiple`` (what H and W must be multiples of; the model pads to it).
"""

from lsn.matching import cost_volume, guidance, hourglass, layers, regression  # noqa: F401
from lsn.matching.cost_volume import ConcatVolume, concat_volume, concat_volume_conv
from lsn.matching.guidance import gaussian_modulation, hint_plane, pool_hints
from lsn.matching.hourglass import Hourglass, HourglassHead
from lsn.matching.regression import DisparityRegression, disparity_regression, disparity_spread

__all__ = ["ConcatVolume", "DisparityRegression", "Hourglass", "HourglassHead",
           "concat_volume", "concat_volume_conv", "disparity_regression", "disparity_spread",
           "gaussian_modulation", "hint_plane", "pool_hints"]
