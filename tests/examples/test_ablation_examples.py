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
    assert "By kind of scene, > 3 px" in text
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


COMMITTED_SEEDS = {"losses": (0, 1), "fusion_strategies": (0, 1), "plane_fitting": (0, 1)}
"""The seeds of each table whose runs are committed finished (run-issue41.sh trains the
others); none: the table's first runs are still training, and its test waits for them."""


def check_committed(module, text: str, curves: list[str]) -> None:
    """A table judged from committed runs: each row's mean inside its interval and the
    paper's figures beside it, the note naming the start and the seeds, a learning curve of
    each of ``curves`` with a line a row, a note on what would tell the rows apart, and a
    verdict that follows from the pairs' intervals."""
    from lsn.ablation import run_folder

    seeds = COMMITTED_SEEDS[module.NAME]
    for row in module.RUN_ROWS:
        for seed in seeds:
            assert (run_folder(module.COMMITTED.runs, row, seed)
                    / "weights.safetensors").is_file()   # committed
    found = table_rows(text, ["row"] + [f"{LABELS[m]} (ours)" for m in METRICS] + [
        f"{LABELS[m]} (paper)" for m in METRICS])
    assert list(found) == [row.name for row in module.RUN_ROWS] + ["Input Lidar"]
    for row in module.RUN_ROWS:
        for value in found[row.name][:len(METRICS)]:
            mean, low, high = map(float, CELL.fullmatch(value).groups())
            assert low <= mean <= high
        assert found[row.name][len(METRICS):] == [
            f"{row.paper[m]:.4f}" if m in row.paper else "-" for m in METRICS]
    assert re.search(r"^CPU scale: lidarstereonet-lite .* from the neutral start "
                     r"neutral-supervised.safetensors .*, 1500 steps a row, .*on the real KITTI "
                     r"raw frames with their scans and synthetic scenes \(the scanner Lidar "
                     rf"preset\), seeds {' '.join(map(str, seeds))}; judged on the 1 smoke "
                     r"scenes", text, re.M), text
    assert "By kind of scene, > 3 px" in text and "On the indoor and outdoor (Middlebury, " \
        "ETH3D) units alone: The paper's ordering" in text   # the smoke scene is indoor
    for what in curves:
        assert f"Learning curve, {what}" in text
    curve = table_rows(text, ["row"] + [f"{w * 100 + 1}-{w * 100 + 100}" for w in range(15)])
    assert list(curve) == [row.name for row in module.RUN_ROWS]
    verdict = text.splitlines()[-1]
    head, pairs = verdict.split(" at this scale: ")
    ranked = sorted(module.RUN_ROWS, key=lambda r: r.paper["kitti_bad3"])
    assert head.startswith(f"The paper's ordering by > 3 px "
                           f"({' < '.join(r.name for r in ranked)}) ")
    judged = [PAIR.fullmatch(p).groups() for p in pairs.rstrip(".").split("; ")]
    assert [(a, b) for a, b, *_ in judged] == [
        (a.name, b.name) for i, a in enumerate(ranked) for b in ranked[i + 1:]]
    for *_, ratio, low, high, said in judged:
        assert float(low) <= float(ratio) <= float(high)
    assert head.endswith(" held") == all(p[-1] == "better" for p in judged)
    apart = any(p[-1] == "not told apart" for p in judged)
    assert ("Not told apart: " in text) == apart
    assert ("Every pair the paper orders is told apart at this scale." in text) != apart


PLANE_PAIR_SEEDS = (0, 1, 2)
"""The seeds of Table 5's plane pair (all four terms against L_w + L_s + L_l) whose runs are
committed finished: a third seed of that pair alone (run-issue41.sh's last phase)."""


def committed_smoke(example, capsys, tmp_path, name: str, *options: str):
    if not COMMITTED_SEEDS[name]:
        pytest.skip(f"{name}: no seed of its committed runs has finished yet "
                    "(pretraining/ablations/run-issue41.sh trains them)")
    seeds = [str(s) for s in COMMITTED_SEEDS[name]]
    return smoke(example, capsys, tmp_path, name, "--seeds", *seeds, *options)


