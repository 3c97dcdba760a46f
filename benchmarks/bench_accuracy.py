"""Accuracy on real scenes: lsn against every classical row, with intervals (issues 11, 28).

For every scene of a split of the real validation set (:mod:`lsn.data.validation`: ``report``
by default, what the README and ``docs/accuracy.md`` quote; ``tune``, what choices are made
on), at each Lidar seed (``--seeds``: the simulated Lidar's draws; a real scan has one), it
scores, on every judged pixel (``all``) and on the non-occluded ones (``noc``, where the data
tells them apart): bad-2 and bad-3 (off by more than 2 / 3 px), D1 (KITTI's rule: more than
3 px and more than 5% of the truth), EPE (px) and Abs Rel (depth capped at 80 m, the official
protocol, with the scene's own camera), and the seconds each row took, for:

- ``nearest fill``: the Lidar alone, densified by nearest-neighbour interpolation;
- ``IP-Basic``: the Lidar alone, completed by IP-Basic (Ku, Harakeh, Waslander, CRV 2018,
  :mod:`lsn.classical.ip_basic`), the classical depth completion;
- ``SGBM``: OpenCV's SGBM (REFERENCE.md's settings, OpenCV's own left-right check), its
  holes filled from the background side;
- ``SGBM, left-right checked``: the same with lsn's stricter check of both views
  (:mod:`lsn.classical.sgbm`), holes filled likewise: what lsn's stereo-only path builds on;
- ``SGBM + Lidar fill``: SGBM where valid, the nearest Lidar point elsewhere;
- ``census SGM``: census + semi-global matching (:mod:`lsn.classical.census_sgm`, no
  Lidar), holes filled from the background side;
- ``census SGM guided + Lidar fill`` and ``census SGM guided, holes filled``: the same with
  its cost guided by the Lidar (Poggi et al., CVPR 2019), the nearest Lidar point in its
  holes, or the background fill;
- ``VPP + ...``: those matchers on the pair painted with virtual patterns at the Lidar's
  points (Bartolomei et al., ICCV 2023, ``benchmarks/vpp.py``: a peer's method, patent
  pending, not in lsn), unguided (VPP's own setting) and guided;
- ``lsn stereo-only``: :func:`lsn.fuse` without the Lidar;
- ``lsn network``: the fusion network alone (the shipped weights, the range from the
  data, no adaptation, no merge);
- ``lsn.fuse``: :func:`lsn.fuse` at its defaults (its seconds with ``return_details=True``);
  and with the merge that is not its default (the rule, or the learned merge);
- ``oracle``: per pixel, whichever of lsn.fuse's two estimates (the network's, the guided
  census SGM's where valid) is nearer the truth (:func:`lsn.merging.fit.oracle`): the
  ceiling of its merge;
- ``lsn.fuse + N steps``: with ``--adapt N`` (optional: slow);
- ``S2D (Ma & Karaman), supervised ...`` and ``SINet (Uhrig et al.), supervised ...``: the
  supervised depth-completion baselines of the paper's Table 1 (:mod:`lsn.completion`, the
  shipped weights: fitted on the synthetic scenes' ground truth and real KITTI raw frames'
  own scans by ``pretraining/completion/train.py``, never on KITTI ground truth) on the image
  and the Lidar map;

and, on the Lidar's own pixels (``@lidar``): the raw input Lidar against ``lsn.fuse``.

The summary gives each row's mean over the scenes (each scene's mean over its Lidar
densities and seeds first) with a 95% two-stage bootstrap interval over scenes and seeds
(:mod:`lsn.intervals`), and its ratio to the best classical row with that ratio's interval: a
row beats another only where the ratio's interval lies below 1. Then, with ``--per-scene``,
a line per scene version and row (the mean over seeds). ``--json`` keeps every figure, and
with ``--resume`` a run goes on where a stopped one left off. ``--rows`` runs only the named
rows (a name, or the start of one: ``--rows S2D SINet``); with ``--resume`` they are added to
the records of the JSON that lack them, every other figure kept as it is (a row added to a
run that was made once, without running the rest again).

    python benchmarks/bench_accuracy.py --split report --seeds 0 1 2 --per-scene \
        --json docs/accuracy-report.json --out docs/accuracy.md
    python benchmarks/bench_accuracy.py --split tune --scenes cones venus --adapt 8
    python benchmarks/bench_accuracy.py --split report --scenes kitti2015_scans --real-lines 64 \
        --rows S2D SINet --resume --json docs/accuracy-report-drives.json --per-scene
    python benchmarks/bench_accuracy.py --synthetic 2 --size 64 128   # no shared data needed
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
import torch

import lsn
import vpp  # beside this script: the peer's virtual patterns
from lsn.classical.census_sgm import census_sgm
from lsn.classical.ip_basic import ip_basic
from lsn.classical.sgbm import sgbm
from lsn.completion import create_completion
from lsn.intervals import bootstrap_means, interval, point_mean
from lsn.merging.fit import oracle
from lsn.io import to_uint8
from lsn.metrics import evaluate
from lsn.pipeline.baselines import fill_holes, nearest_fill, sgbm_lidar_fill
from lsn.pipeline.disparity_range import choose_range
from lsn.pipeline.fusion import MERGE

REGIONS = ("all", "noc", "cars", "elsewhere")
METRICS = {"bad2": "bad2", "bad3": "bad3", "d1": "kitti_bad3", "epe": "epe",
           "abs_rel": "abs_rel", "d1_2": "kitti_bad2", "d1_5": "kitti_bad5",
           "delta1": "delta1"}
"""The figures kept per region: name here -> :func:`lsn.metrics.evaluate`'s."""
CLASSICAL_ROWS = ("nearest fill", "IP-Basic", "SGBM", "SGBM, left-right checked",
                  "SGBM + Lidar fill", "census SGM", "census SGM guided + Lidar fill",
                  "census SGM guided, holes filled", "VPP + SGBM + Lidar fill",
                  "VPP + census SGM, holes filled", "VPP + guided census SGM + Lidar fill",
                  "VPP + guided census SGM, holes filled",
                  "census SGM guided by the checked Lidar, holes filled",
                  "VPP + census SGM guided by the checked Lidar, holes filled")
