"""``lsn eval`` on the shared KITTI 2015 frame, lsn.evaluation, and eval's bad-input paths."""

import json
import math

import numpy as np
import pytest
import torch

import lsn
from conftest import SCALE, assert_one_line_error, tiny_net

from lsn.evaluation import METRIC_LABELS, evaluate_model, format_table
from lsn.io import write_disparity_png


def test_eval_kitti2015_prints_the_table_and_writes_json(shared, run_lsn, model_args, tmp_path):
    out = tmp_path / "results.json"
    code, printed, err = run_lsn("eval", "kitti2015", shared / "kitti2015", "--json", out,
                                 "--max-frames", "1", "--scale", SCALE, "--no-progress",
                                 *model_args)
    assert code == 0, err
    for label in METRIC_LABELS.values():          # both bad-pixel definitions among them
        assert label in printed
    assert "model all pooled" in printed and "model all mean" in printed
    results = json.loads(out.read_text())
    assert results["frames"] == 1 and results["dataset"]["name"] == "kitti2015"
    assert results["checkpoint"].endswith("tiny.pt")
    pooled, mean = results["model"]["all"]["pooled"], results["model"]["all"]["mean"]
    assert set(pooled) == set(METRIC_LABELS) and pooled["density"] == 1.0
    assert pooled["kitti_bad3"] <= pooled["bad3"] <= 1.0
    assert mean["bad3"] == pytest.approx(pooled["bad3"])   # one image: the same
    assert results["per_image"][0]["name"] == "000046_10"
    # the table shows the JSON's numbers
    row = next(line for line in printed.splitlines() if line.startswith("bad-3"))
    assert f"{pooled['bad3']:.4f}" in row


class _Frames(torch.utils.data.Dataset):
    """Two tiny frames with ground truth, Lidar on the first; one without ground truth."""

    def __init__(self):
        rng = np.random.default_rng(0)
        self.items = []
        for i in range(3):
            image = torch.from_numpy(rng.random((3, 24, 40)).astype(np.float32))
            gt = torch.full((1, 24, 40), 4.0)
            lidar = torch.zeros(1, 24, 40)
            if i == 0:
                lidar[:, ::3, ::4] = 4.0
            item = {"left": image, "right": image, "lidar_left": lidar,
                    "lidar_right": lidar.clone(), "focal": 700.0, "baseline": 0.5,
                    "name": f"f{i}"}
            if i < 2:
                item["gt_left"] = gt
            self.items.append(item)

    def __len__(self):
        return len(self.items)

    def __getitem__(self, i):
        return self.items[i]


def test_evaluate_model_pools_and_averages():
    results = evaluate_model(tiny_net(), _Frames())
    assert results["frames"] == 2 and results["skipped_no_gt"] == 1
    assert [r["name"] for r in results["per_image"]] == ["f0", "f1"]
    lidar = results["lidar"]["all"]["pooled"]       # the input Lidar's own row
    assert lidar["bad3"] == 0.0 and 0 < lidar["density"] < 0.2
    json.dumps(results)                              # JSON-ready
    table = format_table(results)
    assert "lidar all pooled" in table and "KITTI bad-3" in table
    only = evaluate_model(tiny_net(), _Frames(), max_frames=1)
    assert only["frames"] == 1


def test_evaluate_model_scores_lsn_fuse_with_a_classical_matcher():
    """classical=None scores lsn.predict, a matcher lsn.fuse: each frame's metrics are those
    of that door's disparity on the frame."""
    from lsn.metrics import evaluate

    net, frames = tiny_net(), _Frames()
    for classical in (None, "sgbm"):
        results = evaluate_model(net, frames, classical=classical, max_frames=1)
        assert results["options"]["classical"] == classical
        item = frames[0]
        if classical is None:
            pred = lsn.predict(net, item["left"], item["right"], item["lidar_left"],
                               item["lidar_right"])
        else:
            pred = torch.from_numpy(lsn.fuse(item["left"], item["right"], item["lidar_left"],
                                             item["lidar_right"], model=net, classical="sgbm",
                                             progress=False))[None, None]
        expected = evaluate(pred, item["gt_left"][None], focal=700.0, baseline=0.5)
        got = results["per_image"][0]["metrics"]
        for metric, value in expected.items():  # (the depth metrics are None here: > 80 m)
            if math.isfinite(float(value)):
                assert got[metric] == pytest.approx(float(value), rel=1e-5, abs=1e-7), metric


