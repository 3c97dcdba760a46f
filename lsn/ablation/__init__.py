"""Ablations: the rows of one of the paper's tables, trained alike and judged alike.

The examples under ``examples/`` regenerate the paper's ablation tables with this module:

    rows = [Row("Type 1", {"feedback": {"mode": "type1"}}, paper={...}), ...]
    scale = cpu_scale()                    # or paper_scale("/data/kitti")
    results = run(rows, scale, "runs/feedback")
    print(table(rows, results, scale))
    print(ordering(rows, results))

Every row starts from one point (:attr:`Scale.init`, loaded as far as its architecture
allows), trains the same number of steps on the same data with its own spec changes
(:attr:`Row.changes`, merged into :attr:`Scale.model`), and is judged by the same
evaluation (:attr:`Scale.evaluate`):

- **CPU scale** (:func:`cpu_scale`): the lite network from the shipped weights, a few
  hundred steps on the synthetic scenes interleaved with the real unlabeled Middlebury 2014
  pairs, judged on real validation scenes with a simulated Lidar
  (:func:`lsn.data.validation.validation_scenes`), never on the demo pair;
- **paper scale** (:func:`paper_scale`): the paper's network from PSMNet's initialisation,
  KITTI odometry (sequences 17 and 20 left out) for training, the KITTI 141 subset for
  evaluation, as Section 5.1 says.

Runs are resumable and shared: a row trains in ``out/<key>``, the key a hash of everything
that defines its training (model spec, data, options, starting point), so a second call
continues from its last checkpoint and two tables with the same row (the full model is a
row of four of them) train it once. Metrics are the paper's: Abs Rel, and the KITTI bad
pixel ratios > 2, 3 and 5 px (off by more than that and 5% of the truth).

Committed runs (issue 32) are the second way a table's rows train: a row is a shipped run
spec (:class:`RunRow`, :mod:`lsn.ablation.runs`), trained by ``lsn train`` from one neutral
start, several seeds, each run committed under ``pretraining/ablations/``; the example only
judges them (:mod:`lsn.ablation.verdicts`: means and 95% intervals over scenes and seeds, a
verdict from the paired intervals).
"""

from lsn.ablation.runs import (RunRow, learning_curves, row_run_spec, run_folder, steps_done,
                               train_run, trained_runs)
from lsn.ablation.scales import (CPU_SCENES, LABELS, METRICS, Row, Scale, cpu_scale, ordering,
                                 paper_scale, row_key, row_spec, run, start_weights, table,
                                 train_row)
from lsn.ablation.verdicts import (LIDAR_ROW, by_unit, compare, interval_ordering,
                                   interval_table, judge)

__all__ = ["CPU_SCENES", "LABELS", "LIDAR_ROW", "METRICS", "Row", "RunRow", "Scale", "by_unit",
           "compare",
           "cpu_scale", "interval_ordering", "interval_table", "judge", "learning_curves",
           "ordering", "paper_scale", "row_key", "row_run_spec", "row_spec", "run",
           "run_folder", "start_weights", "steps_done", "table", "train_row", "train_run",
           "trained_runs"]