"""Every row without a network: the "best classical row" is the best of these."""
ORACLE = "oracle: per-pixel best of lsn's two"
OTHER_MERGE = ("lsn.fuse, merge=\"confidence\" (the rule)" if MERGE != "confidence"
               else "lsn.fuse, merge=\"learned\"")
"""lsn.fuse with the merge that is not its default."""
LSN_ROWS = ("lsn stereo-only", "lsn network", "lsn.fuse", OTHER_MERGE, ORACLE)
S2D_ROW = "S2D (Ma & Karaman), supervised on synthetic ground truth + KITTI raw scans"
SINET_ROW = "SINet (Uhrig et al.), supervised on synthetic ground truth + KITTI raw scans"
COMPLETION_ROWS = {S2D_ROW: "s2d", SINET_ROW: "sinet"}
"""The supervised depth-completion rows (the paper's Table 1's S2D and SINet) -> their
:mod:`lsn.completion` network, with the shipped weights (not KITTI ground truth: see
``lsn/weights/<network>.json``)."""
NO_LIDAR_ROWS = ("SGBM", "SGBM, left-right checked", "census SGM", "lsn stereo-only")
"""Rows that never read the Lidar: run once per scene and range, shared by its versions."""


def all_rows(adapt: int = 0) -> tuple[str, ...]:
    """Every row :func:`run_scene` makes, in its order."""
    return (CLASSICAL_ROWS + LSN_ROWS + ((f"lsn.fuse + {adapt} steps",) if adapt else ())
            + tuple(COMPLETION_ROWS))


def select_rows(names: list[str], adapt: int = 0) -> list[str]:
    """The rows ``names`` name: each a row's whole name, or else the start of one or more
    (``"S2D"``), in :func:`all_rows`' order.

    Raises:
        ValueError: a name that names no row (listing them).
    """
    rows = all_rows(adapt)
    chosen = set()
    for name in names:
        found = [r for r in rows if r == name] or [r for r in rows if r.startswith(name)]
        if not found:
            raise ValueError(f"--rows: {name!r} names no row; rows: " + "; ".join(rows))
        chosen.update(found)
    return [r for r in rows if r in chosen]


@lru_cache(maxsize=None)
def completion_network(name: str) -> torch.nn.Module:
    """A completion network with its shipped weights, loaded once."""
    return create_completion(name, pretrained=True)


def complete(name: str, left: np.ndarray, lidar: np.ndarray) -> np.ndarray:
    """The dense disparity (px) that completion network ``name`` makes of the image and the
    Lidar map."""
    image = np.repeat(left[..., None], 3, axis=-1) if left.ndim == 2 else left
    image = torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1)[None].float() / 255.0
    with torch.no_grad():
        out = completion_network(name)(image, torch.from_numpy(lidar)[None, None].float())
    return out[0, 0].numpy()


