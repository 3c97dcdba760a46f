"""Semi-global block matching (OpenCV's ``StereoSGBM``) with a left-right check and a confidence.

The classical matcher of lsn: baselines, priors and proxy labels (Tonioni et al., ICCV 2017)
come from it. OpenCV does the matching; this module adds what a label needs:

- **Sub-pixel disparities in px.** OpenCV returns int16 disparities times 16
  (``StereoMatcher.DISP_SCALE``); values below ``minDisparity`` (0 here) are invalid.
- **Left-right consistency.** The right view's disparity is computed too, by matching the
  horizontally flipped pair (the flipped right image as the left one, the flipped left
  image as the right one) and flipping the result back. A left pixel ``x`` with disparity
  ``d_L`` is kept only when the right view agrees at its match ``x - d_L`` (rounded):
  ``|d_L(x) - d_R(x - d_L)| <= lr_tolerance``. This removes occluded pixels, whose match
  lies on a foreground object with another disparity, and most mismatches. (OpenCV's own
  ``disp12MaxDiff`` check reads the right disparity off the left cost volume; matching
  the flipped pair is an independent second opinion.)
- **A confidence in [0, 1].** ``exp(-(|d_L - d_R| + s) / confidence_scale)`` with ``s``
  the standard deviation (px) of the valid disparities in the ``max(block_size, 3)``
  window around the pixel. Both terms are large where SGBM errs: a disagreement of the
  two views means at least one of them is wrong, and a locally unsteady disparity is the
  signature of a weak cost minimum (noise, little texture, a depth edge); on a smooth
  surface a right disparity has a steady neighbourhood. Without the left-right check the
  confidence is the local term alone.

The number of disparities OpenCV searches (``numDisparities``) is ``max_disparity`` rounded
up to a multiple of 16; the image must be wider than it. Wide ranges (a quarter of the
width, for range estimation) work; the cost grows linearly with the range. OpenCV leaves
the leftmost ``numDisparities`` columns invalid (no full search range); with ``pad`` (the
default) both images are first extended to the left by that many repeated edge columns, so
those columns are matched and checked like the others, at ``numDisparities / W`` more
time.

Example:
    >>> rng = np.random.default_rng(0)
    >>> base = (rng.random((32, 96)) * 255).astype(np.uint8)
    >>> out = sgbm(base[:, :80], base[:, 4:84], max_disparity=16)
    >>> float(np.median(out.disparity[out.valid]))
    4.0
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, model_validator
from scipy import ndimage

from lsn.classical.base import ClassicalDisparity, disagreement, pair_inputs, search_range
from lsn.errors import InputError
from lsn.config.registries import CLASSICAL
from lsn.config.spec import Spec, validate

DISP_SCALE = 16
"""OpenCV's fixed-point scale of SGBM disparities (4 fractional bits)."""

Mode = Literal["sgbm", "hh", "hh4", "3way"]
_MODES = {"sgbm": "STEREO_SGBM_MODE_SGBM", "hh": "STEREO_SGBM_MODE_HH",
          "hh4": "STEREO_SGBM_MODE_HH4", "3way": "STEREO_SGBM_MODE_SGBM_3WAY"}


class SGBMSpec(Spec):
    """OpenCV SGBM with a left-right check of both views (the settings of a common KITTI SGBM baseline by default)."""

    type: Literal["sgbm"] = "sgbm"
    block_size: int = Field(5, ge=1, le=31, description="matching window side, px (odd)")
    p1: int | None = Field(None, gt=0, description="penalty of a 1 px disparity change; "
                           "None = 8 * channels * block_size^2 (600 for colour, b = 5)")
    p2: int | None = Field(None, gt=0, description="penalty of a larger change (> p1); "
                           "None = 32 * channels * block_size^2 (2400 for colour, b = 5)")
    uniqueness_ratio: int = Field(10, ge=0, le=100, description="percent by which the best "
                                  "cost must beat the second best")
    speckle_window: int = Field(100, ge=0, description="largest speckle removed, px; 0 = off")
    speckle_range: int = Field(2, ge=0, description="disparity spread within a speckle, px")
    disp12_max_diff: int | None = Field(1, ge=0, description="OpenCV's internal left-right "
                                        "check, px; None = off")
    mode: Mode = Field("3way", description="OpenCV mode: sgbm (5 paths), hh (8 paths, full "
                       "memory), hh4, 3way (fastest)")
    lr_check: bool = Field(True, description="invalidate pixels the other view disagrees with")
    lr_tolerance: float = Field(1.0, gt=0, description="largest left-right disagreement "
                                "kept, px")
    confidence_scale: float = Field(1.0, gt=0, description="px of disagreement plus local "
                                    "standard deviation at which the confidence is 1/e")
    pad: bool = Field(True, description="pad the images' left side by the search range so "
                      "that the leftmost columns are matched (and checked) too; False = "
                      "OpenCV's invalid band of numDisparities columns")

    @model_validator(mode="after")
    def _odd_and_ordered(self) -> "SGBMSpec":
        if self.block_size % 2 == 0:
            raise InputError(f"block_size: expected an odd number, got {self.block_size}")
        if self.p1 is not None and self.p2 is not None and self.p2 <= self.p1:
            raise InputError(f"p2: expected more than p1 = {self.p1}, got {self.p2}")
        return self


