"""Evaluating a model on a dataset with ground truth: the paper's metric table.

:func:`evaluate_model` runs :func:`lsn.pipeline.inference.predict` on every frame of a dataset that
has ground truth (``gt_left``), accumulates the metrics of :mod:`lsn.metrics` (both
bad-pixel definitions: the pure threshold ``bad*`` and KITTI's ``> tau px and > 5 %``
``kitti_bad*``), pooled over all pixels and averaged per image, for the regions the
ground truth allows (``all``; ``noc`` and ``occ`` with non-occluded ground truth), and the
same for the input Lidar itself where frames have Lidar (the paper's "Lidar" row:
its density and error). :func:`format_table` prints it, rows = metrics.

Example:
    >>> from lsn.data import Kitti2015
    >>> import lsn
    >>> results = evaluate_model(lsn.create_model(pretrained=True),
    ...                          Kitti2015("data/kitti2015"))          # doctest: +SKIP
    >>> print(format_table(results))                                   # doctest: +SKIP
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

import torch

from lsn.errors import InputError
from lsn.metrics import MetricAccumulator

__all__ = ["METRIC_LABELS", "evaluate_model", "format_table"]

METRIC_LABELS = {
    "bad2": "bad-2 (> 2 px)",
    "bad3": "bad-3 (> 3 px)",
    "bad5": "bad-5 (> 5 px)",
    "kitti_bad2": "KITTI bad-2 (> 2 px & > 5 %)",
    "kitti_bad3": "KITTI bad-3 (> 3 px & > 5 %)",
    "kitti_bad5": "KITTI bad-5 (> 5 px & > 5 %)",
    "d1_all": "D1 (KITTI 2015)",
    "epe": "EPE (px)",
    "abs_rel": "Abs Rel",
    "sq_rel": "Sq Rel (m)",
    "rmse": "RMSE (m)",
    "delta1": "delta < 1.25",
    "density": "density",
}
"""Display names of the metrics, in the table's row order."""


def _clean(value: float) -> float | None:
    """nan (nothing to evaluate) as None, so the JSON is standard."""
    return None if isinstance(value, float) and math.isnan(value) else value


def _summary(acc: MetricAccumulator) -> dict[str, dict[str, dict[str, float | None]]]:
    return {region: {kind: {k: _clean(v) for k, v in metrics.items()}
                     for kind, metrics in value.items()}
            for region, value in acc.summary().items()}


