"""``lsn eval`` on the shared KITTI 2015 frame, lsn.evaluation, and eval's bad-input paths."""

import json
import math

import numpy as np
import pytest
import torch

import lsn
from conftest import SCALE, assert_one_line_error, tiny_net

from lsn.evaluation import (METRIC_LABELS, PAPER_LABELS, evaluate_model, format_table,
                            paper_camera)
from lsn.io import write_disparity_png
from lsn.metrics import MAX_DEPTH, MIN_DEPTH, PAPER_METRICS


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
            item = {"left": image, "right": image.roll(-4, -1), "lidar_left": lidar,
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
    assert results["protocol"] == "lsn" and "paper" not in results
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


# -- the paper's protocol ------------------------------------------------------------------------
@pytest.fixture
def fixed_predict(monkeypatch):
    """lsn.predict replaced by "the prediction is the left image's first channel", so a test
    chooses each frame's prediction (see _frame)."""
    monkeypatch.setattr("lsn.pipeline.inference.predict",
                        lambda net, left, *args, **kw: left[:1][None].clone())


def _frame(name, pred, gt, noc=None, lidar=None, focal=700.0, baseline=0.5):
    """A sample whose prediction (under fixed_predict) is ``pred``, all (1, H, W)."""
    lidar = torch.zeros_like(gt) if lidar is None else lidar
    item = {"left": pred.expand(3, -1, -1).clone(), "right": pred.expand(3, -1, -1).clone(),
            "lidar_left": lidar, "lidar_right": lidar.clone(), "focal": focal,
            "baseline": baseline, "name": name, "gt_left": gt}
    if noc is not None:
        item["gt_noc_left"] = noc
    return item


def test_paper_protocol_scores_only_the_non_occluded_pixels(fixed_predict):
    gt = torch.full((1, 4, 1242), 50.0)
    noc = gt.clone()
    noc[..., :300] = 0                       # columns 0-299 occluded
    pred = gt.clone()
    pred[..., :300] += 10.0                  # wrong there only
    lidar = torch.zeros_like(gt)
    lidar[..., ::2, 200::50] = 50.0          # the Lidar row: exact, some points occluded
    frames = [_frame("a", pred, gt, noc=noc, lidar=lidar), _frame("b", pred, gt)]
    results = evaluate_model(None, frames, protocol="paper")
    assert results["protocol"] == "paper"
    paper = results["paper"]
    assert results["per_image"][0]["paper"]["metrics"]["kitti_bad3"] == 0.0   # noc only
    assert results["per_image"][0]["metrics"]["kitti_bad3"] == pytest.approx(300 / 1242)  # all
    assert results["model"]["all"]["mean"]["kitti_bad3"] > 0           # lsn's region "all"
    # frame b has no gt_noc_left: all its pixels scored, and said so
    assert paper["frames_without_noc"] == ["b"]
    assert [r["paper"]["region"] for r in results["per_image"]] == ["noc", "all"]
    assert paper["model"]["kitti_bad3"] == pytest.approx((0 + 300 / 1242) / 2)  # per image
    assert set(paper["model"]) == set(PAPER_METRICS)
    assert paper["lidar_frames"] == 1 and paper["lidar"]["kitti_bad3"] == 0.0
    assert paper["lidar"]["density"] == pytest.approx(2 * 19 / (4 * 942))  # columns 300, ..., 1200
    table = format_table(results)
    assert "1 frame(s) have no non-occluded ground truth (gt_noc_left)" in table
    assert "were scored: b" in table
    json.dumps(results)
    # only the noc-scored frame: nothing bad under paper, under lsn's all region 300 columns
    only_a = evaluate_model(None, frames[:1], protocol="paper")
    assert only_a["paper"]["model"]["kitti_bad3"] == 0.0
    assert only_a["paper"]["frames_without_noc"] == []
    assert "no non-occluded" not in format_table(only_a)
    assert only_a["model"]["all"]["mean"]["kitti_bad3"] == pytest.approx(300 / 1242)


def test_paper_protocol_uses_kittis_rule_averaged_per_image(fixed_predict):
    gt = torch.full((1, 4, 40), 100.0)
    noc_b = gt.clone()
    noc_b[..., 10:] = 0                      # frame b: a quarter of the pixels non-occluded
    frames = [_frame("a", gt + 4.0, gt, noc=gt.clone()),     # 4 px on 100 px: 4 %, not bad
              _frame("b", gt + 6.0, gt, noc=noc_b)]          # 6 px on 100 px: bad-2/3/5
    results = evaluate_model(None, frames, protocol="paper")
    first = results["per_image"][0]
    assert first["metrics"]["bad3"] == 1.0                   # the pure threshold: bad
    assert first["paper"]["metrics"]["kitti_bad2"] == 0.0    # the 5 % rule: not bad
    assert first["paper"]["metrics"]["kitti_bad3"] == 0.0
    for metric in ("kitti_bad2", "kitti_bad3", "kitti_bad5"):
        # per image (0 and 1) then averaged, not pooled over pixels (40 of 200 bad)
        assert results["paper"]["model"][metric] == pytest.approx(0.5), metric
    assert results["paper"]["cameras"] == [{"source": "frame", "frames": 2}]
    assert "the frame's own focal, baseline and doffs for 2 frame(s)" in format_table(results)


def test_paper_protocol_depth_uses_kittis_fixed_camera(fixed_predict):
    """1242 px wide: depth = 721.5377 * 0.54 / d, not the frame's 700 * 0.5, clamped to
    [1e-3, 80] m; Abs Rel and delta < 1.25 against a brute-force computation."""
    rng = np.random.default_rng(3)
    gt_np = rng.uniform(3.0, 30.0, (4, 1242))        # many depths beyond 80 m at d < 4.9
    pred_np = gt_np * rng.uniform(0.6, 1.4, gt_np.shape)
    gt, pred = torch.from_numpy(gt_np)[None].float(), torch.from_numpy(pred_np)[None].float()
    results = evaluate_model(None, [_frame("a", pred, gt, noc=gt.clone())], protocol="paper")

    def brute_force(fb):
        g, p = gt.double().numpy()[0], pred.double().numpy()[0]
        d_gt = np.clip(fb / g, MIN_DEPTH, MAX_DEPTH)
        d = np.clip(fb / p, MIN_DEPTH, MAX_DEPTH)
        return (np.mean(np.abs(d - d_gt) / d_gt),
                np.mean(np.maximum(d / d_gt, d_gt / d) < 1.25))

    abs_rel, delta1 = brute_force(721.5377 * 0.54)
    paper = results["paper"]["model"]
    assert paper["abs_rel"] == pytest.approx(abs_rel, rel=1e-9)
    assert paper["delta1"] == pytest.approx(delta1, rel=1e-9)
    assert paper["abs_rel"] != pytest.approx(brute_force(700.0 * 0.5)[0], rel=1e-3)
    # lsn's protocol: the frame's own camera
    assert results["model"]["all"]["mean"]["abs_rel"] == pytest.approx(
        brute_force(700.0 * 0.5)[0], rel=1e-9)
    assert results["per_image"][0]["paper"]["camera"] == {
        "source": "kitti", "focal": 721.5377, "baseline": 0.54, "doffs": 0.0}
    assert results["paper"]["cameras"] == [{"source": "kitti", "width": 1242,
                                            "focal": 721.5377, "baseline": 0.54, "frames": 1}]
    assert ("KITTI's fixed camera for 1 frame(s) 1242 px wide: f = 721.5377 px, B = 0.54 m"
            in format_table(results))
    # the other KITTI widths, and a frame of another width keeps its own camera
    assert {w: paper_camera(w, 700.0, 0.5)["focal"] for w in (1241, 1224, 1238, 1226)} == {
        1241: 718.856, 1224: 707.0493, 1238: 718.3351, 1226: 707.0912}
    assert paper_camera(40, 700.0, 0.5, 3.0) == {"source": "frame", "focal": 700.0,
                                                 "baseline": 0.5, "doffs": 3.0}


def test_eval_protocol_paper_prints_the_papers_table(run_lsn, model_args, rig_with_gt,
                                                      tmp_path):
    out = tmp_path / "paper.json"
    code, printed, err = run_lsn("eval", "folder", rig_with_gt, "--arg", "focal=700",
                                 "--arg", "baseline=0.5", "--protocol", "paper",
                                 "--classical", "none", "--json", out, "--no-progress",
                                 *model_args)
    assert code == 0, err
    lines = printed.splitlines()
    header = next(line for line in lines if line.startswith("method"))
    assert [c.strip() for c in header.split("  ") if c.strip()] == [
        "method", "Abs Rel", "> 2 px", "> 3 px", "> 5 px", "delta < 1.25", "density"]
    assert list(PAPER_LABELS) == list(PAPER_METRICS)
    results = json.loads(out.read_text())
    assert results["protocol"] == "paper" and results["frames"] == 1
    row = next(line for line in lines if line.startswith("model"))
    paper = results["paper"]["model"]
    assert row.split()[1:] == [f"{paper[m]:.4f}" for m in PAPER_METRICS[:-1]] + [
        f"{100 * paper['density']:.2f}", "%"]
    assert not any(line.startswith("Lidar") for line in lines)     # the rig has no Lidar
    assert "have no non-occluded ground truth (gt_noc_left)" in printed   # folder: gt_left only
    assert "the frame's own focal, baseline and doffs" in printed         # 64 px wide
    assert "bad-3 (> 3 px)" not in printed                                 # not lsn's table


def test_eval_protocol_must_be_one_of_the_choices(run_lsn, model_args, capsys):
    with pytest.raises(SystemExit) as info:
        run_lsn("eval", "synthetic", "--protocol", "matlab", *model_args)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "--protocol: invalid choice: 'matlab'" in err and "'paper'" in err
    with pytest.raises(ValueError, match="protocol"):
        evaluate_model(tiny_net(), _Frames(), protocol="matlab")
    with pytest.raises(ValueError, match="'paper' entry"):
        format_table({"model": {}, "frames": 1}, protocol="paper")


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


