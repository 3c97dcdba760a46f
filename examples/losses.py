"""The paper's "Evaluation of different loss functions" (Table 5): the terms of Eq. 2 on
and off, trained alike and judged alike.

    python examples/losses.py                          # CPU scale: judges the committed runs
    python examples/losses.py --scale paper --root /data/kitti

CPU scale (issue 41): every row is a shipped run spec (``lsn/specs/ablation-table5-<row>.json``,
one recipe, only the loss terms differ: L_l ``lidar``, L_w + L_s ``warping-smoothness``,
L_w + L_s + L_l ``warping-smoothness-lidar``, all four ``all``), the core architecture without
the feedback loop as the paper's loss ablation is ("evaluated on Core Architecture only"),
trained by ``pretraining/ablations/tables.sh table5`` from the neutral start and committed
under ``--runs``; this script judges them as ``feedback_loop.py`` does (the ``--split`` scenes,
95% intervals over scenes and seeds, the verdict from the paired intervals, the learning
curves). Paper scale: the rows are the loss presets (``lsn.build.loss_spec``) on the core
architecture, trained in place by :mod:`lsn.ablation`; the all-four row is the model's own
loss, so it is Type 1 of ``feedback_loop.py`` and trains once for both. Writes the markdown
file ``--table`` and prints it.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from typing import Sequence

from _ablation_cli import (ABLATIONS, NEUTRAL_START, NEUTRAL_WORDS, Committed,
                           committed_options, curves_section, domain_section,
                           judge_committed, parse, publish, resolution_section,
                           scale_from, train_and_judge)
from lsn.ablation import (METRICS, Row, RunRow, Scale, interval_ordering, interval_table,
                          ordering, row_key, row_spec, table)
from lsn.build import loss_spec
from lsn.training.trainer import TrainOptions

NAME = "losses"
PRESETS = {"L_l": "lidar-only", "L_w + L_s": "warping-smoothness",
           "L_w + L_s + L_l": "warping-smoothness-lidar",
           "L_w + L_s + L_l + L_p": "warping-smoothness-lidar-plane"}
PAPER = {"L_l": (0.0555, 0.0733, 0.0471, 0.0296),
         "L_w + L_s": (0.0628, 0.0940, 0.0637, 0.0405),
         "L_w + L_s + L_l": (0.0565, 0.0401, 0.0302, 0.0226),
         "L_w + L_s + L_l + L_p": (0.0468, 0.0393, 0.0276, 0.0201)}
ALL_FOUR = "L_w + L_s + L_l + L_p"
FOLDERS = {"L_l": "lidar", "L_w + L_s": "warping-smoothness",
           "L_w + L_s + L_l": "warping-smoothness-lidar", ALL_FOUR: "all"}
"""Each row's committed run spec (``ablation-table5-<folder>``) and run folder."""

RUN_ROWS = [RunRow(name, f"ablation-table5-{folder}", folder, dict(zip(METRICS, PAPER[name])))
            for name, folder in FOLDERS.items()]
"""The rows at CPU scale: committed runs of one recipe."""

COMMITTED = Committed(RUN_ROWS, ABLATIONS / "table5" / NEUTRAL_START.stem, NEUTRAL_START,
                      (0, 1), NEUTRAL_WORDS)
"""The runs of ``pretraining/ablations/tables.sh table5``."""

PLANE_PAIR = (ALL_FOUR, "L_w + L_s + L_l")
"""The pair whose paired interval straddled 1 over the table's two seeds (the plane term's
effect, issue 41): judged again over :data:`PLANE_PAIR_SEEDS` (``--pair-seeds``)."""

PLANE_PAIR_SEEDS = (0, 1, 2)
"""The seeds of :data:`PLANE_PAIR`'s rows (``tables.sh``'s ``ROWS=... SEEDS=2`` trains the
third)."""

CAPTION = ("Rows: the terms of Eq. 2 that are on (L_w warping, L_s smoothness, L_l Lidar, "
           "L_p plane fitting), the paper's weights for those on. The paper's figures are on "
           "KITTI 141.")


CORE = {"feedback": {"mode": "type1"}}
"""The core architecture without the feedback loop: the paper's loss ablation is "evaluated on
Core Architecture only" (Type 1 of ``feedback_loop.py``)."""