def evaluate_model(net: torch.nn.Module, dataset: Any, *, max_frames: int | None = None,
                   bf16: bool = False, clean_lidar: bool | None = None, scale: float = 1.0,
                   classical: Any = None, progress: bool = False,
                   on_frame: Callable[[dict], None] | None = None) -> dict[str, Any]:
    """The paper's metrics of ``net`` on ``dataset`` (frames without ``gt_left`` skipped).

    Args:
        net: a :class:`~lsn.model.LidarStereoNet` (see :func:`lsn.create_model`).
        dataset: any lsn dataset (samples as :mod:`lsn.data.sample`), untransformed.
        max_frames: evaluate the first ``max_frames`` frames with ground truth only.
        bf16, clean_lidar, scale: as :func:`lsn.predict`.
        classical: None scores the network alone (:func:`lsn.predict`); a classical matcher
            (``"census-sgm"``, ``"sgbm"``, a :data:`lsn.CLASSICAL` spec) scores :func:`lsn.fuse`
            with ``net`` merged with it (what ``lsn infer`` writes and ``docs/accuracy.md``
            reports).
        progress: a progress bar on stderr.
        on_frame: called with each frame's record (``name``, ``seconds``, ``metrics``).

    Returns:
        A JSON-ready dict::

            {"frames": N, "skipped_no_gt": K, "seconds": s,
             "model": {region: {"pooled": {metric: value}, "mean": {...}}},
             "lidar": {...} (only where frames have Lidar),
             "per_image": [{"name", "seconds", "lidar_points", "metrics": {...}}],
             "options": {"bf16", "clean_lidar", "scale", "classical"}}

        Metric values are fractions (bad pixels, density, delta), px (EPE) or m (RMSE, Sq
        Rel); None where nothing could be evaluated.

    Raises:
        ValueError: the dataset has no frame with ground truth.
    """
    from lsn.pipeline.fusion import fuse
    from lsn.pipeline.inference import predict
    from lsn.progress import progress as progress_bar

    if max_frames is not None and max_frames < 1:
        raise InputError(f"max_frames: expected a positive number or None, got {max_frames}")
    model_acc, lidar_acc = MetricAccumulator(), MetricAccumulator()
    per_image: list[dict[str, Any]] = []
    skipped = 0
    start = time.perf_counter()
    total = len(dataset) if max_frames is None else min(len(dataset), max_frames)
    bar = progress_bar(range(len(dataset)), total=total, desc="eval", enabled=progress)
    for index in bar:
        if len(per_image) == total:
            break
        sample = dataset[index]
        if "gt_left" not in sample:
            skipped += 1
            continue
        frame_start = time.perf_counter()
        lidar_left = sample["lidar_left"]
        has_lidar = bool((lidar_left > 0).any())
        lidars = (lidar_left, sample["lidar_right"]) if has_lidar else (None, None)
        if classical is None:
            pred = predict(net, sample["left"], sample["right"], *lidars, bf16=bf16,
                           clean_lidar=clean_lidar, scale=scale).cpu()
        else:
            pred = torch.from_numpy(fuse(
                sample["left"], sample["right"], *lidars, model=net, classical=classical,
                bf16=bf16, clean_lidar=clean_lidar, scale=scale, progress=False))[None, None]
        kw = dict(focal=sample["focal"], baseline=sample["baseline"],
                  doffs=sample.get("doffs", 0.0), gt_noc=sample.get("gt_noc_left"),
                  names=sample["name"])
        metrics = model_acc.update(pred, sample["gt_left"][None], **kw)[0]
        record = {"name": sample["name"], "seconds": time.perf_counter() - frame_start,
                  "lidar_points": int((lidar_left > 0).sum()),
                  "metrics": {k: _clean(v) for k, v in metrics.items()}}
        if has_lidar:
            lidar_metrics = lidar_acc.update(lidar_left[None], sample["gt_left"][None], **kw)[0]
            record["lidar_metrics"] = {k: _clean(v) for k, v in lidar_metrics.items()}
        per_image.append(record)
        if on_frame is not None:
            on_frame(record)
        if progress and hasattr(bar, "set"):
            bar.set(kitti_bad3=f"{metrics['kitti_bad3']:.4f}")
    if not per_image:
        raise InputError(f"dataset: none of its {len(dataset)} frames has ground truth "
                         "(gt_left); lsn eval needs a dataset with ground-truth disparity")
    results: dict[str, Any] = {
        "frames": len(per_image), "skipped_no_gt": skipped,
        "seconds": time.perf_counter() - start,
        "model": _summary(model_acc),
    }
    if len(lidar_acc):
        results["lidar"] = _summary(lidar_acc)
    results["per_image"] = per_image
    results["options"] = {"bf16": bool(bf16), "clean_lidar": clean_lidar,
                          "scale": float(scale), "classical": classical}
    return results


def _format(value: float | None, metric: str) -> str:
    if value is None:
        return "-"
    if metric in ("epe", "rmse", "sq_rel"):
        return f"{value:.3f}"
    return f"{value:.4f}"


def format_table(results: dict[str, Any], title: str | None = None) -> str:
    """The metric table of :func:`evaluate_model`'s results as text.

    Rows are the metrics (:data:`METRIC_LABELS`); columns are ``<what> <region>
    pooled|mean`` for the model and, where there was Lidar, the input Lidar.
    """
    columns: list[tuple[str, dict[str, float | None]]] = []
    for what in ("model", "lidar"):
        for region, kinds in results.get(what, {}).items():
            for kind in ("pooled", "mean"):
                columns.append((f"{what} {region} {kind}", kinds[kind]))
    if not columns:
        raise InputError("results: expected evaluate_model's output with a 'model' entry, got "
                         f"keys {sorted(results)}")
    metrics = [m for m in METRIC_LABELS if m in columns[0][1]]
    metrics += [m for m in columns[0][1] if m not in metrics]
    label_width = max(len("metric"), *(len(METRIC_LABELS.get(m, m)) for m in metrics))
    widths = [max(len(name), 8) for name, _ in columns]
    lines = []
    if title:
        lines.append(title)
    lines.append("  ".join(["metric".ljust(label_width)]
                           + [name.rjust(w) for (name, _), w in zip(columns, widths)]))
    lines.append("-" * len(lines[-1]))
    for metric in metrics:
        cells = [_format(values.get(metric), metric).rjust(w)
                 for (_, values), w in zip(columns, widths)]
        lines.append("  ".join([METRIC_LABELS.get(metric, metric).ljust(label_width)] + cells))
    frames = results.get("frames")
    if frames is not None:
        lines.append(f"{frames} frame(s); pooled = over all pixels, mean = per image then "
                     "averaged; bad-N = error > N px, KITTI bad-N also > 5 % of the ground "
                     "truth")
    return "\n".join(lines)