@CLASSICAL.register
class SGBM:
    """The matcher of :func:`sgbm`, configured once: ``SGBM(...)(left, right, max_disparity)``.

    Args: the fields of :class:`SGBMSpec`.
    """

    Spec = SGBMSpec

    def __init__(self, block_size: int = 5, p1: int | None = None, p2: int | None = None,
                 uniqueness_ratio: int = 10, speckle_window: int = 100, speckle_range: int = 2,
                 disp12_max_diff: int | None = 1, mode: Mode = "3way", lr_check: bool = True,
                 lr_tolerance: float = 1.0, confidence_scale: float = 1.0, pad: bool = True):
        self.spec: SGBMSpec = validate(SGBMSpec, {
            "block_size": block_size, "p1": p1, "p2": p2, "uniqueness_ratio": uniqueness_ratio,
            "speckle_window": speckle_window, "speckle_range": speckle_range,
            "disp12_max_diff": disp12_max_diff, "mode": mode, "lr_check": lr_check,
            "lr_tolerance": lr_tolerance, "confidence_scale": confidence_scale, "pad": pad},
            "sgbm")

    def __call__(self, left: np.ndarray, right: np.ndarray, max_disparity: float
                 ) -> ClassicalDisparity:
        """The left view's disparity; see :func:`sgbm`."""
        left, right, n = _inputs(left, right, max_disparity)
        d_left = self._match(left, right, n)
        d_right = self._match(*_flipped(left, right), n)[:, ::-1] if self.spec.lr_check else None
        return self._result(d_left, d_right, "left")

    def left_disparity(self, left: np.ndarray, right: np.ndarray, max_disparity: float
                       ) -> np.ndarray:
        """OpenCV's left-view disparity alone, (H, W) float32 px, NaN where it has none (its
        own ``disp12_max_diff`` check and uniqueness): what :meth:`__call__` keeps without
        ``lr_check``, with neither the second run nor the confidence."""
        return self._match(*_inputs(left, right, max_disparity))

    def pair(self, left: np.ndarray, right: np.ndarray, max_disparity: float
             ) -> tuple[ClassicalDisparity, ClassicalDisparity]:
        """Both views' disparities (left, right), each checked against the other (with
        ``lr_check``); see :func:`sgbm_pair`."""
        left, right, n = _inputs(left, right, max_disparity)
        d_left = self._match(left, right, n)
        d_right = self._match(*_flipped(left, right), n)[:, ::-1]
        return self._result(d_left, d_right, "left"), self._result(d_right, d_left, "right")

    def _match(self, left: np.ndarray, right: np.ndarray, num_disparities: int) -> np.ndarray:
        """OpenCV's disparity of ``left`` against ``right``: (H, W) float32 px, NaN = invalid."""
        import cv2

        s = self.spec
        area = (left.shape[2] if left.ndim == 3 else 1) * s.block_size ** 2
        matcher = cv2.StereoSGBM_create(
            minDisparity=0, numDisparities=num_disparities, blockSize=s.block_size,
            P1=s.p1 if s.p1 is not None else 8 * area,
            P2=s.p2 if s.p2 is not None else 32 * area,
            disp12MaxDiff=-1 if s.disp12_max_diff is None else s.disp12_max_diff,
            uniquenessRatio=s.uniqueness_ratio, speckleWindowSize=s.speckle_window,
            speckleRange=s.speckle_range, mode=getattr(cv2, _MODES[s.mode]))
        if s.pad:  # a full search range for the leftmost columns (edge pixels repeated)
            widths = ((0, 0), (num_disparities, 0)) + ((0, 0),) * (left.ndim - 2)
            left, right = np.pad(left, widths, mode="edge"), np.pad(right, widths, mode="edge")
        raw = matcher.compute(left, right)[:, num_disparities if s.pad else 0:]
        disparity = raw.astype(np.float32) / DISP_SCALE
        disparity[raw < 0] = np.nan  # below minDisparity = 0
        return disparity

    def _result(self, own: np.ndarray, other: np.ndarray | None, side: str
                ) -> ClassicalDisparity:
        valid = np.isfinite(own)
        penalty = _local_std(own, valid, max(self.spec.block_size, 3))
        if other is not None and self.spec.lr_check:
            gap = disagreement(own, other, side)
            valid &= gap <= self.spec.lr_tolerance
            penalty = penalty + np.where(valid, gap, 0.0)
        confidence = np.where(valid, np.exp(-penalty / self.spec.confidence_scale), 0.0)
        return ClassicalDisparity(np.where(valid, own, 0.0).astype(np.float32),
                                  confidence.astype(np.float32), valid)

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={v!r}" for k, v in self.spec.model_dump().items() if k != "type")
        return f"SGBM({fields})"


