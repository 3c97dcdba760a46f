"""The paper's evaluation metrics, per image and pooled over a data set.

Disparity metrics, over pixels with ground truth (``gt > 0``) and a prediction (``pred > 0``,
finite), ``e = |pred - gt|`` in pixels:

- ``bad2``, ``bad3``, ``bad5``: fraction with ``e > tau`` (a pure threshold).
- ``kitti_bad2``, ``kitti_bad3``, ``kitti_bad5``: fraction with ``e > tau`` **and**
  ``e > 5 % of gt``, KITTI's rule. The authors' released evaluation used this one, so the
  paper's ``> 3 px`` column (0.0198 on KITTI 141) is ``kitti_bad3``.
- ``d1_all``: KITTI 2015's D1 (``e > 3 px`` and ``> 5 %``), i.e. ``kitti_bad3``.
- ``epe``: mean ``e``.
- ``density``: fraction of the pixels with ground truth that have a prediction (the paper's
  7.27 % for the raw Lidar, 100 % for dense methods). Error metrics only count those.

Depth metrics (Eigen et al.), with depth ``d = f B / (D + doffs)`` clamped to [1e-3, 80] m
for prediction and ground truth alike, as the released evaluation did: ``abs_rel`` =
mean ``|d - d*| / d*``, ``sq_rel`` = mean ``(d - d*)^2 / d*``, ``rmse`` = sqrt(mean
``(d - d*)^2``) in metres, ``delta1`` = fraction with ``max(d / d*, d* / d) < 1.25``.

Averaging: :func:`evaluate` and :meth:`MetricAccumulator.mean` average per-image values
over images (as the released evaluation did on KITTI 141); :meth:`MetricAccumulator.pooled`
pools all pixels of all images first. Regions: ``all`` (every pixel with ground truth,
KITTI's ``disp_occ``), ``noc`` (non-occluded ground truth, ``disp_noc``) and ``occ`` (the
occluded pixels: ground truth in ``all`` but not in ``noc``).

The paper's own protocol (:data:`PAPER_METRICS`, ``lsn eval --protocol paper``) is these
same metrics on the ``noc`` region, averaged per image, with KITTI's fixed camera for depth.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch
from torch import Tensor

from lsn.errors import InputError, InputTypeError

MIN_DEPTH = 1e-3
MAX_DEPTH = 80.0
THRESHOLDS = (2.0, 3.0, 5.0)
KITTI_RELATIVE = 0.05
DELTA = 1.25
REGIONS = ("all", "noc", "occ")
PAPER_METRICS = ("abs_rel", "kitti_bad2", "kitti_bad3", "kitti_bad5", "delta1", "density")
"""The columns of the paper's Table 1, in its order: Abs Rel, > 2 / 3 / 5 px (KITTI's rule:
also > 5 % of the truth), delta < 1.25 and density. The authors' released evaluation
(``inference_matlab/Inference_kitti141.m``) averaged them per image over ``disp_noc_0``."""


def _maps(x: object, name: str) -> Tensor:
    """A disparity map or batch as a float64 ``(B, H, W)`` tensor."""
    if isinstance(x, np.ndarray):
        x = torch.from_numpy(np.asarray(x))
    if not isinstance(x, Tensor):
        raise InputTypeError(f"{name}: expected a torch.Tensor or NumPy array, got {type(x).__name__}")
    if x.dim() == 4 and x.shape[1] == 1:
        x = x[:, 0]
    elif x.dim() == 2:
        x = x[None]
    if x.dim() != 3:
        raise InputError(f"{name}: expected shape (H, W), (1, H, W), (B, H, W) or (B, 1, H, W), "
                         f"got {tuple(x.shape)}")
    return x.detach().to(torch.float64)


def _per_image(value: object, name: str, batch: int, device: torch.device) -> Tensor:
    """A float or a length-B sequence as a ``(B, 1, 1)`` float64 tensor."""
    t = torch.as_tensor(value, dtype=torch.float64).to(device).flatten()
    if t.numel() == 1:
        t = t.expand(batch)
    if t.numel() != batch:
        raise InputError(f"{name}: expected a number or {batch} values (one per image), got "
                         f"{t.numel()}")
    return t.view(batch, 1, 1)


def _depth(disparity: Tensor, fb: Tensor, doffs: Tensor) -> Tensor:
    shifted = (disparity + doffs).clamp(min=torch.finfo(torch.float64).tiny)
    return (fb / shifted).clamp(MIN_DEPTH, MAX_DEPTH)


def _names(thresholds: Sequence[float]) -> list[str]:
    return ([f"bad{t:g}" for t in thresholds] + [f"kitti_bad{t:g}" for t in thresholds]
            + ["d1_all", "epe", "abs_rel", "sq_rel", "rmse", "delta1", "density"])


def image_statistics(pred: object, gt: object, *, focal: object, baseline: object,
               mask: object = None, doffs: object = 0.0,
               thresholds: Sequence[float] = THRESHOLDS) -> Tensor:
    """Per-image sums from which every metric follows, ``(B, 2 + 2 T + 8)`` float64.

    Columns: pixels with ground truth, pixels evaluated, then counts of pure bad pixels and
    KITTI bad pixels per threshold, D1 count, and the sums of ``e``, absolute relative,
    squared relative and squared depth errors, and the ``delta < 1.25`` count. Use
    :func:`metrics_from_statistics` on one row (per image) or their column sum (pooled).
    """
    p, g = _maps(pred, "pred"), _maps(gt, "gt")
    if p.shape != g.shape:
        raise InputError(f"pred: expected the shape of gt (B, H, W) = {tuple(g.shape)}, got "
                         f"{tuple(p.shape)}")
    batch = g.shape[0]
    has_gt = torch.isfinite(g) & (g > 0)
    if mask is not None:
        m = _maps(mask, "mask").to(torch.bool)
        if m.shape[-2:] != g.shape[-2:] or m.shape[0] not in (1, batch):
            raise InputError(f"mask: expected the shape of gt {tuple(g.shape)}, got "
                             f"{tuple(m.shape)}")
        has_gt &= m
    valid = has_gt & torch.isfinite(p) & (p > 0)
    fb = (_per_image(focal, "focal", batch, g.device)
          * _per_image(baseline, "baseline", batch, g.device))
    off = _per_image(doffs, "doffs", batch, g.device)
    if not bool((fb > 0).all()):
        raise InputError(f"focal, baseline: expected positive numbers, got focal * baseline = "
                         f"{fb.flatten().tolist()}")
    p = torch.where(valid, p, torch.ones_like(p))
    g = torch.where(valid, g, torch.ones_like(g))
    error = (p - g).abs()
    relative = error > KITTI_RELATIVE * g
    d, d_gt = _depth(p, fb, off), _depth(g, fb, off)
    ratio = torch.maximum(d / d_gt, d_gt / d)
    columns = [has_gt, valid]
    columns += [valid & (error > t) for t in thresholds]
    columns += [valid & (error > t) & relative for t in thresholds]
    columns += [valid & (error > 3.0) & relative]
    zero = torch.zeros_like(error)
    columns += [torch.where(valid, v, zero) for v in (
        error, (d - d_gt).abs() / d_gt, (d - d_gt) ** 2 / d_gt, (d - d_gt) ** 2)]
    columns += [valid & (ratio < DELTA)]
    return torch.stack([c.to(torch.float64).sum(dim=(-2, -1)) for c in columns], dim=1)


def metrics_from_statistics(stats: Tensor, thresholds: Sequence[float] = THRESHOLDS
                            ) -> dict[str, float]:
    """The metrics (module docstring) from one row of :func:`image_statistics` or a sum of rows.

    With no evaluated pixel the error metrics are nan; with no ground truth density is too.
    """
    stats = stats.to(torch.float64).flatten().tolist()
    k = len(thresholds)
    has_gt, n = stats[0], stats[1]
    counts = stats[2:2 + 2 * k + 1]
    epe, abs_rel, sq_rel, sq_err, delta = stats[2 + 2 * k + 1:]

    def mean(value: float) -> float:
        return value / n if n > 0 else math.nan

    values = [mean(c) for c in counts]
    values += [mean(epe), mean(abs_rel), mean(sq_rel), math.sqrt(mean(sq_err)) if n > 0 else
               math.nan, mean(delta), n / has_gt if has_gt > 0 else math.nan]
    return dict(zip(_names(thresholds), values))


def evaluate(pred: object, gt: object, *, focal: object, baseline: object, mask: object = None,
             doffs: object = 0.0, thresholds: Sequence[float] = THRESHOLDS) -> dict[str, float]:
    """The paper's metrics of a prediction against ground truth.

    Args:
        pred: predicted disparity, pixels, ``(H, W)`` or ``(B, 1, H, W)`` (tensor or array);
            0 or non-finite = no prediction.
        gt: ground-truth disparity, same shape, 0 = unknown.
        focal, baseline: px and m, for depth: a number or one per image.
        mask: optional boolean mask, True = evaluate (e.g. a region of interest).
        doffs: principal-point offset for depth ``f B / (D + doffs)`` (Middlebury).
        thresholds: the bad-pixel thresholds, px.

    Returns:
        ``{"bad2", "bad3", "bad5", "kitti_bad2", ..., "d1_all", "epe", "abs_rel", "sq_rel",
        "rmse", "delta1", "density"}``: floats, averaged over the images of a batch
        (images with nothing to evaluate are left out; all nan if none is left).

    Example:
        >>> gt = torch.full((4, 4), 10.0)
        >>> evaluate(gt + 4.0, gt, focal=700.0, baseline=0.5)["bad3"]
        1.0
    """
    stats = image_statistics(pred, gt, focal=focal, baseline=baseline, mask=mask, doffs=doffs,
                             thresholds=thresholds)
    return _average([metrics_from_statistics(row, thresholds) for row in stats],
                    _names(thresholds))


def _average(rows: list[dict[str, float]], names: list[str]) -> dict[str, float]:
    out = {}
    for name in names:
        values = [r[name] for r in rows if not math.isnan(r[name])]
        out[name] = sum(values) / len(values) if values else math.nan
    return out


def occluded_mask(gt: object, gt_noc: object) -> Tensor:
    """Pixels with ground truth in ``gt`` but not in ``gt_noc``: the occluded ones, (B, H, W)."""
    g, n = _maps(gt, "gt"), _maps(gt_noc, "gt_noc")
    if g.shape != n.shape:
        raise InputError(f"gt_noc: expected the shape of gt {tuple(g.shape)}, got "
                         f"{tuple(n.shape)}")
    return (torch.isfinite(g) & (g > 0)) & ~(torch.isfinite(n) & (n > 0))


def evaluate_regions(pred: object, gt: object, gt_noc: object, *, focal: object,
                     baseline: object, doffs: object = 0.0,
                     thresholds: Sequence[float] = THRESHOLDS) -> dict[str, dict[str, float]]:
    """:func:`evaluate` on the regions ``all`` (``gt``), ``noc`` (``gt_noc``) and ``occ``."""
    kw = dict(focal=focal, baseline=baseline, doffs=doffs, thresholds=thresholds)
    return {"all": evaluate(pred, gt, **kw), "noc": evaluate(pred, gt_noc, **kw),
            "occ": evaluate(pred, gt, mask=occluded_mask(gt, gt_noc), **kw)}


class MetricAccumulator:
    """Metrics over a data set: per image, averaged over images, and pooled over pixels.

    Example:
        >>> acc = MetricAccumulator()
        >>> for sample, pred in results:  # doctest: +SKIP
        ...     acc.update(pred, sample["gt_left"], gt_noc=sample.get("gt_noc_left"),
        ...                focal=sample["focal"], baseline=sample["baseline"])
        >>> acc.mean()["kitti_bad3"], acc.pooled("noc")["abs_rel"]  # doctest: +SKIP
    """

    def __init__(self, thresholds: Sequence[float] = THRESHOLDS):
        self.thresholds = tuple(float(t) for t in thresholds)
        self.reset()

    def reset(self) -> None:
        self._stats: dict[str, list[Tensor]] = {region: [] for region in REGIONS}
        self.names: list[str] = []

    def update(self, pred: object, gt: object, *, focal: object, baseline: object,
               gt_noc: object = None, mask: object = None, doffs: object = 0.0,
               names: Sequence[str] | str | None = None) -> list[dict[str, float]]:
        """Add a batch (arguments as :func:`evaluate`); ``gt_noc`` adds the ``noc`` and ``occ``
        regions. Returns the per-image metrics of region ``all`` for this batch."""
        kw = dict(focal=focal, baseline=baseline, doffs=doffs, thresholds=self.thresholds)
        stats = image_statistics(pred, gt, mask=mask, **kw)
        self._stats["all"].append(stats)
        if gt_noc is not None:
            self._stats["noc"].append(image_statistics(pred, gt_noc, mask=mask, **kw))
            occ = occluded_mask(gt, gt_noc)
            if mask is not None:
                occ &= _maps(mask, "mask").to(torch.bool)
            self._stats["occ"].append(image_statistics(pred, gt, mask=occ, **kw))
        batch_names = [names] if isinstance(names, str) else list(names or [])
        start = len(self.names)
        self.names += batch_names + [f"#{start + i}" for i in range(len(batch_names), len(stats))]
        return [metrics_from_statistics(row, self.thresholds) for row in stats]

    def __len__(self) -> int:
        return len(self.names)

    def _rows(self, region: str) -> Tensor:
        if region not in REGIONS:
            raise InputError(f"region: expected one of {REGIONS}, got {region!r}")
        if not self._stats[region]:
            raise InputError(f"region {region!r}: no images accumulated"
                             + (" (pass gt_noc= to update)" if region != "all" else ""))
        return torch.cat(self._stats[region])

    def per_image(self, region: str = "all") -> list[dict[str, float]]:
        """Each image's metrics, in the order added."""
        return [metrics_from_statistics(row, self.thresholds) for row in self._rows(region)]

    def mean(self, region: str = "all") -> dict[str, float]:
        """Per-image metrics averaged over images (images with nothing evaluated left out)."""
        return _average(self.per_image(region), _names(self.thresholds))

    def pooled(self, region: str = "all") -> dict[str, float]:
        """Metrics over all evaluated pixels of all images together."""
        return metrics_from_statistics(self._rows(region).sum(dim=0), self.thresholds)

    def summary(self) -> dict[str, dict[str, dict[str, float]]]:
        """``{region: {"mean": metrics, "pooled": metrics}}`` for each accumulated region."""
        return {region: {"mean": self.mean(region), "pooled": self.pooled(region)}
                for region in REGIONS if self._stats[region]}


