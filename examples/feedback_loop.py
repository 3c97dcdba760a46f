"""The paper's "Ablation study on the feedback loop" (Table 4): Type 1, Type 2 and the full
model, each trained from one neutral start, three seeds a row, and judged with intervals.

    python examples/feedback_loop.py                 # CPU scale: judges the committed runs
    python examples/feedback_loop.py --scale paper --root /data/kitti

- Type 1: the raw Lidar as input and in the Lidar loss, no Verify pass;
- Type 2: the raw Lidar as input, the Lidar loss on the points the Verify pass keeps;
- Full model: Verify, filter, then Update on the cleaned Lidar (the paper's model).

CPU scale (issue 32): every row is a shipped run spec (``lsn/specs/ablation-table4-<mode>.json``,
one recipe, only ``feedback.mode`` differs) trained by ``pretraining/ablations/tables.sh table4``
from the neutral start (``pretraining/ablations/neutral-supervised/``: stereo from synthetic
ground truth, never a Lidar input nor a Lidar loss), the runs committed under ``--runs``; this
script judges them (training first what is unfinished): the network alone
with the scenes' 64-line Lidar on the ``--split`` scenes (the report split: nothing was
chosen on it), means and 95% intervals over scenes and seeds, the verdict from the paired
intervals; the learning curves from the runs' logs; and, what the paper could not measure,
the precision and recall of the points a Verify pass of each trained network removes against
the simulator's labels. Writes the markdown file ``--table`` and prints it.
"""

from __future__ import annotations

import sys
from collections import Counter
from typing import Sequence

import torch

from _ablation_cli import (ABLATIONS, NEUTRAL_START, NEUTRAL_WORDS, Committed,
                           committed_options, curves_section, domain_section, judge_committed,
                           parse, publish, scale_from, train_and_judge)
from lsn.ablation import (METRICS, Row, RunRow, interval_ordering, interval_table, ordering,
                          row_run_spec, table)
from lsn.build import build_filter
from lsn.pipeline.disparity_range import using_range
from lsn.filters.loop import clean_lidar
from lsn.pipeline.inference import right_lidar_from_left, working_range
from lsn.pipeline.inputs import prepare_pair
from lsn.pipeline.resize import resize_sparse_disparity

NAME = "feedback_loop"
PAPER_ROWS = {"Type 1": (0.0539, 0.0411, 0.0310, 0.0229),
              "Type 2": (0.0468, 0.0401, 0.0302, 0.0226),
              "Full model": (0.0350, 0.0287, 0.0198, 0.0126)}
"""The paper's Table 4 (KITTI 141): Abs Rel, > 2, > 3, > 5 px."""

ROWS = [
    Row("Type 1", {"feedback": {"mode": "type1"}}, paper=dict(zip(METRICS, PAPER_ROWS["Type 1"]))),
    Row("Type 2", {"feedback": {"mode": "type2"}}, paper=dict(zip(METRICS, PAPER_ROWS["Type 2"]))),
    Row("Full model", {}, paper=dict(zip(METRICS, PAPER_ROWS["Full model"]))),
]
"""The rows at paper scale (trained in place by :mod:`lsn.ablation`)."""

RUN_ROWS = [RunRow(name, f"ablation-table4-{mode}", mode, dict(zip(METRICS, PAPER_ROWS[name])))
            for name, mode in (("Type 1", "type1"), ("Type 2", "type2"), ("Full model", "full"))]
"""The rows at CPU scale: committed runs of one recipe."""

VERIFIED = RunRow("Full model, Verify at test", RUN_ROWS[-1].spec, RUN_ROWS[-1].folder)
"""The full model's runs judged with the loop at test too (a Verify pass cleans the input
Lidar first): the paper drops the loop at test, finding "no performance drop"."""

COMMITTED = Committed(RUN_ROWS, ABLATIONS / "table4" / NEUTRAL_START.stem, NEUTRAL_START,
                      (0, 1, 2), NEUTRAL_WORDS)
"""The runs of ``pretraining/ablations/tables.sh table4``."""


def removed_points(net: torch.nn.Module, lidar_filter, scenes: Sequence,
                   size: float) -> dict[str, int]:
    """The counts of a Verify pass of ``net`` (with ``lidar_filter``) over ``scenes`` at
    ``size`` times their size, as the rows are judged: input points, wrong ones (the
    simulator's label), removed ones, removed wrong ones; pooled over the scenes.

    A point moved to the working size keeps its label: where several land on one pixel the
    nearest wins (:func:`lsn.pipeline.resize.resize_sparse_disparity`), so the pixel's point is
    wrong when the nearest of the wrong points alone is that point.
    """
    counts = {"points": 0, "wrong": 0, "removed": 0, "removed_wrong": 0}
    for scene in scenes:
        full = torch.from_numpy(scene.lidar_left)[None, None]
        images, (lidar, _), _ = prepare_pair(scene.left, scene.right, full, None, size)
        wrong_full = full * torch.from_numpy(scene.lidar_wrong)[None, None]
        points = lidar > 0
        wrong = points & (resize_sparse_disparity(wrong_full, tuple(lidar.shape[-2:])) == lidar)
        lidar_right = right_lidar_from_left(lidar)
        chosen = working_range(net, images, [lidar, lidar_right], "auto", size).max_disparity
        with using_range(net, chosen):
            kept = clean_lidar(net, lidar_filter, images[0], images[1], lidar,
                               lidar_right).mask_left
        removed = points & ~kept
        for key, mask in (("points", points), ("wrong", wrong), ("removed", removed),
                          ("removed_wrong", removed & wrong)):
            counts[key] += int(mask.sum())
    return counts


