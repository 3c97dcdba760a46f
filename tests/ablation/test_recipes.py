"""The shipped recipes of the ablation tables (lsn/specs/ablation-*.json): within a table the
rows differ in the ablated factor and nothing else, and pretraining/ablations/tables.sh
refuses a table it does not know."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from lsn.training.run_spec import run_spec, shipped_spec

SCRIPT = Path(__file__).resolve().parents[2] / "pretraining" / "ablations" / "tables.sh"


def flat(value, prefix=""):
    """A nested dict as {"a.b.c": leaf}."""
    if isinstance(value, dict):
        out = {}
        for key, item in value.items():
            out.update(flat(item, f"{prefix}{key}."))
        return out
    return {prefix.rstrip("."): value}


def differences(a: str, b: str) -> set[str]:
    """The fields (dotted, to the first level under model.loss / model) where two shipped
    run specs differ."""
    left = flat(run_spec(shipped_spec(a)).model_dump(mode="json"))
    right = flat(run_spec(shipped_spec(b)).model_dump(mode="json"))
    keys = {k for k in left.keys() | right.keys() if left.get(k) != right.get(k)}
    return {".".join(k.split(".")[:3]) for k in keys}


@pytest.mark.parametrize("row, factor", [
    ("ablation-table4-type1", {"model.feedback.mode"}),
    ("ablation-table4-type2", {"model.feedback.mode"}),
    ("ablation-table5-lidar", {"model.loss.warping", "model.loss.smoothness",
                               "model.loss.plane"}),
    ("ablation-table5-warping-smoothness", {"model.loss.lidar", "model.loss.plane"}),
    ("ablation-table5-warping-smoothness-lidar", {"model.loss.plane"}),
    ("ablation-table6-no-fusion", {"model.lidar_encoder.type", "model.lidar_encoder.channels",
                                   "model.lidar_encoder.kernels",
                                   "model.lidar_encoder.layout", "model.matching.guidance"}),
    ("ablation-table6-early", {"model.lidar_encoder.type", "model.lidar_encoder.channels",
                               "model.lidar_encoder.kernels", "model.lidar_encoder.layout",
                               "model.matching.guidance", "model.fusion"}),
    ("ablation-plane-hard", {"model.loss.plane"}),
])
def test_a_row_differs_from_its_tables_reference_in_its_factor_alone(row, factor):
    reference = "ablation-table4-full" if "table4" in row else "ablation-table5-all"
    assert differences(row, reference) == factor


def test_the_tables_share_the_data_and_the_schedule_but_for_the_start_and_the_steps():
    table4 = run_spec(shipped_spec("ablation-table4-full"))
    table5 = run_spec(shipped_spec("ablation-table5-all"))
    # Tables 5, 6 and plane drop Middlebury from the mix (issue 41: no Lidar there, so the
    # lidar row would get no loss on a third of its steps): the rest of the data is Table 4's
    assert table4.data.model_copy(update={"mix": table5.data.mix}) == table5.data
    assert [p.dataset for p in table5.data.mix] == ["synthetic"] and table5.data.lidar
    assert (table4.train.steps, table5.train.steps) == (800, 1500)  # both from neutral-supervised
    assert table4.model.feedback.mode == "full" and table5.model.feedback.mode == "type1"
    neutral = run_spec(shipped_spec("ablation-neutral-supervised"))
    assert neutral.model.loss.lidar is None and not neutral.data.lidar  # never a Lidar


def test_the_script_names_the_tables_it_knows():
    done = subprocess.run(["bash", str(SCRIPT), "table9"], capture_output=True, text=True)
    assert done.returncode == 2
    assert "TABLE: expected table4, table5, table6 or plane, got table9" in done.stderr


def test_the_script_refuses_rows_its_table_lacks(tmp_path):
    """ROWS picks some of a table's rows (a third seed of one pair); a row of another table is
    refused before any run starts."""
    done = subprocess.run(["bash", str(SCRIPT), "table5"], capture_output=True, text=True,
                          env={"PATH": "/usr/bin:/bin", "LSN": "false", "SEEDS": "2",
                               "ROWS": "all early"})
    assert done.returncode == 2
    assert ('ROWS: expected some of "all lidar warping-smoothness warping-smoothness-lidar" '
            'for table5, got early') in done.stderr