SPARSIFICATION_STEPS = 20
"""Points of a sparsification curve: 0, 5, ..., 95 % of the pixels removed."""


def sparsification(error: object, confidence: object, *, threshold: float = 3.0,
                   steps: int = SPARSIFICATION_STEPS) -> tuple[np.ndarray, float]:
    """The sparsification curve of a confidence: the least confident pixels removed first,
    the share of the rest off by more than ``threshold`` px, and its area.

    Args:
        error: ``|pred - gt|`` (N,) or any shape, px, of the judged pixels (finite).
        confidence: the same shape; higher is surer. Ties keep the input's order.
        threshold: bad-``threshold`` is followed (3: bad-3).
        steps: the curve's points: fractions ``0, 1/steps, ..., (steps - 1)/steps`` removed.

    Returns:
        ``(curve, auc)``: (steps,) float64 bad-threshold of the kept pixels at each
        fraction removed, and its mean (the area under the curve over [0, 1), by the
        rectangle rule). The oracle curve is ``sparsification(error, -error)``; a random
        confidence's is flat at bad-threshold of all pixels.

    Example:
        >>> error = np.array([5.0, 0.0, 4.0, 1.0])
        >>> sparsification(error, -error, steps=4)[0].tolist()   # the oracle
        [0.5, 0.3333333333333333, 0.0, 0.0]
    """
    error = np.asarray(error, np.float64).ravel()
    confidence = np.asarray(confidence, np.float64).ravel()
    if error.shape != confidence.shape:
        raise InputError(f"confidence: expected the shape of error {error.shape}, got "
                         f"{confidence.shape}")
    if error.size == 0:
        raise InputError("error: expected at least one judged pixel, got none")
    if not (np.isfinite(error).all() and np.isfinite(confidence).all()):
        raise InputError("error, confidence: expected finite values")
    if int(steps) != steps or steps < 1:
        raise InputError(f"steps: expected a whole number >= 1, got {steps!r}")
    bad = (error[np.argsort(-confidence, kind="stable")] > threshold).astype(np.float64)
    kept_bad = np.cumsum(bad)  # bad pixels among the i + 1 surest
    n = bad.size
    kept = [max(1, int(round(n * (1 - k / steps)))) for k in range(int(steps))]
    curve = np.array([kept_bad[m - 1] / m for m in kept])
    return curve, float(curve.mean())