def ratio(a: int, b: int) -> str:
    return f"{a / b:.4f}" if b else "-"


def cleaning_table(nets: dict[str, dict[int, torch.nn.Module]], scenes: Sequence,
                   size: float) -> str:
    """The precision and recall of the removed points on the scenes with a simulated Lidar
    (the simulator labels its wrong points), every seed's network pooled, a markdown
    section."""
    labelled = [scene for scene in scenes if scene.lidar_wrong is not None]
    if not labelled:
        return "Precision and recall of the removed points: no scene with a simulated Lidar."
    head = ("| row | Lidar points | wrong (simulator) | removed | precision | recall |\n"
            "| --- | --- | --- | --- | --- | --- |")
    lines = []
    for row in RUN_ROWS:
        filter_spec = row_run_spec(row).model.filter
        lidar_filter = build_filter(filter_spec)
        c = sum((Counter(removed_points(net, lidar_filter, labelled, size))
                 for net in nets[row.name].values()), Counter())
        lines.append(f"| {row.name} | {c['points']} | {c['wrong']} | {c['removed']} | "
                     f"{ratio(c['removed_wrong'], c['removed'])} | "
                     f"{ratio(c['removed_wrong'], c['wrong'])} |")
    share = ratio(c["wrong"], c["points"])  # the same input points for every row
    return (f"Precision and recall of the points a Verify pass removes, against the "
            f"simulator's labels of the wrong points (off the truth by more than 1 px), which "
            f"the paper could not measure: each row's trained networks (every seed) and its "
            f"filter ({filter_spec.type}) on the {len(labelled)} scenes with a "
            f"simulated Lidar at {size:g}x size, pooled; precision = removed and wrong / "
            f"removed, recall = removed and wrong / wrong. Type 1 trains without a Verify "
            f"pass; its row is a test-time Verify pass of its trained network. A filter "
            f"removing points at random would have a precision of {share} (the wrong share of "
            f"the points).\n\n{head}\n" + "\n".join(lines))


def judged_runs(args) -> tuple[str, list[str], str]:
    """CPU scale: the caption, the sections and the verdict of the committed runs."""
    nets, scenes, judged, note = judge_committed(args, COMMITTED, verified={
        VERIFIED.name: RUN_ROWS[-1].name})
    start = row_run_spec(RUN_ROWS[-1]).model.feedback.start_step
    caption = ("Rows: Type 1 (the raw Lidar as input and in the Lidar loss, no Verify pass), "
               "Type 2 (the raw Lidar as input, the Lidar loss on the points the Verify pass "
               "keeps), Full model (Verify, filter, then Update on the cleaned Lidar); the "
               f"filter acts from step {start}. The paper's figures are on KITTI 141.")
    sections = [interval_table([*RUN_ROWS, VERIFIED], judged) + "\n\n" + note + " "
                f"{VERIFIED.name}: the Full model's networks with a Verify pass at test "
                f"(the loop kept at test; the rows above drop it, as the paper does).",
                domain_section(RUN_ROWS, judged), curves_section(COMMITTED, args),
                cleaning_table(nets, scenes, args.eval_scale)]
    return caption, sections, interval_ordering(RUN_ROWS, judged)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse(NAME, __doc__, argv, extra=committed_options(COMMITTED))
    if args.scale == "cpu":
        caption, sections, verdict = judged_runs(args)
    else:
        scale = scale_from(args)
        results, _ = train_and_judge(ROWS, scale, args)
        caption = ("Rows: Type 1 (the raw Lidar as input and in the Lidar loss, no Verify "
                   "pass), Type 2 (the raw Lidar as input, the Lidar loss on the points the "
                   "Verify pass keeps), Full model (Verify, filter, then Update on the cleaned "
                   "Lidar). The paper's figures are on KITTI 141.")
        sections = [table(ROWS, results, scale),
                    "Precision and recall of the removed points: not measured at paper scale "
                    "(KITTI has no labels of wrong Lidar points; the CPU scale's simulated "
                    "Lidar has them)."]
        verdict = ordering(ROWS, results)
    return publish(args, "Ablation study on the feedback loop", "Table 4 (\"Ablation study "
                   "on the feedback loop\")", caption, sections, verdict)


if __name__ == "__main__":
    sys.exit(main())