def sgbm(left: np.ndarray, right: np.ndarray, max_disparity: float, **options: object
         ) -> ClassicalDisparity:
    """The left view's disparity by OpenCV SGBM with a left-right check (module docstring).

    Args:
        left, right: a rectified pair, uint8 ``(H, W, 3)`` or ``(H, W)``, or floats in
            [0, 1] of those shapes (converted to uint8); the same shape and dtype.
        max_disparity: the largest disparity searched, px; rounded up to a multiple of 16.
            The image must be wider than the rounded value.
        **options: the fields of :class:`SGBMSpec` (``block_size``, ``lr_check``, ...).

    Returns:
        :class:`ClassicalDisparity` of the left view: disparity (H, W) float32 px, 0 where
        invalid; confidence (H, W) float32 in [0, 1]; valid (H, W) bool. With ``pad`` (the
        default) the leftmost columns are matched too, and those whose match would lie left
        of the right image fail the left-right check; without, the leftmost
        ``numDisparities`` columns are invalid.

    Raises:
        ValueError / TypeError: naming the argument, for a bad image or range.
    """
    return SGBM(**options)(left, right, max_disparity)


def sgbm_pair(left: np.ndarray, right: np.ndarray, max_disparity: float, **options: object
              ) -> tuple[ClassicalDisparity, ClassicalDisparity]:
    """Both views' disparities ``(left view, right view)``, each checked against the other.

    The same arguments as :func:`sgbm`; two SGBM runs in all (the left run alone costs as
    much as :func:`sgbm` without the check). The right view's unmatched pixels are at its
    right border.
    """
    return SGBM(**options).pair(left, right, max_disparity)


def num_disparities(max_disparity: float, width: int | None = None) -> int:
    """OpenCV's ``numDisparities`` for ``max_disparity`` px: rounded up to a multiple of 16.

    Raises:
        ValueError: ``max_disparity`` not a positive finite number, or (given ``width``) the
            rounded range not narrower than the image.
    """
    n = DISP_SCALE * math.ceil(search_range(max_disparity) / DISP_SCALE)
    if width is not None and n >= width:
        raise InputError(f"max_disparity: expected a range narrower than the image's width "
                         f"({width} px) once rounded up to a multiple of 16, got "
                         f"{max_disparity} -> {n}")
    return n


def _inputs(left: object, right: object, max_disparity: float
            ) -> tuple[np.ndarray, np.ndarray, int]:
    """The pair as uint8 arrays and OpenCV's ``numDisparities``, after checking them."""
    left, right = pair_inputs(left, right)
    return left, right, num_disparities(max_disparity, left.shape[1])


def _flipped(left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mirrored pair whose left-view disparity is the right view's, mirrored."""
    return np.ascontiguousarray(right[:, ::-1]), np.ascontiguousarray(left[:, ::-1])


def _local_std(disparity: np.ndarray, valid: np.ndarray, window: int) -> np.ndarray:
    """Standard deviation (px) of the valid disparities in the ``window`` x ``window``
    neighbourhood of each pixel (0 where there are none)."""
    area = window * window
    d = np.where(valid, disparity, 0.0).astype(np.float64)
    count = np.rint(ndimage.uniform_filter(valid.astype(np.float64), window, mode="constant")
                    * area)
    total = ndimage.uniform_filter(d, window, mode="constant") * area
    square = ndimage.uniform_filter(d * d, window, mode="constant") * area
    count = np.maximum(count, 1.0)
    mean = total / count
    return np.sqrt(np.clip(square / count - mean * mean, 0.0, None))