@needs_data
def test_losses(example, capsys, tmp_path):
    """Table 5 from the committed runs: the four loss rows on the core architecture."""
    module, text = committed_smoke(example, capsys, tmp_path, "losses", "--pair-seeds",
                                   *map(str, PLANE_PAIR_SEEDS))
    assert text.startswith("# Evaluation of different loss functions\n")
    # the plane pair over more seeds than the table's: its own section, the pair's verdict
    pair = (f"The plane term's pair alone over seeds {' '.join(map(str, PLANE_PAIR_SEEDS))} "
            "(its interval straddled 1 over the table's seeds")
    assert (pair in text) == (PLANE_PAIR_SEEDS != COMMITTED_SEEDS["losses"])
    if pair in text:
        section = text[text.index(pair):]
        assert table_rows(section, ["row", "driving (KITTI), 0 units", "indoor and outdoor "
                                    "(Middlebury, ETH3D), 1 units"]).keys() == {
            "L_w + L_s + L_l", "L_w + L_s + L_l + L_p", "Input Lidar"}
        assert re.search(r"^Over all units: The paper's ordering by > 3 px \(L_w \+ L_s \+ "
                         r"L_l \+ L_p < L_w \+ L_s \+ L_l\) (held|did not hold)", section, re.M)
    assert [r.name for r in module.RUN_ROWS] == ["L_l", "L_w + L_s", "L_w + L_s + L_l",
                                                 "L_w + L_s + L_l + L_p"]
    assert "\"evaluated on Core Architecture only\"" in text
    check_committed(module, text, ["training loss (all terms)", "Lidar term L_l",
                                   "warping term L_w"])


@needs_data
def test_fusion_strategies(example, capsys, tmp_path):
    """Table 6 from the committed runs, late fusion being Table 5's all-four run."""
    module, text = committed_smoke(example, capsys, tmp_path, "fusion_strategies")
    assert [r.name for r in module.RUN_ROWS] == ["No Fusion", "Early fusion", "Our method"]
    assert module.RUN_ROWS[-1].runs == EXAMPLES.parent / "pretraining" / "ablations" / \
        "table5" / "neutral-supervised"
    assert "which the No Fusion and Early fusion rows turn off" in text
    assert "No Fusion is judged without the Lidar input." in text
    check_committed(module, text, ["training loss (all terms)", "Lidar term L_l"])


@needs_data
def test_plane_fitting(example, capsys, tmp_path):
    """Soft against hard plane fitting from the committed runs: the paper's bad-3 only."""
    module, text = committed_smoke(example, capsys, tmp_path, "plane_fitting")
    assert [r.name for r in module.RUN_ROWS] == ["Soft (SLIC 1000)", "Hard (SLIC 1000)"]
    assert "Stereo SLIC, 3.97%, has no counterpart here: we have SLIC only" in text
    check_committed(module, text, ["training loss (all terms)", "plane fitting term L_p"])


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


def test_paper_scale_loss_and_fusion_rows_are_the_core_architecture(example, kitti):
    """The paper: "all ablation studies on losses and fusion strategies are evaluated on Core
    Architecture only"; so is each paper-scale row, and the all-four row is Type 1's run."""
    from lsn.ablation import paper_scale

    scale = paper_scale(kitti, epochs=1)
    rows, same = example("losses").rows_for(scale)
    assert all(row_spec(r, scale).feedback.mode == "type1" for r in rows)
    assert same.endswith("the same run as Type 1 of feedback_loop.py.")
    options = TrainOptions(**scale.train)
    assert row_key(row_spec(rows[-1], scale), scale, options) == row_key(
        row_spec(Row("Type 1", {"feedback": {"mode": "type1"}}), scale), scale, options)
    fusion = example("fusion_strategies").rows_for(scale)
    assert all(row_spec(r, scale).feedback.mode == "type1" for r in fusion)
    assert [row_spec(r, scale).fusion for r in fusion] == ["late", "early", "late"]
    assert row_spec(fusion[0], scale).lidar_encoder.type == "none"
