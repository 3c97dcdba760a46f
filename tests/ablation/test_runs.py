"""lsn.ablation's committed runs (trained once a seed, resumed, reused) and their judging: each
scene and seed against lsn.evaluation directly, the learning curves against a hand count, and
the verdicts against values whose order is known."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from lsn.ablation import (LIDAR_ROW, RunRow, compare, interval_ordering, interval_table, judge,
                          learning_curves, run_folder, steps_done, trained_runs)
from lsn.ablation.scales import _scene_sample
from lsn.build import build_model
from lsn.data.validation import ValidationScene
from lsn.errors import InputError
from lsn.evaluation import evaluate_model
from lsn.pretrained import read_weights, save_weights

TINY = {"image_encoder": {"type": "psm", "channels": 8, "width": 4, "blocks": [1, 1, 1, 1],
                          "pool_sizes": [8, 4, 2, 1]},
        "lidar_encoder": {"type": "sparse_conv", "channels": 4},
        "matching": {"type": "hourglass", "max_disparity": 16, "channels": 4,
                     "hourglasses": 1},
        "loss": {"type": "lidarstereonet", "plane": None},
        "feedback": {"mode": "full", "start_step": 0}}


def tiny_net(seed: int):
    torch.manual_seed(seed)
    return build_model(TINY).eval()


@pytest.fixture
def row_and_start(tmp_path):
    """A run spec of two tiny steps on synthetic frames, and start weights."""
    spec = {"model": TINY,
            "data": {"dataset": "synthetic", "args": {"length": 2, "size": [40, 72],
                                                     "max_disparity": 12, "seed": 3},
                     "crop": [32, 64], "augment": False},
            "train": {"steps": 2, "checkpoint_every": 1, "lr": 1e-3}}
    path = tmp_path / "row.json"
    path.write_text(json.dumps(spec))
    start = tmp_path / "start.safetensors"
    net = tiny_net(0)
    save_weights(start, net, net.spec)
    return RunRow("Full model", str(path), "full", {"kitti_bad3": 0.02}), start


def test_a_run_trains_once_a_seed_resumes_and_is_reused(row_and_start, tmp_path):
    row, start = row_and_start
    runs = tmp_path / "runs"
    nets = trained_runs([row], [0, 1], runs, start)
    assert sorted(nets["Full model"]) == [0, 1]
    for seed in (0, 1):
        folder = run_folder(runs, row, seed)
        assert folder.name == f"full-seed{seed}" and steps_done(folder) == 2
        assert (folder / "last.pt").is_file() and (folder / "run.json").is_file()
    seeds = [read_weights(run_folder(runs, row, s) / "weights.safetensors").state_dict
             for s in (0, 1)]
    assert any(not torch.equal(seeds[0][k], seeds[1][k]) for k in seeds[0])  # seeds differ
    started = read_weights(start).state_dict
    assert any(not torch.equal(seeds[0][k], started[k]) for k in started)  # it trained

    stamp = (run_folder(runs, row, 0) / "weights.safetensors").stat().st_mtime_ns
    again = trained_runs([row], [0], runs, None, train=False)  # finished: reused
    assert (run_folder(runs, row, 0) / "weights.safetensors").stat().st_mtime_ns == stamp
    state = again["Full model"][0].state_dict()
    assert all(torch.equal(state[k], seeds[0][k]) for k in seeds[0])

    with pytest.raises(InputError, match=r"unfinished .* \(2 of 3 steps\) and training is off"):
        trained_runs([row], [0], runs, start, train=False, steps=3)
    with pytest.raises(InputError, match=r"unfinished .* its start .*gone.safetensors is missing"):
        trained_runs([row], [0], runs, tmp_path / "gone.safetensors", steps=3)
    trained_runs([row], [0], runs, start, steps=3)  # resumed from step 2
    log = (run_folder(runs, row, 0) / "log.jsonl").read_text().splitlines()
    assert [json.loads(line)["step"] for line in log] == [1, 2, 3]


def test_a_run_without_a_start_trains_from_the_initialisation(row_and_start, tmp_path):
    row, start = row_and_start
    net = trained_runs([row], [0], tmp_path, None)["Full model"][0]
    notes = json.loads((run_folder(tmp_path, row, 0) / "weights.json").read_text())["notes"]
    assert "--init" not in notes and "--seed 0, step 2" in notes
    started = read_weights(start).state_dict
    state = net.state_dict()
    assert any(not torch.equal(state[k], started[k]) for k in started)


def test_a_row_of_another_table_keeps_its_own_runs_and_start(row_and_start, tmp_path):
    """Table 6's late fusion is Table 5's run (RunRow.runs); its other rows start from the
    start fitted to them (RunRow.start), not the table's."""
    row, start = row_and_start
    other = tmp_path / "table5"
    shared = RunRow("Our method", row.spec, "all", runs=other)
    assert run_folder(tmp_path / "table6", shared, 1) == other / "all-seed1"
    own = tmp_path / "own.safetensors"
    net = tiny_net(7)
    save_weights(own, net, net.spec)
    fitted = RunRow("Early", row.spec, "early", start=own)
    trained_runs([fitted], [0], tmp_path / "table6", tmp_path / "gone.safetensors")
    notes = json.loads((tmp_path / "table6" / "early-seed0" / "weights.json").read_text())
    assert f"--init {own}" in notes["notes"]   # its own start, though the table's is missing
    with pytest.raises(InputError, match=r"row 'Our method' seed 0 is unfinished in .*table5"):
        trained_runs([shared], [0], tmp_path / "table6", start, train=False)