def scores(pred: np.ndarray, scene: Any, mask: np.ndarray | None = None
           ) -> dict[str, dict[str, float] | None]:
    """``region -> {bad2, bad3, d1, epe, abs_rel, ...}`` (:data:`METRICS`) of ``pred`` against
    ``scene.gt`` (``all``), ``scene.gt_noc`` (``noc``), and on KITTI's cars and elsewhere
    (``cars``, ``elsewhere``: its object map); None where the scene lacks what a region
    needs; within ``mask`` if given.

    Every judged pixel counts: a prediction of 0 px or less (or not finite) is scored as
    1e-3 px, not left out (:func:`lsn.metrics.evaluate` skips pixels without a prediction).
    """
    pred = np.nan_to_num(np.asarray(pred, np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    pred = np.maximum(pred, 1e-3)
    out: dict[str, dict[str, float] | None] = {}
    objects = getattr(scene, "objects", None)
    regions = (("all", scene.gt), ("noc", getattr(scene, "gt_noc", None)),
               ("cars", None if objects is None else np.where(objects > 0, scene.gt, 0.0)),
               ("elsewhere", None if objects is None else np.where(objects > 0, 0.0, scene.gt)))
    for region, gt in regions:
        if gt is None or not (gt > 0).any():
            out[region] = None
            continue
        values = evaluate(pred, gt, focal=scene.focal, baseline=scene.baseline,
                          doffs=scene.doffs, mask=mask)
        out[region] = {k: float(values[v]) for k, v in METRICS.items()}
    return out


def _timed(fn: Callable[[], np.ndarray]) -> tuple[np.ndarray, float]:
    start = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - start


def run_scene(scene: Any, adapt: int, shared: dict | None = None, progress: bool = False,
              only: list[str] | None = None) -> dict[str, dict[str, Any]]:
    """Every row for one scene version (``only``: those rows alone): row -> ``{"all": {...},
    "noc": {...} | None, "seconds": s}`` (``lsn.fuse`` also ``"lidar"``: bad-3 of the raw
    Lidar and of the fusion on the Lidar's pixels).

    ``shared`` caches the rows that never read the Lidar (:data:`NO_LIDAR_ROWS`), by scene and
    range, across the versions of a scene: pass the same dict for all of them.
    """
    left, right, lidar = scene.left, scene.right, scene.lidar_left
    # lsn.fuse takes the Lidar as a user gives it: a real scan's points and its calibration
    # (both views projected from the scan), else the map
    given = scene.lidar_input() if hasattr(scene, "lidar_input") else {"lidar_left": lidar}
    has_lidar = bool((lidar > 0).any())
    shared = {} if shared is None else shared
    rows: dict[str, dict[str, Any]] = {}
    d = choose_range(16, scene.gt.shape, lidar=lidar if has_lidar else None, left=left,
                     right=right).max_disparity

    def add(name: str, fn: Callable[[], np.ndarray]) -> np.ndarray | None:
        if only is not None and name not in only:
            return None
        key = (scene.name.partition("@")[0], name, d)
        if name in NO_LIDAR_ROWS and key in shared:
            pred, seconds = shared[key]
        else:
            pred, seconds = _timed(fn)
            if name in NO_LIDAR_ROWS:
                shared[key] = pred, seconds
        rows[name] = {**scores(pred, scene), "seconds": seconds}
        return pred

    def classical(lr_check: bool = False, census: bool = False, guided: bool = False,
                  patterns: bool = False) -> Any:  # run by each row that needs it: a row's
        pair = vpp.virtual_patterns(left, right, lidar) if patterns else (left, right)  # seconds
        if census:                                                     # are its whole cost
            return census_sgm(*pair, max_disparity=d, lidar_left=lidar if guided else None)
        return sgbm(*pair, max_disparity=d, lr_check=lr_check)

    add("nearest fill", lambda: nearest_fill(lidar))
    add("IP-Basic", lambda: ip_basic(lidar, scene.focal, scene.baseline, scene.doffs))
    add("SGBM", lambda: fill_holes(classical().disparity))
    add("SGBM, left-right checked", lambda: fill_holes(classical(lr_check=True).disparity))
    add("SGBM + Lidar fill", lambda: sgbm_lidar_fill(classical(), lidar))
    add("census SGM", lambda: fill_holes(classical(census=True).disparity))
    add("census SGM guided + Lidar fill",
        lambda: sgbm_lidar_fill(classical(census=True, guided=True), lidar))
    add("census SGM guided, holes filled",
        lambda: fill_holes(classical(census=True, guided=True).disparity))
    add("VPP + SGBM + Lidar fill",
        lambda: sgbm_lidar_fill(classical(lr_check=True, patterns=True), lidar))
    add("VPP + census SGM, holes filled",
        lambda: fill_holes(classical(census=True, patterns=True).disparity))
    add("VPP + guided census SGM + Lidar fill",
        lambda: sgbm_lidar_fill(classical(census=True, guided=True, patterns=True), lidar))
    add("VPP + guided census SGM, holes filled",
        lambda: fill_holes(classical(census=True, guided=True, patterns=True).disparity))
    def checked() -> np.ndarray:
        """The Lidar without the points the unguided census SGM's left-right checked pixels
        contradict (more than 3 px off): the classical engineer's filter."""
        found = census_sgm(left, right, max_disparity=d)
        wrong = found.valid & (lidar > 0) & (np.abs(lidar - found.disparity) > 3.0)
        return np.where(wrong, 0.0, lidar).astype(np.float32)

    add("census SGM guided by the checked Lidar, holes filled",
        lambda: fill_holes(census_sgm(left, right, max_disparity=d,
                                      lidar_left=checked()).disparity))

    def vpp_checked() -> np.ndarray:
        kept = checked()
        painted = vpp.virtual_patterns(left, right, kept)
        return fill_holes(census_sgm(*painted, max_disparity=d, lidar_left=kept).disparity)

    add("VPP + census SGM guided by the checked Lidar, holes filled", vpp_checked)
    add("lsn stereo-only", lambda: lsn.fuse(left, right, None, progress=False))
    add("lsn network", lambda: lsn.fuse(left, right, **given, classical=None,
                                       return_details=True, progress=False).network)
    details: dict[str, Any] = {}

    def fuse_with_details() -> Any:  # lsn.fuse's row runs it, the oracle reuses it
        if "result" not in details:
            details["result"] = lsn.fuse(left, right, **given, progress=False,
                                         return_details=True)
        return details["result"]

    fused = add("lsn.fuse", lambda: fuse_with_details().disparity)
    add(OTHER_MERGE, lambda: lsn.fuse(left, right, **given, progress=False,
                                      merge="confidence" if MERGE != "confidence" else "learned"))
    add(ORACLE, lambda: oracle(fuse_with_details().network, fuse_with_details().classical,
                               scene.gt))
    if adapt:
        add(f"lsn.fuse + {adapt} steps", lambda: lsn.fuse(left, right, **given,
                                                          adapt_steps=adapt,
                                                          progress=progress))
    for row, network in COMPLETION_ROWS.items():
        add(row, lambda network=network: complete(network, left, lidar))
    if has_lidar and fused is not None:
        on_lidar = lidar > 0
        raw, ours = scores(lidar, scene, on_lidar)["all"], scores(fused, scene, on_lidar)["all"]
        rows["lsn.fuse"]["lidar"] = {"lidar bad3": raw["bad3"], "fuse bad3": ours["bad3"],
                                     "lidar": raw, "fuse": ours,
                                     "density": float((on_lidar & (scene.gt > 0)).sum()
                                                      / max(int((scene.gt > 0).sum()), 1))}
    return rows


# -- the tables ----------------------------------------------------------------------------------
Record = dict[str, Any]
"""One scene version at one seed: ``scene``, ``version``, ``seed``, ``rows``
(:func:`run_scene`)."""


def _unit(record: Record) -> str:
    """What the intervals draw: the scene, or for a driving frame its drive (the frames of
    one drive are near-copies: drawn as one, their mean)."""
    return record.get("group") or record["scene"]


def _values(records: list[Record], rows: list[str], region: str, metric: str
            ) -> dict[str, dict[str, dict[object, float]]]:
    """``row -> scene -> seed -> value`` (the mean over the scene's versions at that seed;
    a drive's frames are one scene, :func:`_unit`), over the scenes where every row has the
    figure (:mod:`lsn.intervals`' form)."""
    out: dict[str, dict[str, dict[object, list[float]]]] = {r: {} for r in rows}
    for record in records:
        figures = [record["rows"][r].get(region) if r in record["rows"] else None for r in rows]
        if any(f is None or not np.isfinite(f[metric]) for f in figures):
            continue
        for row, f in zip(rows, figures):
            out[row].setdefault(_unit(record), {}).setdefault(record["seed"], []).append(
                f[metric])
    return {row: {scene: {seed: float(np.mean(v)) for seed, v in seeds.items()}
                  for scene, seeds in scenes.items()} for row, scenes in out.items()}


def _lidar_values(records: list[Record], key: str) -> dict[str, dict[object, float]]:
    out: dict[str, dict[object, list[float]]] = {}
    for record in records:
        figure = record["rows"].get("lsn.fuse", {}).get("lidar", {}).get(key)
        if figure is not None and np.isfinite(figure):
            out.setdefault(_unit(record), {}).setdefault(record["seed"], []).append(figure)
    return {scene: {seed: float(np.mean(v)) for seed, v in seeds.items()}
            for scene, seeds in out.items()}


def _cell(mean: float, low: float | None = None, high: float | None = None,
          form: str = "{:.4f}") -> str:
    """A table cell, ``n/a`` where nothing was judged."""
    if not np.isfinite(mean):
        return "n/a"
    text = form.format(mean)
    if low is not None and np.isfinite(low):
        text += f" [{form.format(low)}, {form.format(high)}]"
    return text


def summary_table(records: list[Record], draws: int = 2000) -> tuple[str, dict[str, Any]]:
    """The means with their intervals, a line per row; and the figures, for the verdicts."""
    rows = list(records[0]["rows"])
    columns = [("noc", "bad3"), ("all", "bad3"), ("all", "d1"), ("all", "epe"),
               ("all", "abs_rel")]
    figures: dict[str, Any] = {}
    cells: dict[str, list[str]] = {r: [] for r in rows}
    counts = []
    for region, metric in columns:
        values = _values(records, rows, region, metric)
        counts.append(len(values[rows[0]]))
        if not values[rows[0]]:
            for r in rows:
                cells[r].append("n/a")
            continue
        means = bootstrap_means(values, draws=draws)
        best = min((r for r in CLASSICAL_ROWS if r in rows),
                   key=lambda r: point_mean(values, r), default=None)
        for r in rows:
            mean = point_mean(values, r)
            low, high = interval(means[r])
            cells[r].append(_cell(mean, low, high, "{:.3f}" if metric == "epe" else "{:.4f}"))
            if best is None:  # no classical row run (--rows): no ratio
                continue
            ratio_low, ratio_high = interval(means[r] / means[best])
            figures[(region, metric, r)] = {
                "mean": mean, "low": low, "high": high, "best": best,
                "ratio": mean / point_mean(values, best), "ratio_low": ratio_low,
                "ratio_high": ratio_high}
    header = ["noc bad-3", "all bad-3", "all D1", "all EPE (px)", "all Abs Rel"]
    lines = ["| row | " + " | ".join(f"{h} ({n} scenes)" for h, n in zip(header, counts))
             + " | all bad-3 / best classical | seconds |",
             "|" + " --- |" * (len(header) + 3)]
    for r in rows:
        f = figures.get(("all", "bad3", r))
        ratio = (_cell(f["ratio"], f["ratio_low"], f["ratio_high"], "{:.2f}") + "x"
                 if f else "n/a")
        seconds = np.mean([rec["rows"][r]["seconds"] for rec in records if r in rec["rows"]])
        lines.append(f"| {r} | " + " | ".join(cells[r]) + f" | {ratio} | {seconds:.2f} |")
    return "\n".join(lines), figures


def verdicts(records: list[Record], figures: dict[str, Any], draws: int = 2000) -> list[str]:
    """The comparisons the README quotes, each with its interval and what it allows."""
    def said(name: str, region: str = "all", metric: str = "bad3") -> str:
        f = figures.get((region, metric, name))
        if f is None:
            return f"- {name}, {region} {metric}: n/a (no scene has it)"
        verdict = ("beats it" if f["ratio_high"] < 1 else "loses to it" if f["ratio_low"] > 1
                   else "not told apart from it")
        return (f"- {name} / best classical row ({f['best']}), mean {region} {metric}: "
                f"{f['ratio']:.2f}x [{f['ratio_low']:.2f}, {f['ratio_high']:.2f}]: {verdict}")

    rows = list(records[0]["rows"])
    lines = [said("lsn.fuse"), said("lsn.fuse", "noc"), said("lsn.fuse", "all", "d1"),
             said("lsn.fuse", "all", "epe")] if "lsn.fuse" in rows else []
    lines += [said(row) for row in COMPLETION_ROWS if row in rows]
    for name, other in (("lsn stereo-only", "census SGM"), ("lsn.fuse", "lsn network"),
                        ("lsn.fuse", OTHER_MERGE), ("lsn.fuse", ORACLE)):
        if name not in rows or other not in rows:  # records of a run before the row was
            continue
        values = _values(records, rows, "all", "bad3")
        if not values[name]:
            continue
        pair = {name: values[name], other: values[other]}
        means = bootstrap_means(pair, draws=draws)
        low, high = interval(means[name] / means[other])
        ratio = point_mean(pair, name) / point_mean(pair, other)
        lines.append(f"- {name} / {other}, mean all bad-3: {ratio:.2f}x [{low:.2f}, {high:.2f}]")
    lidar, fused = _lidar_values(records, "lidar bad3"), _lidar_values(records, "fuse bad3")
    if lidar:
        pair = {"fuse": fused, "lidar": lidar}
        means = bootstrap_means(pair, draws=draws)
        low, high = interval(means["fuse"] / means["lidar"])
        ratio = point_mean(pair, "fuse") / point_mean(pair, "lidar")
        lines.append(f"- at the Lidar's pixels, lsn.fuse / raw Lidar, mean bad-3: "
                     f"{point_mean(pair, 'fuse'):.4f} / {point_mean(pair, 'lidar'):.4f} = "
                     f"{ratio:.2f}x [{low:.2f}, {high:.2f}]")
    seconds = [rec["rows"]["lsn.fuse"]["seconds"] for rec in records
               if "lsn.fuse" in rec["rows"]]
    if seconds:
        lines.append(f"- lsn.fuse seconds per scene version: mean {np.mean(seconds):.1f}, max "
                     f"{np.max(seconds):.1f}")
    return lines


def per_scene_table(records: list[Record]) -> str:
    """A line per scene version and row: the mean over its seeds."""
    lines = ["| scene | row | noc bad-3 | all bad-3 | all D1 | all EPE | all Abs Rel | seconds |",
             "|" + " --- |" * 8]
    versions: dict[str, list[Record]] = {}
    for record in records:
        versions.setdefault(record["version"], []).append(record)
    for version, group in versions.items():
        for row in group[0]["rows"]:
            cells = []
            for region, metric in (("noc", "bad3"), ("all", "bad3"), ("all", "d1"),
                                   ("all", "epe"), ("all", "abs_rel")):
                values = [r["rows"][row][region][metric] for r in group
                          if r["rows"][row].get(region) is not None]
                cells.append(_cell(float(np.mean(values)) if values else float("nan"),
                                   form="{:.3f}" if metric == "epe" else "{:.4f}"))
            seconds = np.mean([r["rows"][row]["seconds"] for r in group])
            seeds = f" ({len(group)} seeds)" if len(group) > 1 else ""
            lines.append(f"| {version}{seeds} | {row} | " + " | ".join(cells)
                         + f" | {seconds:.2f} |")
    return "\n".join(lines)


def before_after_table(before: list[Record], after: list[Record], draws: int = 2000) -> str:
    """A line per row both runs have: its mean noc and all bad-3 before and after, and the
    ratio after / before with its 95% paired bootstrap interval, over the scenes and seeds
    both runs judged (the same draws for both)."""
    rows = [r for r in after[0]["rows"] if r in before[0]["rows"]]
    lines = ["| row | noc bad-3 before | after | after / before | all bad-3 before | after | "
             "after / before |", "|" + " --- |" * 7]
    for row in rows:
        cells = []
        for region in ("noc", "all"):
            old = _values(before, [row], region, "bad3")[row]
            new = _values(after, [row], region, "bad3")[row]
            common = {scene: {seed: None for seed in seeds if seed in old.get(scene, {})}
                      for scene, seeds in new.items()}
            common = {scene: seeds for scene, seeds in common.items() if seeds}
            if not common:
                cells += ["n/a"] * 3
                continue
            pair = {"before": {sc: {k: old[sc][k] for k in seeds} for sc, seeds in common.items()},
                    "after": {sc: {k: new[sc][k] for k in seeds} for sc, seeds in common.items()}}
            means = bootstrap_means(pair, draws=draws)
            low, high = interval(means["after"] / means["before"])
            b, a = point_mean(pair, "before"), point_mean(pair, "after")
            cells += [_cell(b), _cell(a), _cell(a / b if b > 0 else float("nan"), low, high,
                                                "{:.2f}") + "x"]
        lines.append(f"| {row} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


PAPER_TABLE_1 = {
    "Input Lidar": ("-", "0.0572", "0.0457", "0.0375", "-", "7.27%"),
    "S2D (Ma & Karaman), supervised": ("0.0665", "0.0849", "0.0659", "0.0430", "0.9626",
                                       "100%"),
    "SINet (Uhrig et al.), supervised": ("0.0659", "0.0908", "0.0660", "0.0456", "0.9576",
                                         "100%"),
    "Probabilistic fusion (Maddern & Newman)": ("-", "-", "0.0591", "-", "-", "99.6%"),
    "CNN fusion (Park et al.), supervised": ("-", "-", "0.0484", "-", "-", "99.8%"),
    "LidarStereoNet, stereo": ("0.0572", "0.0540", "0.0345", "0.0220", "0.9731", "100%"),
    "LidarStereoNet, stereo + Lidar": ("0.0350", "0.0287", "0.0198", "0.0126", "0.9872",
                                       "100%"),
}
"""The paper's Table 1 (KITTI 141, non-occluded pixels ``disp_noc_0``, > N px by KITTI's rule):
Abs Rel, > 2, > 3, > 5 px, delta < 1.25, density."""

PAPER_COLUMNS = (("all", "abs_rel"), ("all", "d1_2"), ("all", "d1"), ("all", "d1_5"),
                 ("all", "delta1"), ("cars", "d1"), ("elsewhere", "d1"))


def frame_bootstrap(values: dict[str, dict[str, dict[object, float]]], draws: int,
                    seed: int = 0) -> dict[str, np.ndarray]:
    """``row -> (draws,)`` resampled means over frames: drives drawn with replacement, then
    each drawn drive's frames, every row on the same draws (paired); the mean pools the
    drawn frames (a frame weighs alike, as the paper's per-image mean)."""
    rows = list(values)
    drives = sorted(values[rows[0]])
    frames = {d: sorted(values[rows[0]][d], key=str) for d in drives}
    rng = np.random.default_rng(seed)
    out = {row: np.empty(draws) for row in rows}
    for i in range(draws):
        picked = [(d, f) for d in rng.choice(drives, len(drives))
                  for f in rng.choice(len(frames[d]), len(frames[d]))]
        for row in rows:
            out[row][i] = np.mean([values[row][d][frames[d][f]] for d, f in picked])
    return out


def paper_table(records: list[Record], draws: int = 2000) -> str:
    """The paper's Table 1 side by side: on the driving frames with their real 64-beam scans
    (``@scan``), each row's mean over frames of Abs Rel, > 2 / 3 / 5 px by KITTI's rule,
    delta < 1.25, D1 on cars and elsewhere (KITTI's object map), the > 3 px interval over
    drives (:func:`frame_bootstrap`: drives, then frames within) and its ratio to the best
    classical row; the input Lidar at its own pixels; then the paper's figures."""
    scans = [r for r in records if r["version"].endswith("@scan") and r.get("group")]
    if not scans:
        return ""
    rows = list(scans[0]["rows"])

    def values(row: str, region: str, metric: str) -> dict[str, dict[object, float]]:
        out: dict[str, dict[object, float]] = {}
        for r in scans:
            f = r["rows"][row].get(region) if row in r["rows"] else None
            if f is not None and np.isfinite(f[metric]):
                out.setdefault(r["group"], {})[r["scene"]] = f[metric]
        return out

    def frame_mean(by_drive: dict[str, dict[object, float]]) -> float:
        found = [x for frames in by_drive.values() for x in frames.values()]
        return float(np.mean(found)) if found else float("nan")

    d1 = {row: values(row, "all", "d1") for row in rows}
    best = min((r for r in CLASSICAL_ROWS if r in rows), key=lambda r: frame_mean(d1[r]),
               default=None)
    means = frame_bootstrap(d1, draws)
    frames = len(scans)
    lines = [f"{frames} frames of {len({r['group'] for r in scans})} drives, the real scan (64 "
             "beams) as the input; all pixels with ground truth (disp_occ_0); > N px by KITTI's "
             "rule (more than N px and 5%); > 3 px [95% interval over drives]; ratio to the best "
             f"classical row ({best or 'none run'}) [95% paired interval]", "",
             "| row | Abs Rel | > 2 px | > 3 px | > 5 px | delta < 1.25 | density | D1 cars | "
             "D1 elsewhere | > 3 px / best classical |", "|" + " --- |" * 10]
    lidar = [r["rows"].get("lsn.fuse", {}).get("lidar", {}) for r in scans]
    lidar = [x for x in lidar if "lidar" in x]
    if lidar:
        cells = [np.mean([x["lidar"][m] for x in lidar]) for m in
                 ("abs_rel", "d1_2", "d1", "d1_5", "delta1")]
        lines.append("| input Lidar, at its own pixels | " + " | ".join(
            _cell(c) for c in cells) + f" | {np.mean([x['density'] for x in lidar]):.2%} | "
            "| | |")
    for row in rows:
        cells = []
        for region, metric in PAPER_COLUMNS:
            mean = frame_mean(values(row, region, metric))
            if (region, metric) == ("all", "d1"):
                low, high = interval(means[row])
                cells.append(_cell(mean, low, high))
            else:
                cells.append(_cell(mean))
            if (region, metric) == ("all", "delta1"):
                cells.append("100%")
        if best is None:
            lines.append(f"| {row} | " + " | ".join(cells) + " | n/a |")
            continue
        low, high = interval(means[row] / means[best])
        ratio = frame_mean(d1[row]) / frame_mean(d1[best])
        lines.append(f"| {row} | " + " | ".join(cells)
                     + f" | {_cell(ratio, low, high, '{:.2f}')}x |")
    lines.append("")
    for name, other in (("lsn.fuse", best), ("lsn.fuse", "lsn network"),
                        ("lsn.fuse", OTHER_MERGE), ("lsn.fuse", ORACLE),
                        *((row, "lsn.fuse") for row in COMPLETION_ROWS)):
        if name in rows and other in rows:
            low, high = interval(means[name] / means[other])
            ratio = frame_mean(d1[name]) / frame_mean(d1[other])
            verdict = ("better" if high < 1 else "worse" if low > 1 else "not told apart")
            lines.append(f"- {name} / {other}, > 3 px: {ratio:.2f}x [{low:.2f}, {high:.2f}]: "
                         f"{verdict}")
    lines += ["", "The paper's Table 1 (KITTI 141, 141 frames, **non-occluded** pixels only, "
              "`disp_noc_0`, which these files lack: all pixels are harder):", "",
              "| row | Abs Rel | > 2 px | > 3 px | > 5 px | delta < 1.25 | density |",
              "|" + " --- |" * 7]
    lines += [f"| {name} | " + " | ".join(cells) + " |" for name, cells in PAPER_TABLE_1.items()]
    return "\n".join(lines)


def table(records: list[Record], per_scene: bool = False, draws: int = 2000) -> str:
    """The summary with intervals and verdicts, then (``per_scene``) the per-scene lines."""
    scenes = dict.fromkeys(_unit(r) for r in records)
    seeds = sorted({r["seed"] for r in records if r["seed"] is not None})
    text, figures = summary_table(records, draws)
    head = (f"{len(scenes)} scenes (a drive's frames one), "
            f"{len(dict.fromkeys(r['version'] for r in records))} "
            f"scene versions (Lidar densities), Lidar seeds {seeds or 'none'}; each cell: the "
            "mean over scenes (each scene's mean over its versions and seeds first) [95% "
            f"bootstrap interval over scenes and seeds, {draws} draws]")
    out = [head, "", text, "", *verdicts(records, figures, draws)]
    paper = paper_table(records, draws)
    if paper:
        out += ["", "## The paper's Table 1 side by side", "", paper]
    if per_scene:
        out += ["", per_scene_table(records)]
    return "\n".join(out)


def synthetic_scenes(count: int, size: tuple[int, int]) -> list[Any]:
    """``count`` scenes from the synthetic generator, in the validation scenes' form (for a
    run without the shared data)."""
    from lsn.data.synthetic import SyntheticScenes
    from lsn.data.validation import ValidationScene

    frames = SyntheticScenes(length=count, size=size, max_disparity=size[1] / 4, seed=99,
                             noise="realistic")
    scenes = []
    for i in range(count):
        s = frames[i]
        image = [to_uint8(s[k], k) for k in ("left", "right")]
        scenes.append(ValidationScene(
            name=f"synthetic/{i}@64", left=image[0], right=image[1],
            lidar_left=s["lidar_left"][0].numpy(), gt=s["gt_left"][0].numpy(),
            focal=float(s["focal"]), baseline=float(s["baseline"]), doffs=0.0, lines=64,
            lidar_wrong=s["outliers_left"][0].numpy(), seed=0))
    return scenes


def _scene_versions(args: argparse.Namespace) -> Iterator[list[Any]]:
    """The scene versions to run, one list per scene (its versions at every seed; a real
    scan at the first seed only)."""
    if args.synthetic:
        for scene in synthetic_scenes(args.synthetic, tuple(args.size)):
            yield [scene]
        return
    from lsn.data.validation import SPLITS, validation_scenes

    for base in SPLITS[args.split]:
        if args.scenes and not any(k in base for k in args.scenes):
            continue
        versions = []
        for i, seed in enumerate(args.seeds):
            found = validation_scenes(split=args.split, seed=seed, names=[base],
                                      lines=args.lines, real_lines=args.real_lines)
            versions += [v for v in found if v.seed is not None or i == 0]
        yield versions


def _save(path: Path, records: list[Record]) -> None:
    from lsn.files import atomic_write_bytes

    atomic_write_bytes(path, (json.dumps(records, separators=(",", ":")) + "\n").encode())


def main(argv: list[str] | None = None) -> str:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--split", choices=("report", "tune"), default="report",
                        help="the validation split (report: what is quoted; tune: what "
                        "choices are made on)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0],
                        help="seeds of the simulated Lidar (a real scan has one)")
    parser.add_argument("--scenes", nargs="+", default=None,
                        help="only scenes whose name contains one of these")
    parser.add_argument("--lines", type=int, nargs="+", default=[64, 16],
                        help="beams of the simulated Lidars")
    parser.add_argument("--real-lines", type=int, nargs="+", default=[64, 32, 16],
                        help="input beams of the real scans (64: all)")
    parser.add_argument("--adapt", type=int, default=0,
                        help="also run lsn.fuse with this many adaptation steps")
    parser.add_argument("--synthetic", type=int, default=0,
                        help="instead of the real scenes: this many synthetic ones")
    parser.add_argument("--size", type=int, nargs=2, default=(96, 192),
                        help="size of the synthetic scenes")
    parser.add_argument("--draws", type=int, default=2000, help="bootstrap draws")
    parser.add_argument("--per-scene", action="store_true",
                        help="also a line per scene version and row")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--json", default=None,
                        help="keep every figure here (written after each scene version)")
    parser.add_argument("--resume", action="store_true",
                        help="with --json: keep its records and run only the missing ones")
    parser.add_argument("--out", default=None, help="also write the table to this file")
    parser.add_argument("--rows", nargs="+", default=None,
                        help="run only these rows (a name or the start of one, e.g. S2D SINet); "
                        "with --resume, added to the records of --json that lack them")
    parser.add_argument("--before", default=None,
                        help="the --json of an earlier run: also a table of each row's bad-3 "
                        "before and after, with the ratio's paired interval")
    args = parser.parse_args(argv)
    only = None
    if args.rows is not None:
        try:
            only = select_rows(args.rows, args.adapt)
        except ValueError as error:
            parser.error(str(error))
    torch.set_num_threads(args.threads)
    records: list[Record] = []
    if args.resume and args.json and Path(args.json).is_file():
        records = json.loads(Path(args.json).read_text())
    done = {(r["version"], r["seed"]): r for r in records}
    for versions in _scene_versions(args):
        shared: dict = {}
        for scene in versions:
            record = done.get((scene.name, scene.seed))
            if record is not None:  # judged before: only the asked rows it lacks
                missing = [r for r in only if r not in record["rows"]] if only else []
                if not missing:
                    continue
                rows = run_scene(scene, args.adapt, shared, only=missing)
                record["rows"].update(rows)
            else:
                rows = run_scene(scene, args.adapt, shared, only=only)
                records.append({"scene": scene.name.partition("@")[0], "version": scene.name,
                                "seed": scene.seed, "rows": rows,
                                "group": getattr(scene, "group", None)})
            print(f"{scene.name} seed {scene.seed}: " + ", ".join(
                f"{k} {v['all']['bad3']:.4f}" for k, v in rows.items()), file=sys.stderr,
                flush=True)
            if args.json:
                _save(Path(args.json), records)
    if not records:
        raise SystemExit("no scene matched --scenes")
    text = table(records, per_scene=args.per_scene, draws=args.draws)
    if args.before:
        before = json.loads(Path(args.before).read_text())
        text += (f"\n\nBefore ({args.before}) and after, on the scenes and seeds both judged:"
                 f"\n\n" + before_after_table(before, records, args.draws))
    command = "python benchmarks/bench_accuracy.py " + " ".join(
        sys.argv[1:] if argv is None else argv)
    print(text)
    if args.out:
        from lsn.files import atomic_write_bytes

        atomic_write_bytes(Path(args.out), (f"Made by `{command}`\n\n" + text + "\n").encode())
    return text


if __name__ == "__main__":
    main()
