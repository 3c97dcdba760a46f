"""The ablation examples (``examples/feedback_loop.py``, ``losses.py``,
``fusion_strategies.py``, ``plane_fitting.py``) in smoke mode, in-process: the table file's
rows and columns, its caption and its ordering line, and stdout equal to the file. The four
share one runs folder, as the examples do, so a row two tables have trains once. Then
``feedback_loop.py`` at paper scale on a tiny fake KITTI tree."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path
from types import ModuleType

import pytest

from lsn.ablation import LABELS, METRICS, Row, row_key, row_spec
from lsn.training.trainer import TrainOptions
from shared_data import needs_shared_data

TESTS = Path(__file__).resolve().parents[1]
EXAMPLES = TESTS.parent / "examples"
RUNS = TESTS.parent / "pretraining" / "ablations" / "table4" / "neutral-supervised"
needs_data = needs_shared_data("middlebury2014_unlabeled")

pytestmark = pytest.mark.slow

ORDERING = re.compile(r"The paper's ordering by > 3 px \((.+)\) (held|did not hold)"
                      r"( \(rows within .+ count as not told apart\))? at this scale "
                      r"\(ours: (.+)\)\.")


def load(path: Path, name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def example():
    """``example(name)``: the example script ``name`` as a module (its ``main(argv)``)."""
    with pytest.MonkeyPatch.context() as patch:
        patch.syspath_prepend(str(EXAMPLES))  # the scripts import _ablation_cli beside them
        yield lambda name: load(EXAMPLES / f"{name}.py", f"ablation_example_{name}")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The runs folder the four smoke tests share."""
    return tmp_path_factory.mktemp("ablation_runs")


def smoke(example, capsys, tmp_path, name: str, *options: str) -> tuple[ModuleType, str]:
    """Run example ``name`` with ``--smoke`` and ``options``; its module and table text, after
    checking that stdout is the table file."""
    module = example(name)
    table = tmp_path / f"{name}.md"
    capsys.readouterr()
    assert module.main(["--smoke", "--table", str(table), *options]) == 0
    text = table.read_text()
    assert capsys.readouterr().out == text
    return module, text


def smoke_steps() -> int:
    """The steps of a smoke run (on the path through the ``example`` fixture)."""
    import _ablation_cli

    return _ablation_cli.SMOKE_STEPS


def table_rows(text: str, header: list[str]) -> dict[str, list[str]]:
    """The rows of the markdown table with ``header``: row name -> its other cells."""
    lines = text.splitlines()
    start = lines.index("| " + " | ".join(header) + " |")
    assert lines[start + 1] == "|" + " --- |" * len(header)
    rows = {}
    for line in lines[start + 2:]:
        if not line.startswith("| "):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert len(cells) == len(header), line
        rows[cells[0]] = cells[1:]
    return rows


def check_table(text: str, rows: list[Row], metrics=METRICS) -> dict[str, list[str]]:
    """The main table: one line per row, our figures and the paper's in the metric columns."""
    header = ["row"] + [f"{LABELS[m]} (ours)" for m in metrics] + [
        f"{LABELS[m]} (paper)" for m in metrics]
    found = table_rows(text, header)
    assert list(found) == [row.name for row in rows]
    for row in rows:
        ours, paper = found[row.name][:len(metrics)], found[row.name][len(metrics):]
        assert all(re.fullmatch(r"\d\.\d{4}", v) for v in ours), ours
        assert paper == [f"{row.paper[m]:.4f}" if m in row.paper else "-" for m in metrics]
    return found


TIE = 1e-3
"""lsn.ablation.ordering's tolerance: rows closer than this are not told apart."""
ROUNDING = 1e-4 + 1e-9
"""How far the difference of two values printed to 4 decimals may be from the true one."""


def check_ordering(line: str, rows: list[Row], table: dict[str, list[str]]) -> None:
    """The verdict follows from the numbers the line prints (and ``table``, the main table,
    prints the same > 3 px): "held" exactly when our ranking is the paper's and no two rows
    are within TIE; the note of rows not told apart exactly when two are (values closer to
    TIE than the rounding can tell count either way)."""
    match = ORDERING.fullmatch(line)
    assert match, line
    paper = sorted(rows, key=lambda r: r.paper["kitti_bad3"])
    assert match.group(1) == " < ".join(r.name for r in paper)
    ours = [part.rsplit(" ", 1) for part in match.group(4).split(", ")]
    names = [name for name, _ in ours]
    assert sorted(names) == sorted(r.name for r in rows)
    bad3 = METRICS.index("kitti_bad3")
    assert all(table[name][bad3] == value for name, value in ours), (line, table)
    values = [float(value) for _, value in ours]
    assert values == sorted(values), line  # ours: best first
    gaps = [b - a for a, b in zip(values, values[1:])]
    tied = match.group(3) is not None
    if tied:
        assert any(gap < TIE + ROUNDING for gap in gaps), line
    else:
        assert all(gap > TIE - ROUNDING for gap in gaps), line
    assert (match.group(2) == "held") == (names == [r.name for r in paper] and not tied), line


