"""The paper's "Comparison of different fusion strategies" (Table 6): no fusion, early fusion
and the paper's late fusion, trained alike and judged alike.

    python examples/fusion_strategies.py              # CPU scale: judges the committed runs
    python examples/fusion_strategies.py --scale paper --root /data/kitti

CPU scale (issue 41): the rows are shipped run specs (``lsn/specs/ablation-table6-<row>.json``
on Table 5's recipe, ``ablation-table5-all.json``: the core architecture with all four loss
terms, no feedback loop), trained by ``pretraining/ablations/tables.sh table6`` from the neutral
start fitted to each row's architecture (``start-<row>.safetensors`` beside the runs: what fits
copied, a new input channel zero); Our method is Table 5's all-four run itself. This script
judges them as ``feedback_loop.py`` does. Paper scale: the rows below, on the core
architecture, trained in place by :mod:`lsn.ablation`.

- No Fusion: stereo only, no Lidar branch (the ``lidarstereonet-stereo-only`` preset's
  change), judged without Lidar input;
- Early fusion: the Lidar disparity as a fourth image channel and no Lidar branch (the
  ``lidarstereonet-early-fusion`` preset's changes);
- Our method: late fusion, the model as it is.

The presets' networks have no Lidar guidance of the cost volume; where the scale's model
has one (the lite preset's ``hint_plane``), the No Fusion and Early fusion rows turn it off
too, or the Lidar would still reach their volume. Writes the markdown file ``--table`` and
prints it.
"""

from __future__ import annotations

import sys
from typing import Sequence

from _ablation_cli import (ABLATIONS, NEUTRAL_START, NEUTRAL_WORDS, Committed,
                           committed_options, curves_section, domain_section,
                           judge_committed, parse, publish, resolution_section,
                           scale_from, start_share, train_and_judge)
from lsn.ablation import (METRICS, Row, RunRow, Scale, interval_ordering, interval_table,
                          ordering, row_run_spec, row_spec, table)

NAME = "fusion_strategies"
NO_GUIDANCE = {"matching": {"guidance": "none"}}
CORE = {"feedback": {"mode": "type1"}}
"""The core architecture without the feedback loop: the paper's fusion ablation is "evaluated
on Core Architecture only"."""

PAPER = {"No Fusion": (0.0555, 0.0733, 0.0471, 0.0296),
         "Early fusion": (0.0644, 0.0667, 0.0526, 0.0398),
         "Our method": (0.0468, 0.0393, 0.0276, 0.0201)}
"""The paper's Table 6 (KITTI 141): Abs Rel, > 2, > 3, > 5 px."""

RUNS = ABLATIONS / "table6" / NEUTRAL_START.stem
RUN_ROWS = [
    RunRow("No Fusion", "ablation-table6-no-fusion", "no-fusion",
           dict(zip(METRICS, PAPER["No Fusion"])), start=RUNS / "start-no-fusion.safetensors"),
    RunRow("Early fusion", "ablation-table6-early", "early",
           dict(zip(METRICS, PAPER["Early fusion"])), start=RUNS / "start-early.safetensors"),
    RunRow("Our method", "ablation-table5-all", "all", dict(zip(METRICS, PAPER["Our method"])),
           runs=ABLATIONS / "table5" / NEUTRAL_START.stem),
]
"""The rows at CPU scale: committed runs (Our method: Table 5's all-four runs)."""

COMMITTED = Committed(RUN_ROWS, RUNS, NEUTRAL_START, (0, 1),
                      f"{NEUTRAL_WORDS}, fitted to each row's architecture")
"""The runs of ``pretraining/ablations/tables.sh table6`` (and Table 5's ``all``)."""

CAPTION = ("Rows: No Fusion (stereo only: no Lidar branch, judged without Lidar input), "
           "Early fusion (the Lidar disparity as a fourth input channel of the image "
           "encoder, no Lidar branch), Our method (late fusion: Lidar features "
           "concatenated with the image features){guidance}. All rows train with the "
           "Lidar in the loss, on the core architecture without the feedback loop, as the "
           "paper's fusion ablation is. {starts} The paper's figures are on KITTI 141.")


def rows_for(scale: Scale) -> list[Row]:
    """The rows; the guidance is turned off only where the scale's model has one."""
    guided = row_spec(Row("Our method"), scale).matching.guidance != "none"
    off = NO_GUIDANCE if guided else {}
    return [
        Row("No Fusion", {"lidar_encoder": {"type": "none"}, **off, **CORE},
            paper=dict(zip(METRICS, PAPER["No Fusion"])), lidar_lines=0),
        Row("Early fusion", {"fusion": "early", "lidar_encoder": {"type": "none"}, **off,
                             **CORE}, paper=dict(zip(METRICS, PAPER["Early fusion"]))),
        Row("Our method", CORE, paper=dict(zip(METRICS, PAPER["Our method"]))),
    ]


def starts(rows: Sequence[Row], scale: Scale) -> str:
    """A sentence: the share of each row's parameters its start takes from the scale's."""
    shares = [(row.name, start_share(row, scale)) for row in rows]
    if any(share is None for _, share in shares):
        return "Every row starts from the model's initialisation."
    return ("Each row starts from the scale's weights as far as its architecture allows: "
            + ", ".join(f"{name} {share:.0%}" for name, share in shares)
            + " of its parameters (the rest keep their seeded initialisation).")


GUIDED = ("; the lite network guides its cost volume with the Lidar ({guidance}), which the "
          "No Fusion and Early fusion rows turn off, as the paper's networks have none")


def judged_runs(args) -> tuple[str, list[str], str]:
    """CPU scale: the caption, the sections and the verdict of the committed runs."""
    _, _, judged, note = judge_committed(args, COMMITTED, stereo_only=("No Fusion",))
    guidance = row_run_spec(RUN_ROWS[-1]).model.matching.guidance
    caption = CAPTION.format(guidance=GUIDED.format(guidance=guidance),
                             starts="Each row starts from the neutral start fitted to its "
                             "architecture (the weights that fit copied, a new input channel "
                             "zero: pretraining/ablations/fit_start.py).")
    sections = [interval_table(RUN_ROWS, judged) + "\n\n" + note + " No Fusion is judged "
                "without the Lidar input.",
                domain_section(RUN_ROWS, judged), curves_section(COMMITTED, args),
                resolution_section(COMMITTED, judged, args)]
    return caption, sections, interval_ordering(RUN_ROWS, judged)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse(NAME, __doc__, argv, extra=committed_options(COMMITTED))
    if args.scale == "cpu":
        caption, sections, verdict = judged_runs(args)
    else:
        scale = scale_from(args)
        rows = rows_for(scale)
        results, _ = train_and_judge(rows, scale, args)
        guidance = (GUIDED.format(guidance=row_spec(rows[-1], scale).matching.guidance)
                    if rows[0].changes.get("matching") else "")
        caption = CAPTION.format(guidance=guidance, starts=starts(rows, scale))
        sections, verdict = [table(rows, results, scale)], ordering(rows, results)
    return publish(args, "Comparison of different fusion strategies", "Table 6 "
                   "(\"Comparison of different fusion strategies\")", caption, sections,
                   verdict)


if __name__ == "__main__":
    sys.exit(main())