def rows_for(scale: Scale) -> tuple[list[Row], str]:
    """The rows at ``scale`` (each on the core architecture, :data:`CORE`), and a sentence on
    the all-four row: the same run as Type 1 of ``feedback_loop.py`` where the preset is the
    model's own loss; else the model's own loss, said so."""
    rows = [Row(name, {"loss": loss_spec(preset).model_dump(), **CORE},
                paper=dict(zip(METRICS, PAPER[name])))
            for name, preset in PRESETS.items()]
    options = TrainOptions(**scale.train)
    core = row_spec(Row("Type 1", CORE), scale)
    if row_key(row_spec(rows[-1], scale), scale, options) == row_key(core, scale, options):
        return rows, (f"The {ALL_FOUR} row is the model's own loss: the same run as Type 1 of "
                      "feedback_loop.py.")
    own, preset = core.loss.model_dump(), loss_spec(PRESETS[ALL_FOUR]).model_dump()
    differ = sorted(k for k in own.keys() | preset.keys() if own.get(k) != preset.get(k))
    rows[-1] = Row(ALL_FOUR, CORE, paper=rows[-1].paper)
    return rows, (f"The {ALL_FOUR} row uses the model's own loss, Type 1 of "
                  f"feedback_loop.py: it differs from the {PRESETS[ALL_FOUR]} preset in "
                  f"{', '.join(differ)}.")


def judged_runs(args) -> tuple[str, list[str], str]:
    """CPU scale: the caption, the sections and the verdict of the committed runs."""
    _, _, judged, note = judge_committed(args, COMMITTED)
    caption = (f"{CAPTION} Every row is the core architecture without the feedback loop (the "
               "raw Lidar as input and in L_l), as the paper's loss ablation is \"evaluated on "
               "Core Architecture only\".")
    sections = [interval_table(RUN_ROWS, judged) + "\n\n" + note,
                domain_section(RUN_ROWS, judged), pair_section(args),
                curves_section(COMMITTED, args, terms=("loss", "lidar", "warping")),
                resolution_section(COMMITTED, judged, args)]
    return caption, sections, interval_ordering(RUN_ROWS, judged)


def pair_section(args: argparse.Namespace) -> str:
    """The rows of :data:`PLANE_PAIR` judged over ``args.pair_seeds`` as the table is (a
    markdown section by kind of scene, with the pair's verdicts); empty where those are the
    table's own seeds."""
    if sorted(args.pair_seeds) == sorted(args.seeds):
        return ""
    rows = [row for row in RUN_ROWS if row.name in PLANE_PAIR]
    pair_args = argparse.Namespace(**{**vars(args), "seeds": list(args.pair_seeds)})
    _, _, judged, _ = judge_committed(pair_args, replace(COMMITTED, rows=rows,
                                                         seeds=tuple(args.pair_seeds)))
    return (f"The plane term's pair alone over seeds {' '.join(map(str, args.pair_seeds))} "
            f"(its interval straddled 1 over the table's seeds "
            f"{' '.join(map(str, args.seeds))}), judged as above:\n\n"
            + domain_section(rows, judged) + "\n\nOver all units: "
            + interval_ordering(rows, judged))


def options(parser: argparse.ArgumentParser) -> None:
    """The committed runs' options and ``--pair-seeds``."""
    committed_options(COMMITTED)(parser)
    parser.add_argument("--pair-seeds", type=int, nargs="+", default=list(PLANE_PAIR_SEEDS),
                        help="CPU scale: the seeds " + " and ".join(PLANE_PAIR) + " are also "
                        "judged over, alone (default: %(default)s; the table's seeds: none)")


def main(argv: Sequence[str] | None = None) -> int:
    args = parse(NAME, __doc__, argv, extra=options)
    if args.scale == "cpu":
        caption, sections, verdict = judged_runs(args)
    else:
        scale = scale_from(args)
        rows, same = rows_for(scale)
        results, _ = train_and_judge(rows, scale, args)
        caption = (f"{CAPTION} Every row is the core architecture without the feedback loop, "
                   f"as the paper's loss ablation is. {same}")
        sections, verdict = [table(rows, results, scale)], ordering(rows, results)
    return publish(args, "Evaluation of different loss functions", "Table 5 (\"Evaluation "
                   "of different loss functions\")", caption, sections, verdict)


if __name__ == "__main__":
    sys.exit(main())
