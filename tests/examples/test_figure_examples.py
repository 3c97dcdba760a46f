"""The figure examples (``examples/input_sparsity.py``, ``examples/cleaned_lidar.py``) in
smoke mode, in-process: their tables' rows and columns, the last line, the pictures, and
stdout equal to the table file."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from lsn.ablation import LABELS, METRICS
from lsn.io import read_image
from shared_data import needs_shared_data

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
pytestmark = [pytest.mark.slow, needs_shared_data("middlebury2014_unlabeled", "kitti_object")]


def run(name: str, table: Path, capsys, *options: str) -> list[str]:
    """Run ``examples/NAME.py --smoke --table TABLE *options`` in-process; its table's lines,
    after checking that it printed exactly the table."""
    with pytest.MonkeyPatch.context() as patch:
        patch.syspath_prepend(str(EXAMPLES))  # the scripts import _ablation_cli beside them
        spec = importlib.util.spec_from_file_location(f"figure_example_{name}", EXAMPLES /
                                                      f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        assert module.main(["--smoke", "--table", str(table), *options]) == 0
    text = table.read_text()
    assert capsys.readouterr().out == text
    return text.splitlines()


def test_input_sparsity(tmp_path, capsys):
    table, plot = tmp_path / "sparsity.md", tmp_path / "sparsity.png"
    lines = run("input_sparsity", table, capsys, "--out", str(tmp_path / "runs"), "--plot",
                str(plot))
    header = "| Lidar lines | " + " | ".join(LABELS[m] for m in METRICS) + " |"
    rows = lines[lines.index(header) + 2:lines.index(header) + 5]
    assert [r.split(" | ")[0] for r in rows] == ["| 0", "| 8", "| 64"]
    for row in rows:
        values = [float(v) for v in row.strip("| ").split(" | ")[1:]]
        assert len(values) == len(METRICS) and all(0 <= v <= 1 for v in values)
    assert lines[-1].startswith("The paper's trend (8 to 64 lines equally good) ")
    picture = read_image(plot)
    assert picture.shape == (420, 720, 3) and picture.std() > 0.05  # a drawing, not blank


def test_cleaned_lidar(tmp_path, capsys):
    table, pictures = tmp_path / "cleaned.md", tmp_path / "pictures"
    lines = run("cleaned_lidar", table, capsys, "--out", str(tmp_path / "run"), "--pictures",
                str(pictures))
    text = "\n".join(lines)
    steps = lines[lines.index("| training step | kept | removed | picture |") + 2:][:2]
    counts = []
    for row, step in zip(steps, (1, 2)):
        cells = row.strip("| ").split(" | ")
        assert cells[0] == str(step) and cells[3] == f"`cleaned_lidar_step_{step}.png`"
        counts.append((int(cells[1]), int(cells[2])))
        panel = read_image(pictures / f"cleaned_lidar_step_{step}.png")
        assert panel.ndim == 3 and panel.shape[1] > 2 * 1242  # two KITTI-wide tiles
    assert len({kept + removed for kept, removed in counts}) == 1  # every point is one or other
    assert "17781 Lidar points" in text  # the real scan of the frame, in full
    assert lines[-1].startswith("The paper's trend (more erroneous points removed as "
                                "training goes on) ")
    assert np.isfinite([c for pair in counts for c in pair]).all()
