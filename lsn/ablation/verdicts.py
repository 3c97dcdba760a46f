"""Rows judged scene by scene and seed by seed, their means with 95% intervals, and a verdict
on the paper's ordering that follows from the intervals.

A row's figure is the mean over scenes of its mean over training seeds; its interval is the
two-stage bootstrap of :mod:`lsn.intervals` (scenes drawn with replacement, then each drawn
scene's seeds). Two rows are compared on the same draws (paired by scene and seed), so a
ratio's interval holds what the rows share: row A is better than row B where the interval of
A / B lies below 1, worse where it lies above, and *not told apart* where it holds 1.
"""

from __future__ import annotations

from typing import Any, Collection, Mapping, Sequence

import torch

from lsn.ablation.scales import LABELS, METRICS, _scene_sample
from lsn.errors import InputError
from lsn.evaluation import evaluate_model
from lsn.intervals import summary

LIDAR_ROW = "Input Lidar"
"""The reference row of the input Lidar itself, judged on its own points."""

Judged = dict[str, dict[str, dict[str, dict[int, float]]]]
"""``metric -> row -> scene -> seed -> value``."""


def judge(nets: Mapping[str, Mapping[int, torch.nn.Module]], scenes: Sequence[Any], *,
          scale: float = 0.5, metrics: Sequence[str] = METRICS,
          verified: Collection[str] = (), stereo_only: Collection[str] = ()) -> Judged:
    """Every network of every row and seed on every validation scene, the network alone
    (:func:`lsn.evaluation.evaluate_model`, at ``scale`` times the scenes' size, judged at
    their full size) with the scene's own input Lidar; and the input Lidar itself as the
    row :data:`LIDAR_ROW` (on its points, the same for every seed; only on the scenes where
    some of its points have ground truth).

    Args:
        nets: row name -> seed -> network (eval mode).
        verified: rows judged with the feedback loop at test too (a Verify pass cleans the
            input Lidar first, ``clean_lidar=True``); the others are the core architecture
            on the raw Lidar, as the paper judges.
        stereo_only: rows judged with no Lidar input (Table 6's No Fusion: the Lidar only
            supervised its training); they give no :data:`LIDAR_ROW` figures.
        scenes: :class:`lsn.data.validation.ValidationScene` s, one version each (their names
            are the keys).

    Returns:
        metric -> row -> scene name -> seed -> value (fractions).
    """
    if not scenes:
        raise InputError("scenes: expected at least one validation scene, got none")
    names = [scene.name for scene in scenes]
    if len(set(names)) != len(names):
        raise InputError(f"scenes: expected one version a scene, got {names}")
    samples = [_scene_sample(scene, scene.lines or 64) for scene in scenes]
    bare = [_scene_sample(scene, 0) for scene in scenes] if stereo_only else []
    out: Judged = {m: {} for m in metrics}
    for row, by_seed in nets.items():
        for seed, net in by_seed.items():
            records = evaluate_model(net, bare if row in stereo_only else samples, scale=scale,
                                     clean_lidar=True if row in verified else None)["per_image"]
            for record in records:
                for m in metrics:
                    out[m].setdefault(row, {}).setdefault(record["name"], {})[seed] = \
                        float(record["metrics"][m])
                    lidar = record.get("lidar_metrics", {}).get(m)
                    if lidar is not None and row not in stereo_only:
                        out[m].setdefault(LIDAR_ROW, {}).setdefault(record["name"], {})[
                            seed] = float(lidar)
    return out


def by_unit(judged: Judged, units: Mapping[str, str]) -> Judged:
    """``judged`` with its scenes gathered into the units a bootstrap may draw apart:
    ``units`` maps a scene's name to its unit (a driving frame's drive, whose frames are
    near-copies; else the scene itself, :attr:`lsn.data.validation.ValidationScene.group`).
    A unit's versions are its ``(scene, seed)`` pairs, so a row's figure is the mean over
    units of the mean over their frames and seeds, and its interval draws units."""
    return {m: {row: _gathered(scenes, units) for row, scenes in rows.items()}
            for m, rows in judged.items()}


