"""The Trainer: it learns, it resumes exactly after a SIGKILL, it refuses bad checkpoints,
it survives non-finite losses up to a point, it keeps DDP ranks in step, and ``lsn train``
reports bad input on one line with exit code 2."""

from __future__ import annotations

import dataclasses
import json
import math
import signal
import subprocess
import threading
import time
import warnings
from pathlib import Path

import pytest
import torch

from train_helpers import (PYTHON, ROOT, SIZE, assert_same_tensors, free_port, log_records,
                           subprocess_env, tiny_model, tiny_run, write_json)

from lsn.build import build_model, model_spec
from lsn.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from lsn.cli import main
from lsn.data.synthetic import SyntheticScenes
from lsn.training.trainer import Trainer, TrainingDiverged, TrainOptions



@pytest.fixture(scope="module")
def frame():
    """One synthetic frame, served again and again."""
    return SyntheticScenes(length=1, size=SIZE, max_disparity=12, seed=3)


def trainer(frame, out_dir=None, **options) -> Trainer:
    return Trainer(tiny_model(), frame, out_dir=out_dir, device="cpu", progress=False,
                   options=TrainOptions(**options))


def params(trainer: Trainer) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in trainer.net.state_dict().items()}


def cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(["train", *argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err.strip()


def assert_one_line_error(code: int, err: str, *needles: str) -> None:
    assert code == 2, f"exit code {code}, stderr {err!r}"
    assert err.startswith("lsn train: error: ") and "\n" not in err, err
    for needle in needles:
        assert needle in err, f"{needle!r} not in {err!r}"


# -- 1. it learns ------------------------------------------------------------------------------
def test_a_few_steps_on_one_frame_lower_the_loss_and_log_every_step(frame, tmp_path):
    t = trainer(frame, tmp_path, steps=6, lr=1e-3, checkpoint_every=4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "tensor that requires grad to a scalar" warning
        records = t.fit()
    losses = [r["loss"] for r in records]
    assert len(losses) == 6 and all(math.isfinite(x) for x in losses)
    assert sum(losses[-3:]) / 3 < 0.9 * losses[0], losses
    # one JSON line per step with the terms, the Lidar counts and the throughput
    assert log_records(tmp_path / "log.jsonl") == records
    assert [r["step"] for r in records] == [1, 2, 3, 4, 5, 6]
    for key in ("lidar", "warping", "smoothness", "kept_left", "removed_left", "kept_right",
                "s_per_step", "samples_per_s"):
        assert key in records[0], key
    # checkpoints at step 4 and at the end, self-describing
    ckpt = load_checkpoint(tmp_path / "last.pt")
    assert ckpt.step == 6 and ckpt.spec == model_spec(tiny_model())
    assert ckpt.optimizer is not None
    assert_same_tensors(ckpt.weights, params(t), "checkpoint against the trained model")


def test_batches_are_the_same_with_worker_processes_and_leave_the_random_state_alone():
    """Crops and augmentation are drawn per item from (seed, rank, step): worker processes
    give the same batches as loading in the training process, every step differs, and the
    caller's torch random state is not consumed by data loading."""
    from lsn.data.transforms import Compose, PhotometricAugment, RandomCrop

    scenes = SyntheticScenes(length=3, size=(SIZE[0] + 8, SIZE[1] + 16), max_disparity=12,
                             seed=3, transform=Compose([RandomCrop(SIZE), PhotometricAugment()]))
    batches = {}
    for workers in (0, 1):
        t = Trainer(tiny_model(), scenes, device="cpu", progress=False,
                    options=TrainOptions(workers=workers, seed=5))
        t.step = 1  # from step 1: the item order and seeds of a resumed run
        stream = t.batches()
        torch.manual_seed(0)
        before = torch.get_rng_state()
        batches[workers] = [next(stream)["left"] for _ in range(4)]  # past an epoch's end
        assert torch.equal(torch.get_rng_state(), before)
        stream.close()
    for a, b in zip(batches[0], batches[1]):
        assert torch.equal(a, b)
    # from step 1 with seed 5 the frames are 1, 0 (end of epoch 0), then 2, 0: the same
    # frame at steps 2 and 4, with another crop and augmentation
    assert [t.sampler.set_epoch(e) or list(t.sampler) for e in (0, 1)] == [[2, 1, 0], [2, 0, 1]]
    assert not torch.equal(batches[0][1], batches[0][3])


# -- 2. SIGKILL and resume ---------------------------------------------------------------------
@pytest.mark.slow
def test_a_killed_run_resumes_exactly_from_its_last_checkpoint(tmp_path, capsys, monkeypatch):
    steps, every = 8, 3  # 2 frames: the checkpoint falls in the middle of the second epoch
    spec = write_json(tmp_path / "run.json", tiny_run(steps=steps, checkpoint_every=every))
    killed, reference = tmp_path / "killed", tmp_path / "reference"
    log = killed / "log.jsonl"
    child = subprocess.Popen(
        [PYTHON, "-m", "lsn", "train", str(spec), "--out", str(killed), "--threads", "1",
         "--no-progress"], cwd=ROOT, env=subprocess_env(), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    kill_at = every + 2  # two steps after the first checkpoint
    logged_at_kill: list[bytes] = []

    def watch() -> None:  # SIGKILL as soon as `kill_at` steps are logged
        deadline = time.monotonic() + 240
        while child.poll() is None and time.monotonic() < deadline:
            data = log.read_bytes() if log.is_file() else b""
            if data.count(b"\n") >= kill_at:
                child.send_signal(signal.SIGKILL)
                logged_at_kill.append(data)
                return
            time.sleep(0.01)

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        # meanwhile, the same run uninterrupted, in this process
        assert cli(capsys, str(spec), "--out", str(reference), "--threads", "1",
                   "--no-progress")[0] == 0
        watcher.join(timeout=240)
        _, child_err = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == -signal.SIGKILL, (
        f"the run was not killed (exit code {child.returncode}): {child_err[-2000:]}")
    ckpt = load_checkpoint(killed / "last.pt")
    assert ckpt.step == every
    before = log.read_bytes()
    assert before.startswith(logged_at_kill[0])
    kept = b"".join(before.splitlines(keepends=True)[:every])
    assert len(before.splitlines()) >= kill_at > ckpt.step  # steps past the checkpoint were lost
    with open(log, "ab") as handle:  # as if the kill had come in the middle of a line
        handle.write(b'{"step": 99, "lidar": 0.')

    calls: list[int] = []
    train_step = Trainer.train_step

    def counted(self, batch):
        calls.append(self.step)
        return train_step(self, batch)

    monkeypatch.setattr(Trainer, "train_step", counted)
    code, out, err = cli(capsys, str(spec), "--out", str(killed), "--threads", "1",
                         "--no-progress")
    assert code == 0, err
    assert json.loads(out)["step"] == steps
    assert calls == list(range(every, steps)), "it did not continue from the checkpoint's step"

    after = log.read_bytes()
    assert after.startswith(kept), "log lines written up to the checkpoint changed"
    records = log_records(log)
    assert [r["step"] for r in records] == list(range(1, steps + 1))
    # exact resume: the same frames, crops, augmentations and Verify phases as without the
    # kill, so the same losses at every step and the same final weights and optimiser
    reference_records = log_records(reference / "log.jsonl")
    for mine, theirs in zip(records, reference_records):
        assert mine["loss"] == theirs["loss"], f"step {mine['step']}: {mine} != {theirs}"
        assert mine.get("kept_left") == theirs.get("kept_left")
    resumed, uninterrupted = load_checkpoint(killed / "last.pt"), load_checkpoint(
        reference / "last.pt")
    assert resumed.step == uninterrupted.step == steps
    assert_same_tensors(resumed.weights, uninterrupted.weights, "resumed against uninterrupted")
    moments = {f"{i}.{k}": v for i, s in resumed.optimizer["state"].items()
               for k, v in s.items() if isinstance(v, torch.Tensor)}
    reference_moments = {f"{i}.{k}": v for i, s in uninterrupted.optimizer["state"].items()
                         for k, v in s.items() if isinstance(v, torch.Tensor)}
    assert_same_tensors(moments, reference_moments, "Adam state")


# -- 3. bad checkpoints ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def good_checkpoint(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("ckpt") / "good.pt"
    spec = model_spec(tiny_model())
    save_checkpoint(path, model=build_model(spec), spec=spec, step=3)
    return path


def damaged(kind: str, good: Path, folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "last.pt"
    data = good.read_bytes()
    if kind == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif kind == "random":
        path.write_bytes(torch.randint(0, 256, (4096,), generator=torch.Generator().manual_seed(1),
                                       dtype=torch.uint8).numpy().tobytes())
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "not-lsn":
        torch.save({"state_dict": {}}, path)
    elif kind == "bad-weights":
        payload = torch.load(good, weights_only=False)
        payload["weights"] = "weights"
        torch.save(payload, path)
    else:
        raise AssertionError(kind)
    return path


@pytest.mark.parametrize("kind, words", [
    ("truncated", "corrupt"), ("random", "corrupt"), ("empty", "corrupt"),
    ("not-lsn", "not an lsn checkpoint"), ("bad-weights", "damaged")])
def test_a_corrupt_checkpoint_is_a_clear_error_naming_the_file(kind, words, good_checkpoint,
                                                               tmp_path, frame):
    path = damaged(kind, good_checkpoint, tmp_path)
    with pytest.raises(CheckpointError, match=words) as info:
        load_checkpoint(path)
    assert str(path) in str(info.value)
    # resuming from it, or starting from it, says the same
    with pytest.raises(CheckpointError, match=words):
        trainer(frame, tmp_path)
    # init= takes any weights (lsn.pretrained.read_weights): an empty state dict is no lsn
    # checkpoint and no PSMNet-family one either
    init_words = "expected an lsn checkpoint or a state dict" if kind == "not-lsn" else words
    with pytest.raises(CheckpointError, match=init_words):
        Trainer(tiny_model(), frame, device="cpu", progress=False, init=path)


@pytest.fixture(scope="module")
def other_architecture(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("other") / "wide.pt"
    spec = model_spec(tiny_model(channels=12))
    save_checkpoint(path, model=build_model(spec), spec=spec, step=5)
    return path


def test_a_checkpoint_of_another_architecture_is_refused(other_architecture, tmp_path, frame):
    with pytest.raises(CheckpointError, match="does not fit this model") as info:
        Trainer(tiny_model(), frame, device="cpu", progress=False, init=other_architecture)
    message = str(info.value)
    assert str(other_architecture) in message and "of another shape" in message
    assert len(message) < 600, "the message should summarise, not list every tensor"
    (tmp_path / "last.pt").write_bytes(other_architecture.read_bytes())
    with pytest.raises(CheckpointError, match="another model spec") as info:
        trainer(frame, tmp_path)
    assert str(tmp_path / "last.pt") in str(info.value)


def test_lsn_train_with_a_bad_checkpoint_exits_2_with_one_line(good_checkpoint,
                                                               other_architecture, tmp_path,
                                                               capsys):
    spec = write_json(tmp_path / "run.json", tiny_run(steps=1))
    out = tmp_path / "run"
    last = damaged("truncated", good_checkpoint, out)
    code, _, err = cli(capsys, str(spec), "--out", str(out), "--no-progress")
    assert_one_line_error(code, err, str(last), "corrupt")
    assert not (out / "log.jsonl").exists()
    code, _, err = cli(capsys, str(spec), "--out", str(tmp_path / "fresh"), "--init",
                       str(other_architecture), "--no-progress")
    assert_one_line_error(code, err, str(other_architecture), "does not fit this model")
    code, _, err = cli(capsys, str(spec), "--out", str(tmp_path / "fresh"), "--init",
                       str(tmp_path / "nothing.pt"), "--no-progress")
    assert_one_line_error(code, err, "--init", "nothing.pt")


# -- 4. non-finite losses ----------------------------------------------------------------------
def poison(t: Trainer, bad_steps) -> None:
    """Make the loss NaN on the (1-based) steps in ``bad_steps``."""
    loss = t.loss

    def patched(*args, **kwargs):
        out = loss(*args, **kwargs)
        if kwargs["step"] + 1 in bad_steps:
            out = dataclasses.replace(out, total=out.total * float("nan"))
        return out

    t.loss = patched


def test_a_non_finite_loss_skips_the_step_with_a_warning(frame, tmp_path):
    t = trainer(frame, tmp_path, steps=3, max_bad_steps=2)
    poison(t, {2})
    t.fit(1)
    after_one = params(t)
    with pytest.warns(UserWarning, match=r"step 2: non-finite loss nan; step skipped \(1 in a row"):
        records = t.fit(2)
    assert records == [{**records[0], "skipped": True}] and "loss" not in records[0]
    assert_same_tensors(params(t), after_one, "weights after a skipped step")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        records = t.fit(3)  # a finite loss again: trains, and the count starts over
    assert math.isfinite(records[0]["loss"]) and t.bad_in_a_row == 0
    assert any(not torch.equal(a, after_one[k]) for k, a in params(t).items())
    logged = log_records(tmp_path / "log.jsonl")  # valid JSON: NaN terms are null
    assert [r["step"] for r in logged] == [1, 2, 3] and logged[1]["skipped"] is True


def test_max_bad_steps_in_a_row_stop_the_run(frame):
    t = trainer(frame, steps=10, max_bad_steps=3)
    poison(t, set(range(1, 11)))
    start = params(t)
    with pytest.warns(UserWarning, match="non-finite loss") as caught:
        with pytest.raises(TrainingDiverged, match="3 non-finite losses in a row at step 3"):
            t.fit()
    assert len([w for w in caught if "non-finite" in str(w.message)]) == 3
    assert t.step == 2  # the third bad step was not counted
    assert_same_tensors(params(t), start, "weights after only bad steps")


# -- 5. DistributedDataParallel ----------------------------------------------------------------
@pytest.mark.slow
def test_two_process_torchrun_on_cpu_keeps_parameters_equal(tmp_path):
    if not torch.distributed.is_available():
        pytest.skip("torch.distributed is not available in this torch build")
    out, results = tmp_path / "run", tmp_path / "results"
    results.mkdir()
    cmd = [PYTHON, "-m", "torch.distributed.run", "--nnodes", "1", "--nproc_per_node", "2",
           "--master_addr", "127.0.0.1", "--master_port", str(free_port()),
           str(Path(__file__).with_name("ddp_worker.py")), str(out), str(results)]
    try:
        done = subprocess.run(cmd, cwd=ROOT, env=subprocess_env(), capture_output=True,
                              text=True, timeout=180)
    except subprocess.TimeoutExpired as error:
        pytest.fail(f"torchrun did not finish in {error.timeout} s: {error.stderr}")
    assert done.returncode == 0, done.stderr[-4000:]
    ranks = [torch.load(results / f"rank{r}.pt", weights_only=False) for r in (0, 1)]
    assert [r["rank"] for r in ranks] == [0, 1] and all(r["world"] == 2 for r in ranks)
    assert all(r["ddp"] and r["backend"] == "gloo" for r in ranks)
    # at every step the ranks trained on different frames (the distributed sampler) ...
    seen = [r["seen"] for r in ranks]
    assert len(seen[0]) == len(seen[1]) == 3 and all(a != b for a, b in zip(*seen)), seen
    # a NaN loss on rank 1 alone made both skip step 2 (a lone rank would hang in backward)
    assert [r["skipped"] for r in ranks] == [[2], [2]]
    assert any("step 2: non-finite loss on another rank; step skipped" in w
               for w in ranks[0]["warnings"]), ranks[0]["warnings"]
    assert any("step 2: non-finite loss nan; step skipped" in w for w in ranks[1]["warnings"])
    # ... started equal, moved, and stayed equal: the gradients were averaged
    assert_same_tensors(ranks[0]["before"], ranks[1]["before"], "initial parameters")
    assert any(not torch.equal(v, ranks[0]["before"][k]) for k, v in ranks[0]["after"].items())
    assert_same_tensors(ranks[0]["after"], ranks[1]["after"], "parameters after 3 steps")
    # rank 0 alone wrote the log and the checkpoint
    logged = log_records(out / "log.jsonl")
    assert [r["step"] for r in logged] == [1, 2, 3] and logged[1]["skipped"] is True
    ckpt = load_checkpoint(out / "last.pt")
    assert ckpt.step == 3
    assert_same_tensors({k: ckpt.weights[k] for k in ranks[0]["after"]}, ranks[0]["after"],
                        "checkpoint against rank 0")


# -- 6. lsn train: bad input -------------------------------------------------------------------
def test_unknown_spec_name(tmp_path, capsys):
    code, _, err = cli(capsys, "pretrain-lit", "--out", str(tmp_path / "run"))
    assert_one_line_error(code, err, "spec:", "'pretrain-lit'", "pretrain-lite",
                          "did you mean 'pretrain-lite'")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("name", ["pretrain-lite", "pretrain-lite-supervised",
                                  "pretrain-lite-real", "pretrain-lite-kitti",
                                  "pretrain-lite-kitti-160"])
def test_the_shipped_run_specs_are_valid(name):
    from lsn.training.run_spec import run_spec, shipped_spec, shipped_specs

    assert name in shipped_specs()
    spec = run_spec(shipped_spec(name))
    wide = name == "pretrain-lite-kitti-160"
    assert spec.model.matching.max_disparity == (160 if wide else 96)
    if name.startswith("pretrain-lite-kitti"):  # the real-data recipe: real frames, guided proxies
        assert spec.data.dataset == "kitti_raw" and spec.data.proxy_matcher == "census-sgm"
        assert spec.data.flip and spec.data.colour > 0 and spec.model.loss.proxy is not None
        assert spec.model.loss.supervised is None
        assert spec.data.proxy == (160 if wide else 96)


def test_a_run_spec_changes_its_base_field_by_field(tmp_path):
    from lsn.training.run_spec import run_spec, shipped_spec

    base = run_spec(shipped_spec("pretrain-lite-kitti"))
    path = tmp_path / "child.json"
    path.write_text(json.dumps({"base": "pretrain-lite-kitti",
                                "model": {"matching": {"max_disparity": 128}},
                                "train": {"steps": 7}}))
    child = run_spec(path)
    assert child.model.matching.max_disparity == 128 and child.train.steps == 7
    # every field not named is the base's, nested ones included
    assert child.model.matching.channels == base.model.matching.channels
    assert child.model.image_encoder == base.model.image_encoder
    assert child.data == base.data and child.train.lr == base.train.lr
    # a base given as a file, relative to the spec that names it, with its own base
    (tmp_path / "grandchild.json").write_text(json.dumps({"base": "child.json",
                                                          "train": {"lr": 0.5}}))
    grandchild = run_spec(tmp_path / "grandchild.json")
    assert grandchild.train.lr == 0.5 and grandchild.train.steps == 7
    assert grandchild.model.matching.max_disparity == 128


@pytest.mark.parametrize("base, needles", [
    ("pretrain-lite-kity", ["run.base", "pretrain-lite-kitti", "'pretrain-lite-kity'"]),
    (3, ["run.base", "3"]),
    ("loop.json", ["run.base", "its own base"]),
])
def test_a_bad_base_is_named(tmp_path, base, needles):
    from lsn.training.run_spec import run_spec
    from lsn.config.spec import SpecError

    (tmp_path / "loop.json").write_text(json.dumps({"base": "loop.json"}))
    path = tmp_path / "child.json"
    path.write_text(json.dumps({"base": base}))
    with pytest.raises(SpecError) as error:
        run_spec(path)
    for needle in needles:
        assert needle in str(error.value)


@pytest.mark.parametrize("edit, needles", [
    (lambda s: s["train"].update(stepz=3), ["run.train.stepz", "unknown field"]),
    (lambda s: s["model"]["image_encoder"].update(chanels=8),
     ["run.model.image_encoder.chanels", "unknown field"]),
    (lambda s: s["data"].update(crops=[8, 8]), ["run.data.crops", "unknown field"]),
    (lambda s: s["data"]["args"].update(lenght=3),
     ["data.args", "'lenght'", "did you mean 'length'"]),
    (lambda s: s["train"].update(lr=-1), ["run.train.lr", "greater than 0"]),
    (lambda s: s["data"].update(dataset="kitti-raw"), ["kitti-raw", "kitti_raw"]),
])
def test_a_misspelt_run_spec_names_the_field(edit, needles, tmp_path, capsys):
    spec = tiny_run(steps=1)
    edit(spec)
    path = write_json(tmp_path / "run.json", spec)
    code, _, err = cli(capsys, str(path), "--out", str(tmp_path / "run"))
    assert_one_line_error(code, err, *needles)
    assert not (tmp_path / "run").exists()


def test_lr_option_overrides_the_spec_also_on_resume(tmp_path, capsys):
    path = write_json(tmp_path / "run.json", tiny_run(steps=1))
    run = tmp_path / "run"
    assert cli(capsys, str(path), "--out", str(run), "--lr", "0.25")[0] == 0
    assert load_checkpoint(run / "last.pt").optimizer["param_groups"][0]["lr"] == 0.25
    assert cli(capsys, str(path), "--out", str(run), "--steps", "2", "--lr", "0.125")[0] == 0
    ckpt = load_checkpoint(run / "last.pt")
    assert ckpt.step == 2 and ckpt.optimizer["param_groups"][0]["lr"] == 0.125
    code, _, err = cli(capsys, str(path), "--out", str(run), "--lr", "0")
    assert_one_line_error(code, err, "--lr", "> 0", "0")


def test_negative_steps(tmp_path, capsys):
    path = write_json(tmp_path / "run.json", tiny_run(steps=1))
    code, _, err = cli(capsys, str(path), "--out", str(tmp_path / "run"), "--steps", "-3")
    assert_one_line_error(code, err, "--steps", ">= 0", "-3")
    assert not (tmp_path / "run").exists()


def test_unreadable_run_spec(tmp_path, capsys):
    path = tmp_path / "run.json"
    path.write_text('{"model": ')
    code, _, err = cli(capsys, str(path), "--out", str(tmp_path / "run"))
    assert_one_line_error(code, err, str(path))


def test_a_diverged_run_exits_1_with_one_line(tmp_path, capsys, monkeypatch):
    def diverge(self, steps=None):
        raise TrainingDiverged("5 non-finite losses in a row at step 7: lower the learning rate")

    monkeypatch.setattr(Trainer, "fit", diverge)
    path = write_json(tmp_path / "run.json", tiny_run(steps=1))
    code, _, err = cli(capsys, str(path), "--out", str(tmp_path / "run"), "--no-progress")
    assert code == 1 and "\n" not in err, (code, err)
    assert err == "lsn train: error: 5 non-finite losses in a row at step 7: lower the learning rate"


def test_a_fresh_run_drops_the_log_of_an_attempt_that_left_no_checkpoint(tmp_path):
    (tmp_path / "log.jsonl").write_text(json.dumps({"step": 1, "loss": 9.0}) + "\n")
    Trainer(tiny_model(), [], out_dir=tmp_path, progress=False)
    assert (tmp_path / "log.jsonl").read_text() == ""
