"""The paper's "Evaluation of different loss functions" (Table 5): the terms of Eq. 2 on
and off, trained alike and judged alike (:mod:`lsn.ablation`).

    python examples/losses.py                          # CPU scale (runs here)
    python examples/losses.py --scale paper --root /data/kitti

Rows are the loss presets (``lsn.build.loss_spec``): L_l (``lidar-only``), L_w + L_s
(``warping-smoothness``), L_w + L_s + L_l (``warping-smoothness-lidar``) and all four
(``warping-smoothness-lidar-plane``, the paper's loss); the last is the model's own loss, so
its row is the full model of ``feedback_loop.py`` and trains once for both. Writes the
markdown file ``--table`` and prints it.
"""

from __future__ import annotations

import sys
from typing import Sequence

from _ablation_cli import parse, publish, scale_from, train_and_judge
from lsn.ablation import METRICS, Row, Scale, ordering, row_key, row_spec, table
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


def rows_for(scale: Scale) -> tuple[list[Row], str]:
    """The rows at ``scale``, and a sentence on the all-four row: the same run as the full
    model where the preset is the model's own loss; else the model's own loss, said so."""
    rows = [Row(name, {"loss": loss_spec(preset).model_dump()},
                paper=dict(zip(METRICS, PAPER[name])))
            for name, preset in PRESETS.items()]
    options = TrainOptions(**scale.train)
    full = row_spec(Row("Full model"), scale)
    if row_key(row_spec(rows[-1], scale), scale, options) == row_key(full, scale, options):
        return rows, (f"The {ALL_FOUR} row is the model's own loss: the same run as the Full "
                      "model of feedback_loop.py.")
    own, preset = full.loss.model_dump(), loss_spec(PRESETS[ALL_FOUR]).model_dump()
    differ = sorted(k for k in own.keys() | preset.keys() if own.get(k) != preset.get(k))
    rows[-1] = Row(ALL_FOUR, {}, paper=rows[-1].paper)
    return rows, (f"The {ALL_FOUR} row uses the model's own loss, the Full model of "
                  f"feedback_loop.py: it differs from the {PRESETS[ALL_FOUR]} preset in "
                  f"{', '.join(differ)}.")


def main(argv: Sequence[str] | None = None) -> int:
    args = parse(NAME, __doc__, argv)
    scale = scale_from(args)
    rows, same = rows_for(scale)
    results, _ = train_and_judge(rows, scale, args)
    caption = ("Rows: the terms of Eq. 2 that are on (L_w warping, L_s smoothness, L_l Lidar, "
               "L_p plane fitting), the paper's weights for those on; the model and the "
               f"feedback loop are the full model's. {same} The paper's figures are on KITTI "
               "141.")
    return publish(args, "Evaluation of different loss functions", "Table 5 (\"Evaluation "
                   "of different loss functions\")", caption, [table(rows, results, scale)],
                   ordering(rows, results))


if __name__ == "__main__":
    sys.exit(main())