def test_learning_curves_average_each_window_then_the_seeds(tmp_path):
    row = RunRow("r", "unused", "r")
    logs = {0: [(1, 1.0, 0.0), (2, 3.0, 2.0), (3, 5.0, 4.0)],   # step, loss, lidar
            1: [(1, 2.0, 1.0), (2, 2.0, 0.0)]}
    for seed, records in logs.items():
        folder = run_folder(tmp_path, row, seed)
        folder.mkdir()
        (folder / "log.jsonl").write_text("".join(
            json.dumps({"step": s, "loss": loss, "lidar": lidar}) + "\n"
            for s, loss, lidar in records))
    loss = learning_curves([row], [0, 1], tmp_path, key="loss", window=2)["r"]
    assert loss == [((1 + 3) / 2 + (2 + 2) / 2) / 2, 5.0]   # seed 1 has no second window
    lidar = learning_curves([row], [0, 1], tmp_path, key="lidar", window=2)["r"]
    assert lidar == [(2.0 + 1.0) / 2, 4.0]                   # zero terms: frames without Lidar
    nothing = learning_curves([row], [5], tmp_path)["r"]
    assert nothing == []


def scene(name: str, seed: int) -> ValidationScene:
    rng = np.random.default_rng(seed)
    h, w = 32, 64
    gt = np.full((h, w), 6.0, np.float32) + rng.uniform(0, 2, (h, w)).astype(np.float32)
    lidar = np.zeros((h, w), np.float32)
    lidar[::4, ::3] = gt[::4, ::3] + rng.normal(0, 1.5, (8, 22)).astype(np.float32)
    left = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    right = np.roll(left, -6, axis=1)
    return ValidationScene(name, left, right, lidar, gt, 100.0, 0.5, 0.0, 64,
                           np.zeros((h, w), bool), split="report", seed=0)


def test_judge_scores_every_scene_and_seed_as_evaluate_model_does():
    scenes = [scene("a@64", 1), scene("b@64", 2)]
    nets = {"A": {0: tiny_net(1), 1: tiny_net(2)}, "B": {0: tiny_net(3)}}
    judged = judge(nets, scenes, scale=1.0, metrics=("kitti_bad3", "abs_rel"))
    for row, by_seed in nets.items():
        for seed, net in by_seed.items():
            direct = evaluate_model(net, [_scene_sample(s, 64) for s in scenes])["per_image"]
            for record in direct:
                for m in ("kitti_bad3", "abs_rel"):
                    assert judged[m][row][record["name"]][seed] == pytest.approx(
                        record["metrics"][m])
                    lidar = judged[m][LIDAR_ROW][record["name"]]
                    assert lidar[seed] == pytest.approx(record["lidar_metrics"][m])
    assert set(judged["kitti_bad3"][LIDAR_ROW]["a@64"]) == {0, 1}  # every seed judged it
    verified = judge({"A": {0: nets["A"][0]}}, scenes, scale=1.0, verified={"A"},
                     metrics=("kitti_bad3",))["kitti_bad3"]["A"]
    direct = evaluate_model(nets["A"][0], [_scene_sample(s, 64) for s in scenes],
                            clean_lidar=True)["per_image"]
    assert [verified[r["name"]][0] for r in direct] == pytest.approx(
        [r["metrics"]["kitti_bad3"] for r in direct])
    bare = judge({"A": {0: nets["A"][0]}, "B": {0: nets["B"][0]}}, scenes, scale=1.0,
                 stereo_only={"A"}, metrics=("kitti_bad3",))["kitti_bad3"]
    direct = evaluate_model(nets["A"][0], [_scene_sample(s, 0) for s in scenes])["per_image"]
    assert [bare["A"][r["name"]][0] for r in direct] == pytest.approx(
        [r["metrics"]["kitti_bad3"] for r in direct])   # judged with no Lidar input
    assert [bare["A"][n][0] for n in ("a@64", "b@64")] != [
        judged["kitti_bad3"]["A"][n][0] for n in ("a@64", "b@64")]  # ... which the net uses
    assert bare[LIDAR_ROW] == {n: {0: v[0]} for n, v in judged["kitti_bad3"][LIDAR_ROW].items()}
    with pytest.raises(InputError, match="scenes: expected one version a scene"):
        judge(nets, [scenes[0], scenes[0]])
    with pytest.raises(InputError, match="scenes: expected at least one"):
        judge(nets, [])