@pytest.fixture
def rig_with_gt(small_pair, tmp_path):
    """A folder in StereoFolder's layout: the small pair as frame a, ground truth 4 px."""
    root = tmp_path / "rig"
    for side, path in zip(("left", "right"), small_pair):
        (root / side).mkdir(parents=True)
        (root / side / "a.png").write_bytes(path.read_bytes())
    write_disparity_png(root / "gt_left" / "a.png", np.full((48, 64), 4.0, np.float32))
    return root


def test_eval_says_what_it_scored(run_lsn, model_args, rig_with_gt):
    base = ("eval", "folder", rig_with_gt, "--arg", "focal=700", "--arg", "baseline=0.5",
            "--no-progress", *model_args)
    code, fused, err = run_lsn(*base)
    assert code == 0, err
    assert "lsn.fuse, merged with census-sgm" in fused
    code, alone, err = run_lsn(*base, "--classical", "none")
    assert code == 0, err
    assert "the network alone (lsn.predict)" in alone


def test_evaluate_model_without_ground_truth_is_an_error():
    data = _Frames()
    data.items = data.items[2:]
    with pytest.raises(ValueError, match="has ground truth"):
        evaluate_model(tiny_net(), data)


def test_format_table_shows_missing_values_as_dashes():
    metrics = {k: math.nan if k == "epe" else 0.5 for k in METRIC_LABELS}
    metrics["epe"] = None
    table = format_table({"model": {"all": {"pooled": metrics, "mean": metrics}}, "frames": 1})
    assert next(line for line in table.splitlines() if line.startswith("EPE")).split()[-1] == "-"


def test_eval_folder_with_ground_truth(run_lsn, model_args, rig_with_gt):
    code, printed, err = run_lsn("eval", "folder", rig_with_gt, "--arg", "focal=700",
                                 "--arg", "baseline=0.5", "--no-progress", *model_args)
    assert code == 0, err
    assert "bad-3 (> 3 px)" in printed


# -- bad input -------------------------------------------------------------------------------------
def test_eval_errors(run_lsn, model_args, tiny, tmp_path):
    assert_one_line_error(run_lsn("eval", "kitti3000", tmp_path, *model_args), "kitti3000",
                          "kitti2015")
    assert_one_line_error(run_lsn("eval", "kitti2015", tmp_path / "none", *model_args),
                          "ROOT", "does not exist")
    assert_one_line_error(run_lsn("eval", "kitti2015", tmp_path, *model_args),
                          "Kitti2015", "no frames")
    assert_one_line_error(run_lsn("eval", "kitti2015", tmp_path, "--arg", "colour=1",
                                  *model_args), "--arg", "'colour'")
    assert_one_line_error(run_lsn("eval", "kitti2015", tmp_path, "--max-frames", "0",
                                  *model_args), "--max-frames")
    assert_one_line_error(run_lsn("eval", "kitti2015", *model_args), "ROOT", "needs its folder")
    assert_one_line_error(run_lsn("eval", "synthetic", tmp_path, *model_args), "ROOT",
                          "takes no folder")


def test_eval_generated_synthetic_scenes_needs_no_folder(run_lsn, model_args, tmp_path):
    out = tmp_path / "synthetic.json"
    code, printed, err = run_lsn("eval", "synthetic", "--arg", "length=2", "--arg", "seed=5",
                                 "--arg", "size=[64, 128]", "--json", out, "--no-progress",
                                 *model_args)
    assert code == 0, err
    results = json.loads(out.read_text())
    assert results["frames"] == 2
    assert results["dataset"]["args"] == {"length": 2, "seed": 5, "size": [64, 128]}
    assert 0.0 <= results["model"]["all"]["pooled"]["bad3"] <= 1.0


def test_eval_checkpoint_errors(shared, run_lsn, tiny, tmp_path):
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"PK\x03\x04 not really a zip")
    assert_one_line_error(run_lsn("eval", "kitti2015", shared / "kitti2015", "--checkpoint",
                                  corrupt), "corrupt.pt", "corrupt")
    assert_one_line_error(run_lsn("eval", "kitti2015", shared / "kitti2015", "--model",
                                  tiny["spec"], "--checkpoint", tiny["other"]),
                          "are of another architecture")


def test_eval_help(run_lsn):
    with pytest.raises(SystemExit) as info:
        run_lsn("eval", "--help")
    assert info.value.code == 0