CALIBRATION_BINS = 10
"""Equal-width bins of a reliability diagram and its expected calibration error."""


def reliability(confidence: object, right: object, *, bins: int = CALIBRATION_BINS
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The reliability diagram of a probability: ``(mean p, share right, count)`` per bin.

    Args:
        confidence: (N,) or any shape, a probability in [0, 1] that each pixel is right.
        right: the same shape, whether it is (bool or 0/1; e.g. within 3 px of the truth).
        bins: equal-width bins of [0, 1]; an empty bin gives nan, nan, 0.

    Returns:
        Three (bins,) float64 arrays.
    """
    p = np.asarray(confidence, np.float64).ravel()
    right = np.asarray(right, np.float64).ravel()
    if p.shape != right.shape:
        raise InputError(f"right: expected the shape of confidence {p.shape}, got {right.shape}")
    if p.size == 0 or not np.isfinite(p).all() or p.min() < 0 or p.max() > 1:
        raise InputError("confidence: expected at least one finite probability, all in [0, 1]")
    if int(bins) != bins or bins < 1:
        raise InputError(f"bins: expected a whole number >= 1, got {bins!r}")
    index = np.minimum((p * bins).astype(int), bins - 1)
    count = np.bincount(index, minlength=bins).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_p = np.bincount(index, p, bins) / count
        share = np.bincount(index, right, bins) / count
    return mean_p, share, count


def expected_calibration_error(confidence: object, right: object, *,
                               bins: int = CALIBRATION_BINS) -> float:
    """ECE (Naeini et al., AAAI 2015): the mean over pixels of |share right - mean p| of
    their bin of :func:`reliability`; 0 for a calibrated probability.

    Example:
        >>> round(expected_calibration_error([0.9] * 4 + [0.1], [1, 1, 1, 0, 0], bins=2), 6)
        0.14
    """
    mean_p, share, count = reliability(confidence, right, bins=bins)
    filled = count > 0
    return float((count[filled] * np.abs(share - mean_p)[filled]).sum() / count.sum())