def values(factor: dict[str, float]) -> dict:
    """kitti_bad3 of rows with a known order: row r is ``factor[r]`` times a base that varies
    by scene and seed (so every paired ratio is exactly the factor)."""
    rng = np.random.default_rng(0)
    base = {f"s{i}": {seed: float(rng.uniform(0.05, 0.3)) for seed in (0, 1, 2)}
            for i in range(6)}
    return {"kitti_bad3": {row: {s: {k: f * v for k, v in seeds.items()}
                                 for s, seeds in base.items()} for row, f in factor.items()}}


ROWS = [RunRow("Type 1", "x", "t1", {"kitti_bad3": 0.0310}),
        RunRow("Type 2", "x", "t2", {"kitti_bad3": 0.0302}),
        RunRow("Full model", "x", "f", {"kitti_bad3": 0.0198})]


def test_the_ordering_holds_only_where_every_pair_is_told_apart():
    held = interval_ordering(ROWS, values({"Type 1": 1.0, "Type 2": 0.8, "Full model": 0.5}))
    assert held.startswith("The paper's ordering by > 3 px (Full model < Type 2 < Type 1) "
                           "held at this scale: Full model / Type 2 0.625x [0.625, 0.625] "
                           "(better);")
    tied = interval_ordering(ROWS, values({"Type 1": 1.0, "Type 2": 1.0, "Full model": 0.5}))
    assert " did not hold " in tied and "Type 2 / Type 1 1.000x [1.000, 1.000] (not told " \
        "apart)" in tied
    reversed_ = interval_ordering(ROWS, values({"Type 1": 1.0, "Type 2": 0.9,
                                                "Full model": 2.0}))
    assert "Full model / Type 2 2.222x [2.222, 2.222] (worse)" in reversed_
    noisy = values({"Type 1": 1.0, "Full model": 1.0})["kitti_bad3"]
    noisy["Full model"]["s0"][0] *= 0.5  # one draw lower: an interval that holds 1
    verdict, s = compare(noisy, "Full model", "Type 1")
    assert verdict == "not told apart" and s["ratio_low"] < 1 <= s["ratio_high"]
    with pytest.raises(InputError, match="two or more with the paper's kitti_bad3"):
        interval_ordering(ROWS[:1], values({"Type 1": 1.0}))


def test_the_table_gives_each_row_its_mean_and_interval_and_the_paper():
    judged = values({"Type 1": 1.0, "Type 2": 0.8, "Full model": 0.5})
    judged["kitti_bad3"][LIDAR_ROW] = judged["kitti_bad3"]["Type 1"]
    lines = interval_table(ROWS, judged, ("kitti_bad3",)).splitlines()
    assert lines[0] == "| row | > 3 px (ours) | > 3 px (paper) |"
    assert [line.split(" | ")[0] for line in lines[2:]] == [
        "| Type 1", "| Type 2", "| Full model", f"| {LIDAR_ROW}"]
    for line, row in zip(lines[2:], ROWS):
        mean, low, high = map(float, line.split(" | ")[1].replace("[", "").replace(
            "]", "").replace(",", "").split())
        assert low <= mean <= high and not math.isclose(low, high)
        assert line.endswith(f" | {row.paper['kitti_bad3']:.4f} |")
    assert lines[-1].endswith(" | - |")


def test_the_input_lidar_row_says_on_how_many_scenes_it_was_judged():
    """A scene where no Lidar point has ground truth (a KITTI object frame judged on held-out
    points) gives the input Lidar no figure: its row is over the other scenes, and says so."""
    judged = values({"Type 1": 1.0, "Type 2": 0.8, "Full model": 0.5})
    judged["kitti_bad3"][LIDAR_ROW] = {s: v for s, v in judged["kitti_bad3"]["Type 1"].items()
                                       if s != "s0"}
    last = interval_table(ROWS, judged, ("kitti_bad3",)).splitlines()[-1]
    assert last.startswith(f"| {LIDAR_ROW} (5 of the 6 scenes: on the others no point of it "
                           "has ground truth) | ")
    mean = float(last.split(" | ")[1].split()[0])
    assert mean == pytest.approx(np.mean([np.mean(list(v.values())) for v in
                                          judged["kitti_bad3"][LIDAR_ROW].values()]), abs=1e-4)


def test_a_drives_frames_are_one_unit_of_the_bootstrap():
    """by_unit: the frames of a drive (near-copies) become one unit whose versions are its
    (frame, seed) pairs; a row's figure is then the mean over units, a scene its own unit."""
    from lsn.ablation import by_unit
    from lsn.intervals import point_mean

    judged = {"kitti_bad3": {"A": {"f1": {0: 0.1, 1: 0.3}, "f2": {0: 0.5, 1: 0.7},
                                   "venus": {0: 0.2, 1: 0.2}}}}
    units = by_unit(judged, {"f1": "drive", "f2": "drive", "venus": "venus"})["kitti_bad3"]
    assert units == {"A": {"drive": {("f1", 0): 0.1, ("f1", 1): 0.3, ("f2", 0): 0.5,
                                     ("f2", 1): 0.7},
                           "venus": {("venus", 0): 0.2, ("venus", 1): 0.2}}}
    assert point_mean(units, "A") == pytest.approx((0.4 + 0.2) / 2)