def check_document(text: str, source: str, scale: str) -> list[str]:
    """Title, the paper's table named, the scale's note under the table, one last line."""
    lines = text.splitlines()
    assert lines[0].startswith("# ") and text.endswith("\n") and lines[-1]
    assert f"Regenerates {source}" in text and " of Cheng et al., Noise-Aware " in text
    assert re.search(rf"^{scale} scale: .*, {smoke_steps()} steps; judged on ", text, re.M), text
    return lines


# -- CPU scale, smoke ------------------------------------------------------------------------
CELL = re.compile(r"(\d\.\d{4}) \[(\d\.\d{4}), (\d\.\d{4})\]")
PAIR = re.compile(r"(.+) / (.+) (\d\.\d{3})x \[(\d\.\d{3}), (\d\.\d{3})\] "
                  r"\((better|worse|not told apart)\)")


@needs_data
def test_feedback_loop(example, capsys, tmp_path):
    """Table 4 from the committed runs: each row's mean inside its interval, the paper's
    figures beside them, the learning curves and the cleaning table, and a verdict that
    follows from the pairs' intervals."""
    assert all((RUNS / f"{m}-seed{s}" / "weights.safetensors").is_file()
               for m in ("full", "type1", "type2") for s in (0, 1, 2))  # committed
    module, text = smoke(example, capsys, tmp_path, "feedback_loop")
    assert text.startswith("# Ablation study on the feedback loop\n")
    assert "Regenerates Table 4" in text and "the filter acts from step 0" in text
    header = ["row"] + [f"{LABELS[m]} (ours)" for m in METRICS] + [
        f"{LABELS[m]} (paper)" for m in METRICS]
    found = table_rows(text, header)
    assert list(found) == ["Type 1", "Type 2", "Full model", "Full model, Verify at test",
                           "Input Lidar"]
    for row in module.RUN_ROWS:
        for value in found[row.name][:len(METRICS)]:
            mean, low, high = map(float, CELL.fullmatch(value).groups())
            assert low <= mean <= high
        assert found[row.name][len(METRICS):] == [f"{row.paper[m]:.4f}" for m in METRICS]
    assert re.search(r"^CPU scale: lidarstereonet-lite .*, 800 steps a row, .*seeds 0 1 2; "
                     r"judged on the 1 smoke scenes", text, re.M), text
    for what in ("training loss (all terms)", "Lidar term L_l"):
        assert f"Learning curve, {what}" in text
    curve = table_rows(text, ["row"] + [f"{w * 100 + 1}-{w * 100 + 100}" for w in range(8)])
    assert list(curve) == ["Type 1", "Type 2", "Full model"]
    cleaning = table_rows(text, ["row", "Lidar points", "wrong (simulator)", "removed",
                                 "precision", "recall"])
    assert list(cleaning) == ["Type 1", "Type 2", "Full model"]
    for points, wrong, removed, *ratios in cleaning.values():
        assert int(points) > int(wrong) > 0 and 0 <= int(removed) <= int(points)
        assert all(r == "-" or 0 <= float(r) <= 1 for r in ratios)
    verdict = text.splitlines()[-1]
    head, pairs = verdict.split(" at this scale: ")
    assert head.startswith("The paper's ordering by > 3 px (Full model < Type 2 < Type 1) ")
    judged = [PAIR.fullmatch(p).groups() for p in pairs.rstrip(".").split("; ")]
    assert [(a, b) for a, b, *_ in judged] == [("Full model", "Type 2"),
                                               ("Full model", "Type 1"), ("Type 2", "Type 1")]
    for *_, ratio, low, high, said in judged:
        assert float(low) <= float(ratio) <= float(high)
        assert said == ("better" if float(high) < 1 else "worse" if float(low) > 1
                        else "not told apart") or abs(float(high) - 1) < 1e-3 or \
            abs(float(low) - 1) < 1e-3   # printed to 3 decimals
    assert head.endswith(" held") == all(p[-1] == "better" for p in judged)


@needs_data
def test_losses(example, capsys, tmp_path, runs):
    module, text = smoke(example, capsys, tmp_path, "losses", "--out", str(runs))
    lines = check_document(text, "Table 5", "CPU")
    scale = module.scale_from(module.parse("losses", "", ["--smoke"]))
    rows, same = module.rows_for(scale)
    assert [r.name for r in rows] == ["L_l", "L_w + L_s", "L_w + L_s + L_l",
                                      "L_w + L_s + L_l + L_p"]
    found = check_table(text, rows)
    # the all-four row is the full model's run (the lite preset's loss is the paper's)
    assert "the same run as the Full model of feedback_loop.py" in same and same in text
    options = TrainOptions(**scale.train)
    assert row_key(row_spec(rows[-1], scale), scale, options) == row_key(
        row_spec(Row("Full model"), scale), scale, options)
    check_ordering(lines[-1], rows, found)