def _gathered(scenes: Mapping[str, Mapping[int, float]], units: Mapping[str, str]
              ) -> dict[str, dict[Any, float]]:
    out: dict[str, dict[Any, float]] = {}
    for scene, seeds in scenes.items():
        for seed, value in seeds.items():
            out.setdefault(units.get(scene, scene), {})[(scene, seed)] = value
    return out


def cell(values: Mapping[str, Mapping[str, Mapping[int, float]]], row: str) -> str:
    """``mean [low, high]`` of ``row`` (4 decimals)."""
    s = summary(values, row)
    return f"{s['mean']:.4f} [{s['low']:.4f}, {s['high']:.4f}]"


def interval_table(rows: Sequence[Any], judged: Judged, metrics: Sequence[str] = METRICS
                   ) -> str:
    """A markdown table: a line per row (objects with ``name`` and ``paper``; and the input
    Lidar's where judged, its name saying on how many of the scenes), each metric's mean and
    95% interval, then the paper's figures."""
    head = ["row"] + [f"{LABELS.get(m, m)} (ours)" for m in metrics] + [
        f"{LABELS.get(m, m)} (paper)" for m in metrics]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for row in rows:
        paper = [f"{row.paper[m]:.4f}" if row.paper and m in row.paper else "-"
                 for m in metrics]
        lines.append("| " + " | ".join([row.name] + [cell(judged[m], row.name)
                                                    for m in metrics] + paper) + " |")
    if all(LIDAR_ROW in judged[m] for m in metrics):
        scenes, total = len(judged[metrics[0]][LIDAR_ROW]), len(judged[metrics[0]][rows[0].name])
        name = LIDAR_ROW if scenes == total else (
            f"{LIDAR_ROW} ({scenes} of the {total} scenes: on the others no point of it has "
            "ground truth)")
        lines.append("| " + " | ".join([name] + [cell(judged[m], LIDAR_ROW)
                                                for m in metrics] + ["-"] * len(metrics))
                     + " |")
    return "\n".join(lines)


def compare(values: Mapping[str, Mapping[str, Mapping[int, float]]], a: str, b: str
            ) -> tuple[str, dict[str, float]]:
    """``"better"``, ``"worse"`` or ``"not told apart"`` for row ``a`` against row ``b``
    (lower is better), from the paired interval of ``a / b``; and the summary."""
    s = summary(values, a, b)
    verdict = ("better" if s["ratio_high"] < 1 else "worse" if s["ratio_low"] > 1
               else "not told apart")
    return verdict, s


def interval_ordering(rows: Sequence[Any], judged: Judged, metric: str = "kitti_bad3") -> str:
    """One line: whether the rows rank by ``metric`` as the paper's do (best first), every
    pair judged by its paired interval (:func:`compare`). The ordering *holds* only where
    each row the paper puts ahead is better than every row behind it."""
    ranked = sorted((r for r in rows if r.paper and metric in r.paper),
                    key=lambda r: r.paper[metric])
    if len(ranked) < 2:
        raise InputError(f"rows: expected two or more with the paper's {metric}, got "
                         f"{[r.name for r in ranked]}")
    values = judged[metric]
    pairs = []
    held = True
    for i, ahead in enumerate(ranked):
        for behind in ranked[i + 1:]:
            verdict, s = compare(values, ahead.name, behind.name)
            held &= verdict == "better"
            pairs.append(f"{ahead.name} / {behind.name} {s['ratio']:.3f}x "
                         f"[{s['ratio_low']:.3f}, {s['ratio_high']:.3f}] ({verdict})")
    label = LABELS.get(metric, metric)
    return (f"The paper's ordering by {label} ({' < '.join(r.name for r in ranked)}) "
            f"{'held' if held else 'did not hold'} at this scale: {'; '.join(pairs)}.")
