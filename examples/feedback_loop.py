"""The paper's "Ablation study on the feedback loop" (Table 4): Type 1, Type 2 and the full
model, trained alike and judged alike (:mod:`lsn.ablation`).

    python examples/feedback_loop.py                          # CPU scale (runs here)
    python examples/feedback_loop.py --scale paper --root /data/kitti

- Type 1: the raw Lidar as input and in the Lidar loss, no Verify pass;
- Type 2: the raw Lidar as input, the Lidar loss on the points the Verify pass keeps;
- Full model: Verify, filter, then Update on the cleaned Lidar (the paper's model).

Beside the paper's columns, at CPU scale, what the paper could not measure: the precision
and recall of the points a Verify pass of each trained network removes, against the
simulator's label of the wrong points of the validation scenes' Lidar. Writes the markdown
file ``--table`` and prints it.
"""

from __future__ import annotations

import sys
from typing import Sequence

import torch

from _ablation_cli import LINES, parse, publish, scale_from, train_and_judge
from lsn.ablation import METRICS, Row, Scale, ordering, row_spec, table
from lsn.build import build_filter
from lsn.data.validation import validation_scenes
from lsn.pipeline.disparity_range import using_range
from lsn.filters.loop import clean_lidar
from lsn.pipeline.inference import right_lidar_from_left, working_range
from lsn.pipeline.inputs import prepare_pair
from lsn.pipeline.resize import resize_sparse_disparity

NAME = "feedback_loop"
ROWS = [
    Row("Type 1", {"feedback": {"mode": "type1"}},
        paper=dict(zip(METRICS, (0.0539, 0.0411, 0.0310, 0.0229)))),
    Row("Type 2", {"feedback": {"mode": "type2"}},
        paper=dict(zip(METRICS, (0.0468, 0.0401, 0.0302, 0.0226)))),
    Row("Full model", {}, paper=dict(zip(METRICS, (0.0350, 0.0287, 0.0198, 0.0126)))),
]


def removed_points(net: torch.nn.Module, row: Row, scale: Scale, scenes: Sequence,
                   size: float) -> dict[str, int]:
    """The counts of a Verify pass of ``net`` (the row's filter) over ``scenes`` at ``size``
    times their size, as the rows are judged: input points, wrong ones (the simulator's
    label), removed ones, removed wrong ones; pooled over the scenes.

    A point moved to the working size keeps its label: where several land on one pixel the
    nearest wins (:func:`lsn.pipeline.resize.resize_sparse_disparity`), so the pixel's point is wrong
    when the nearest of the wrong points alone is that point.
    """
    lidar_filter = build_filter(row_spec(row, scale).filter)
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


def cleaning_table(rows: Sequence[Row], nets: dict[str, torch.nn.Module], scale: Scale,
                   args) -> str:
    """The precision and recall of the removed points, a markdown section."""
    if args.scale == "paper":
        return ("Precision and recall of the removed points: not measured at paper scale "
                "(KITTI has no labels of wrong Lidar points; the CPU scale's simulated "
                "Lidar has them).")
    scenes = validation_scenes(args.root, lines=(LINES,), names=args.scenes)
    head = ("| row | Lidar points | wrong (simulator) | removed | precision | recall |\n"
            "| --- | --- | --- | --- | --- | --- |")
    counts = {row.name: removed_points(nets[row.name], row, scale, scenes, args.eval_scale)
              for row in rows}
    lines = []
    for row in rows:
        c = counts[row.name]
        lines.append(f"| {row.name} | {c['points']} | {c['wrong']} | {c['removed']} | "
                     f"{ratio(c['removed_wrong'], c['removed'])} | "
                     f"{ratio(c['removed_wrong'], c['wrong'])} |")
    share = ratio(c["wrong"], c["points"])  # the same input points for every row
    return (f"Precision and recall of the points a Verify pass removes, against the "
            f"simulator's labels of the wrong points (off the truth by more than 1 px), which "
            f"the paper could not measure: each row's trained network and its filter "
            f"({row_spec(rows[-1], scale).filter.type}) on the same {len(scenes)} validation "
            f"scenes at {args.eval_scale:g}x size, pooled over the scenes; precision = removed "
            f"and wrong / removed, recall = removed and wrong / wrong. Type 1 trains without a "
            f"Verify pass; its row is a test-time Verify pass of its trained network. A "
            f"filter removing points at random would have a precision of {share} (the wrong "
            f"share of the points).\n\n{head}\n" + "\n".join(lines))


def main(argv: Sequence[str] | None = None) -> int:
    args = parse(NAME, __doc__, argv)
    scale = scale_from(args)
    results, nets = train_and_judge(ROWS, scale, args)
    start = row_spec(ROWS[-1], scale).feedback.start_step
    caption = ("Rows: Type 1 (the raw Lidar as input and in the Lidar loss, no Verify pass), "
               "Type 2 (the raw Lidar as input, the Lidar loss on the points the Verify pass "
               "keeps), Full model (Verify, filter, then Update on the cleaned Lidar); the "
               f"filter acts from step {start}. The paper's figures are on KITTI 141.")
    return publish(args, "Ablation study on the feedback loop", "Table 4 (\"Ablation study "
                   "on the feedback loop\")", caption,
                   [table(ROWS, results, scale), cleaning_table(ROWS, nets, scale, args)],
                   ordering(ROWS, results))


if __name__ == "__main__":
    sys.exit(main())