@needs_data
def test_fusion_strategies(example, capsys, tmp_path, runs):
    module, text = smoke(example, capsys, tmp_path, "fusion_strategies", "--out", str(runs))
    lines = check_document(text, "Table 6", "CPU")
    scale = module.scale_from(module.parse("fusion_strategies", "", ["--smoke"]))
    rows = module.rows_for(scale)
    found = check_table(text, rows)
    no_fusion, early, ours = (row_spec(r, scale) for r in rows)
    assert rows[0].lidar_lines == 0 and rows[1].lidar_lines is None
    assert no_fusion.lidar_encoder.type == "none" and no_fusion.fusion == "late"
    assert early.lidar_encoder.type == "none" and early.fusion == "early"
    assert no_fusion.matching.guidance == early.matching.guidance == "none"
    assert ours.matching.guidance == "hint_plane"  # the lite preset's, turned off above
    assert "which the No Fusion and Early fusion rows turn off" in text
    assert re.search(r"Our method 100% of its parameters", text)
    check_ordering(lines[-1], rows, found)


@needs_data
def test_plane_fitting(example, capsys, tmp_path, runs):
    module, text = smoke(example, capsys, tmp_path, "plane_fitting", "--out", str(runs))
    lines = check_document(text, "the supplementary material's \"Hard versus Soft Plane "
                           "Fitting\"", "CPU")
    groups = [module.rows_at(n) for n in (300, 1000)]
    rows = [row for pair in groups for row in pair]
    assert [r.name for r in rows] == ["Soft (SLIC 300)", "Hard (SLIC 300)",
                                      "Soft (SLIC 1000)", "Hard (SLIC 1000)"]
    found = check_table(text, rows)
    assert [cells[6] for cells in found.values()] == ["0.0327", "0.0452"] * 2  # > 3 px only
    assert "Stereo SLIC, 3.97%, has no counterpart here: we have SLIC only" in text
    first, second = lines[-1].split(" 1000 segments: ")
    assert first.startswith("300 segments: ")
    check_ordering(first.removeprefix("300 segments: "), groups[0], found)
    check_ordering(second, groups[1], found)
    # the second count trains on its own data; the first's soft row is the full model
    scale = module.scale_from(module.parse("plane_fitting", "", ["--smoke"]))
    options = TrainOptions(**scale.train)
    keys = {row_key(row_spec(r, s), s, options) for r, s in
            [(Row("Full model"), scale), (groups[0][0], module.with_superpixels(scale, 300))]}
    assert len(keys) == 1
    other = module.with_superpixels(scale, 1000)
    assert other.data["superpixels"] == 1000 and scale.data["superpixels"] == 300


# -- paper scale on a fake KITTI tree ---------------------------------------------------------
@pytest.fixture
def kitti(tmp_path, monkeypatch):
    """``root/odometry`` (sequence 00, 2 frames), ``root/raw``, ``root/kitti2015`` and
    ``root/kitti141.txt`` (2 frames) in KITTI's layouts, from the writers of the KITTI loader
    tests, with frames of 128 x 256 (the smallest the lite network trains on)."""
    writers = load(TESTS / "data" / "test_kitti.py", "ablation_kitti_writers")
    monkeypatch.setattr(writers, "H", 128)
    monkeypatch.setattr(writers, "W", 256)
    root = tmp_path / "kitti"
    writers.write_odometry(root / "odometry", sequences=("00",))
    writers.write_raw(root / "raw")
    writers.write_kitti2015(root / "kitti2015")
    (root / "kitti141.txt").write_text("2011_09_26_drive_0001_sync/0000000000 000000\n"
                                       "2011_09_26_drive_0002_sync/0000000001 000001\n")
    return root


def test_feedback_loop_at_paper_scale(example, capsys, tmp_path, kitti):
    module, text = smoke(example, capsys, tmp_path, "feedback_loop", "--scale", "paper",
                         "--root", str(kitti), "--out", str(tmp_path / "runs"))
    lines = check_document(text, "Table 4", "Paper")
    found = check_table(text, module.ROWS)
    assert "smoke test of the paper's setting (lidarstereonet from" in text
    assert "with lidarstereonet-lite on crops of 128x256" in text
    assert f"1 epochs of {smoke_steps()} KITTI odometry frames" in text
    assert "judged on KITTI 141" in text
    assert ("Precision and recall of the removed points: not measured at paper scale (KITTI "
            "has no labels of wrong Lidar points") in text
    assert "| Lidar points |" not in text
    check_ordering(lines[-1], module.ROWS, found)
    assert len(list((tmp_path / "runs").glob("*/last.pt"))) == 3
