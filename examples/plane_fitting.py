"""The supplementary material's "Hard versus Soft Plane Fitting": the plane fitting loss as
a soft penalty (the paper's) or as a hard constraint (the ``hard-plane`` loss preset), with
SLIC superpixels at two segment counts, trained alike and judged alike
(:mod:`lsn.ablation`).

    python examples/plane_fitting.py                 # CPU scale: judges the committed runs
    python examples/plane_fitting.py --scale paper --root /data/kitti

The paper gives bad-3 only (> 3 px): soft 3.27%, hard with Stereo SLIC 3.97%, hard with
SLIC 4.52%. We have SLIC only (no Stereo SLIC), so that row has no counterpart here.

CPU scale (issue 41): the soft row is Table 5's all-four run (``ablation-table5-all.json``:
SLIC with 1000 segments a training frame, the core architecture), the hard row its recipe with
the hard plane constraint (``ablation-plane-hard.json``), trained by
``pretraining/ablations/tables.sh plane`` from the neutral start; judged as
``feedback_loop.py`` judges. Paper scale: both at 300 and 1000 segments, trained in place by
:mod:`lsn.ablation`; the soft row at the scale's own segment count is the full model of
``feedback_loop.py`` (one run for both). Writes the markdown file ``--table`` and prints it.
"""

from __future__ import annotations

import sys
from typing import Sequence

from _ablation_cli import (ABLATIONS, NEUTRAL_START, NEUTRAL_WORDS, Committed,
                           committed_options, curves_section, domain_section,
                           judge_committed, parse, publish, resolution_section,
                           scale_from, train_and_judge, with_superpixels)
from lsn.ablation import (Row, RunRow, interval_ordering, interval_table, ordering,
                          row_run_spec, table)
from lsn.build import loss_spec

NAME = "plane_fitting"
SEGMENTS = (300, 1000)
"""The SLIC segment counts: the CPU scale's own and the paper scale's own."""

SOFT, HARD = 0.0327, 0.0452
"""The paper's bad-3 of the soft plane loss and of the hard constraint with SLIC."""

CPU_SEGMENTS = row_run_spec(RunRow("soft", "ablation-table5-all", "all")).data.superpixels
RUN_ROWS = [RunRow(f"Soft (SLIC {CPU_SEGMENTS})", "ablation-table5-all", "all",
                   {"kitti_bad3": SOFT}, runs=ABLATIONS / "table5" / NEUTRAL_START.stem),
            RunRow(f"Hard (SLIC {CPU_SEGMENTS})", "ablation-plane-hard", "hard",
                   {"kitti_bad3": HARD})]
"""The rows at CPU scale: committed runs (the soft row: Table 5's all-four runs)."""

COMMITTED = Committed(RUN_ROWS, ABLATIONS / "plane" / NEUTRAL_START.stem, NEUTRAL_START,
                      (0, 1), NEUTRAL_WORDS)
"""The runs of ``pretraining/ablations/tables.sh plane`` (and Table 5's ``all``)."""

PAPER_WORDS = ("The paper reports bad-3 (> 3 px, all pixels) only, one figure a method (soft "
               f"{SOFT:.2%}, hard with SLIC {HARD:.2%}; hard with Stereo SLIC, 3.97%, has no "
               "counterpart here: we have SLIC only); its > 3 px is KITTI's (off by more than "
               "3 px and 5%), as in the other tables.")


def rows_at(segments: int) -> list[Row]:
    return [Row(f"Soft (SLIC {segments})", {}, paper={"kitti_bad3": SOFT}),
            Row(f"Hard (SLIC {segments})", {"loss": loss_spec("hard-plane").model_dump()},
                paper={"kitti_bad3": HARD})]


def judged_runs(args) -> tuple[str, list[str], str]:
    """CPU scale: the caption, the sections and the verdict of the committed runs."""
    _, _, judged, note = judge_committed(args, COMMITTED)
    caption = ("Rows: the core architecture with all four loss terms (Table 5's recipe), the "
               "soft plane fitting loss L_p (the paper's) or the hard plane constraint, with "
               f"SLIC superpixels of {CPU_SEGMENTS} segments a training frame. {PAPER_WORDS}")
    sections = [interval_table(RUN_ROWS, judged) + "\n\n" + note,
                domain_section(RUN_ROWS, judged),
                curves_section(COMMITTED, args, terms=("loss", "plane")),
                resolution_section(COMMITTED, judged, args)]
    return caption, sections, interval_ordering(RUN_ROWS, judged)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse(NAME, __doc__, argv, extra=committed_options(COMMITTED))
    if args.scale == "cpu":
        caption, sections, verdict = judged_runs(args)
    else:
        scale = scale_from(args)
        groups = [(segments, rows_at(segments)) for segments in SEGMENTS]
        results = {}
        for segments, pair in groups:
            results.update(train_and_judge(pair, with_superpixels(scale, segments), args)[0])
        rows = [row for _, pair in groups for row in pair]
        caption = ("Rows: the full model with the soft plane fitting loss L_p (the paper's) or "
                   "the hard plane constraint, each with SLIC superpixels of 300 and of 1000 "
                   "segments a training frame (the same frames: only their superpixels "
                   f"differ). {PAPER_WORDS} The paper's ordering (soft better than hard) is "
                   "judged at each segment count.")
        sections = [table(rows, results, scale)]
        verdict = " ".join(f"{segments} segments: {ordering(pair, results)}"
                           for segments, pair in groups)
    return publish(args, "Hard versus soft plane fitting", "the supplementary material's "
                   "\"Hard versus Soft Plane Fitting\"", caption, sections, verdict)


if __name__ == "__main__":
    sys.exit(main())
