"""Self-supervised training: the feedback loop and the paper's losses, no ground truth.

The paper's settings are the defaults (Section 5): Adam, a constant learning rate of
1e-3, batch size 1, random 256x512 crops (the crops are the dataset's transform).

    trainer = Trainer("lidarstereonet-lite", dataset, out_dir="runs/a",
                      options=TrainOptions(steps=2000))
    trainer.fit()

Every ``checkpoint_every`` steps the trainer writes ``out_dir/last.pt`` atomically (the
model spec, weights, optimiser, step); a new Trainer on the same ``out_dir`` resumes from
it exactly, data order included.

Random numbers (:mod:`lsn.random_state`): the trainer leaves the caller's generators
(Python's, NumPy's, torch's CPU and CUDA ones) as they were, and every draw of a run is a
function of ``seed`` and of where it happens, so there is no generator state to save:

- the initial weights are built under torch's default generator forked and seeded from
  (seed) alone, the same on every rank;
- the data order is the DistributedSampler's, drawn by a generator of its own from
  (seed, epoch);
- each item is prepared with a ``torch.Generator`` of its own, seeded from (seed, rank,
  epoch, item), which the transforms that draw random numbers (crops, augmentation) take
  (:func:`lsn.random_state.item_generator`): the same batches whether they are prepared in
  the training process or by ``workers`` DataLoader processes, different on each rank;
- the DataLoader's generator, seeded from (seed, rank, epoch), seeds the global generators
  inside its worker processes (for datasets that draw from them), never the caller's;
- a training step runs with torch's default generators (CPU, and the training GPU's)
  forked and seeded from (seed, rank, step): a module that draws from them (dropout) does
  so reproducibly, on resume too.

Each step appends one JSON line to ``out_dir/log.jsonl``: the loss terms, the Lidar points
kept and removed per view, and the throughput. A non-finite loss skips the step with a
warning; ``max_bad_steps`` in a row stop the run.

Under ``torchrun`` the same Trainer trains with DistributedDataParallel (gloo on CPU,
nccl on GPU) and a DistributedSampler; rank 0 writes checkpoints and logs.
"""

from __future__ import annotations

import json
import math
import os
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Mapping

import torch
from pydantic import Field
from torch import Tensor, nn
from torch.utils.data import DataLoader, Dataset, DistributedSampler, default_collate

from lsn.build import build_filter, build_loss, build_model, model_spec
from lsn.checkpoint import (
    CheckpointError,
    load_checkpoint,
    save_checkpoint,
)
from lsn.files import atomic_write_bytes
from lsn.pretrained import load_weights, read_weights
from lsn.filters.loop import FeedbackLoop, FeedbackStep
from lsn.progress import progress
from lsn.random_state import derive_seeds, item_generator, seeded
from lsn.config.spec import Options


class TrainOptions(Options):
    """Optimisation settings; the defaults are the paper's."""

    steps: int = Field(1000, ge=0, description="total optimisation steps")
    lr: float = Field(1e-3, gt=0, description="Adam learning rate (constant)")
    batch_size: int = Field(1, ge=1)
    seed: int = 0
    checkpoint_every: int = Field(100, ge=1, description="steps between checkpoints")
    workers: int = Field(0, ge=0, description="DataLoader worker processes preparing the next "
                         "batches (rendering, Lidar simulation, superpixels, crops) while the "
                         "network trains; 0: in the training process")
    max_bad_steps: int = Field(5, ge=1, description="non-finite losses in a row that stop a run")
    grad_clip: float | None = Field(None, gt=0, description="clip the gradient norm (None: off)")


_INIT, _ITEMS, _LOADER, _STEPS = range(4)
"""The streams of random numbers of a run (the first word of their
:func:`~lsn.random_state.derive_seeds` keys)."""


class TrainingDiverged(RuntimeError):
    """Too many non-finite losses in a row."""


def _to(batch: dict[str, Any], device: torch.device) -> dict[str, Any]:
    return {k: v.to(device, non_blocking=True) if isinstance(v, Tensor) else v
            for k, v in batch.items()}


def distributed_env() -> tuple[int, int]:
    """(rank, world size) from torchrun's environment; (0, 1) outside it."""
    return int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1))


@dataclass
class StepResult:
    """One optimisation step: the loss (None when skipped) and its logged figures."""

    loss: float | None
    record: dict[str, Any]


class Trainer:
    """Trains a model spec on a dataset of sample dicts (see ``lsn.data``).

    Args:
        spec: a model preset name, spec file, dict or ``ModelSpec``.
        dataset: a map-style dataset yielding sample dicts (``left``, ``right``,
            ``lidar_left``, ``lidar_right``, optional ``segments_left/right``).
        out_dir: where checkpoints and the log go; None keeps nothing (adaptation).
        options: :class:`TrainOptions`.
        device: torch device; default CUDA when available (the local rank's under
            torchrun), else CPU.
        init: weights to start from: a checkpoint path (e.g. the shipped one) or a state
            dict; the optimiser starts afresh.
        progress: show a progress bar.
    """

    def __init__(self, spec: Any, dataset: Dataset, out_dir: str | Path | None = None,
                 options: TrainOptions | None = None, device: str | torch.device | None = None,
                 init: str | Path | Mapping[str, Tensor] | None = None, progress: bool = True):
        self.options = options or TrainOptions()
        self.rank, self.world = distributed_env()
        self.device = _resolve_device(device, self.world)
        if self.world > 1 and not torch.distributed.is_initialized():
            if self.device.type == "cuda":
                torch.cuda.set_device(self.device)
            torch.distributed.init_process_group(
                "nccl" if self.device.type == "cuda" else "gloo")
        self.spec = model_spec(spec)
        self.dataset = dataset
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.show_progress = progress and self.rank == 0

        with seeded(self._seed(_INIT)):  # built on the CPU, the caller's generators untouched
            self.net = build_model(self.spec)
        self.net = self.net.to(self.device)
        if init is not None:
            if isinstance(init, Mapping):
                load_weights(self.net, init, "init")
            else:
                report = load_weights(self.net, read_weights(init))
                if not report.complete:  # a PSMNet-family file: say what it did not provide
                    warnings.warn(f"init {str(init)!r}: a partial fit: {report}", stacklevel=2)
        self.model: nn.Module = self.net
        if self.world > 1:
            ids = [self.device.index] if self.device.type == "cuda" else None
            self.model = nn.parallel.DistributedDataParallel(self.net, device_ids=ids)
        self.loss = build_loss(self.spec.loss).to(self.device)
        self.loop = FeedbackLoop(self.model, build_filter(self.spec.filter),
                                 mode=self.spec.feedback.mode,
                                 start_step=self.spec.feedback.start_step)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=self.options.lr)
        self.step = 0
        self.bad_in_a_row = 0
        self.sampler = DistributedSampler(dataset, num_replicas=self.world, rank=self.rank,
                                          shuffle=True, seed=self.options.seed, drop_last=False)
        if self.checkpoint_path is not None and self.checkpoint_path.is_file():
            self._resume()
        else:
            self._truncate_log(0)  # a run started afresh: no lines of an earlier attempt

    # -- files --------------------------------------------------------------------
    @property
    def checkpoint_path(self) -> Path | None:
        return self.out_dir / "last.pt" if self.out_dir is not None else None

    @property
    def log_path(self) -> Path | None:
        return self.out_dir / "log.jsonl" if self.out_dir is not None else None

    def _resume(self) -> None:
        ckpt = load_checkpoint(self.checkpoint_path, map_location=self.device)
        if ckpt.spec != self.spec:
            raise CheckpointError(
                f"checkpoint {str(self.checkpoint_path)!r} was trained with another model spec; "
                "use a new out_dir, or the spec stored in the checkpoint")
        load_weights(self.net, ckpt.weights, f"checkpoint {str(self.checkpoint_path)!r}")
        if ckpt.optimizer is not None:
            try:
                self.optimizer.load_state_dict(ckpt.optimizer)
            except (ValueError, KeyError, RuntimeError) as error:
                raise CheckpointError(f"checkpoint {str(self.checkpoint_path)!r}: its optimiser "
                                      f"state does not fit the model ({error})") from None
            for group in self.optimizer.param_groups:  # the options' rate, not the saved one
                group["lr"] = self.options.lr
        self.step = ckpt.step
        self._truncate_log(self.step)

    def _truncate_log(self, step: int) -> None:
        """Drop log lines of steps after the checkpoint (they will be run again), and a line
        torn by a crash mid-write; the lines up to the checkpoint stay byte for byte."""
        if self.rank != 0 or self.log_path is None or not self.log_path.is_file():
            return
        kept = []
        for line in self.log_path.read_text().splitlines(keepends=True):
            try:
                record = json.loads(line)
            except ValueError:
                continue  # empty, or torn by a kill in the middle of a write
            if isinstance(record, dict) and record.get("step", 0) <= step:
                kept.append(line if line.endswith("\n") else line + "\n")
        atomic_write_bytes(self.log_path, "".join(kept).encode())

    def save(self) -> None:
        if self.rank == 0 and self.checkpoint_path is not None:
            save_checkpoint(self.checkpoint_path, model=self.net, spec=self.spec, step=self.step,
                            optimizer=self.optimizer)

    def _log(self, record: dict[str, Any]) -> None:
        if self.rank == 0 and self.log_path is not None:
            self.log_path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.log_path, "a") as handle:
                handle.write(json.dumps(record) + "\n")

    def _seed(self, *key: int) -> int:
        """The seed of the stream ``key`` of this run (see the module docstring)."""
        return derive_seeds(self.options.seed, key)[0]

    # -- data ---------------------------------------------------------------------
    @property
    def steps_per_epoch(self) -> int:
        return max(1, math.ceil(len(self.sampler) / self.options.batch_size))

    def batches(self) -> Iterator[dict[str, Any]]:
        """Batches from the current step on: the order and every item's random draws
        (crops, augmentation) depend only on (seed, rank, step), whatever ``workers``;
        no global generator is drawn from."""
        bs = self.options.batch_size
        epoch, offset = divmod(self.step, self.steps_per_epoch)
        while True:
            self.sampler.set_epoch(epoch)
            indices = list(self.sampler)
            seeds = derive_seeds(self.options.seed, (_ITEMS, self.rank, epoch), len(indices))
            start = offset * bs
            # the loader draws its workers' base seed (which seeds their global generators,
            # in the workers only) from this generator, not from torch's default one
            workers = torch.Generator().manual_seed(self._seed(_LOADER, self.rank, epoch))
            loader = DataLoader(_Seeded(self.dataset, indices[start:], seeds[start:]),
                                batch_size=bs, shuffle=False, num_workers=self.options.workers,
                                collate_fn=default_collate, generator=workers)
            for batch in loader:
                yield _to(batch, self.device)
            epoch, offset = epoch + 1, 0

    # -- optimisation -------------------------------------------------------------
    def train_step(self, batch: dict[str, Any]) -> StepResult:
        """Verify, Update, loss, backward and an optimiser step on one batch; on a non-finite
        loss, none of it (weights, optimiser and batch-norm statistics stay as they were).

        Whatever draws from torch's default generators meanwhile (dropout) draws from
        them forked and seeded from (seed, rank, step): the caller's states are left as
        they were."""
        with seeded(self._seed(_STEPS, self.rank, self.step), self.device):
            return self._step(batch)

    def _step(self, batch: dict[str, Any]) -> StepResult:
        self.model.train()
        start = time.perf_counter()
        # the Update pass moves the batch-norm statistics; a skipped step must not keep them
        # (a NaN there would poison every later prediction)
        buffers = [(b, b.detach().clone()) for b in self.net.buffers()]
        fb: FeedbackStep = self.loop(batch["left"], batch["right"], batch.get("lidar_left"),
                                     batch.get("lidar_right"), step=self.step)
        out = fb.output
        result = self.loss(
            batch["left"], batch["right"], out.left_stages, out.right_stages,
            lidar_left=fb.target_left, lidar_right=fb.target_right,
            mask_left=fb.mask_left, mask_right=fb.mask_right,
            segments_left=batch.get("segments_left"), segments_right=batch.get("segments_right"),
            step=self.step, truth_left=batch.get("gt_left"), truth_right=batch.get("gt_right"),
            proxy_left=batch.get("proxy_left"), proxy_right=batch.get("proxy_right"),
            proxy_confidence_left=batch.get("proxy_confidence_left"),
            proxy_confidence_right=batch.get("proxy_confidence_right"),
        )
        record: dict[str, Any] = {"step": self.step + 1}
        record.update({k: _json_float(v) for k, v in result.terms.items()})
        total = float(result.total.detach())
        if fb.filtered is not None:
            for view in fb.filtered.kept:
                record[f"kept_{view}"] = fb.filtered.kept[view]
                record[f"removed_{view}"] = fb.filtered.removed[view]
        self.optimizer.zero_grad(set_to_none=True)
        finite = math.isfinite(total)
        if self.world > 1:  # skip on every rank or on none: a lone backward would wait forever
            bad = torch.tensor([0.0 if finite else 1.0], device=self.device)
            torch.distributed.all_reduce(bad)
            finite = bool(bad.item() == 0)
        if not finite:
            with torch.no_grad():
                for buffer, value in buffers:
                    buffer.copy_(value)
            self.bad_in_a_row += 1
            what = f"non-finite loss {total}" if not math.isfinite(total) else \
                "non-finite loss on another rank"
            warnings.warn(f"step {self.step + 1}: {what}; step skipped "
                          f"({self.bad_in_a_row} in a row)", stacklevel=2)
            if self.bad_in_a_row >= self.options.max_bad_steps:
                raise TrainingDiverged(
                    f"{self.bad_in_a_row} non-finite losses in a row at step {self.step + 1}: "
                    "lower the learning rate, check the inputs, or resume from the last checkpoint")
            record["skipped"] = True
            return StepResult(None, record)
        self.bad_in_a_row = 0
        result.total.backward()
        if self.options.grad_clip is not None:
            nn.utils.clip_grad_norm_(self.net.parameters(), self.options.grad_clip)
        self.optimizer.step()
        seconds = time.perf_counter() - start
        record.update(loss=total, s_per_step=round(seconds, 4),
                      samples_per_s=round(self.options.batch_size * self.world / seconds, 3))
        return StepResult(total, record)

    def fit(self, steps: int | None = None) -> list[dict[str, Any]]:
        """Train up to ``steps`` (default ``options.steps``) in all; returns the records."""
        total = self.options.steps if steps is None else steps
        records: list[dict[str, Any]] = []
        if self.step >= total:
            return records
        bar = progress(range(self.step, total), total=total, desc="train",
                       enabled=self.show_progress, initial=self.step)
        batches = self.batches()
        for _ in bar:
            result = self.train_step(next(batches))
            self.step += 1
            records.append(result.record)
            self._log(result.record)
            if result.loss is not None:
                bar.set(loss=result.loss)
            if self.step % self.options.checkpoint_every == 0 or self.step == total:
                self.save()
        return records


class _Seeded(Dataset):
    """``dataset[indices[k]]`` prepared with a ``torch.Generator`` of its own seeded with
    ``seeds[k]``, for the transforms that draw random numbers
    (:func:`lsn.random_state.item_generator`; a transform with a generator of its own
    keeps drawing from that one)."""

    def __init__(self, dataset: Dataset, indices: list[int], seeds: list[int]):
        self.dataset, self.indices, self.seeds = dataset, indices, seeds

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, k: int) -> Any:
        with item_generator(self.seeds[k]):
            return self.dataset[self.indices[k]]


def _json_float(value: Any) -> float | None:
    """A float for the JSON log; None (null) for NaN and inf, which JSON has not."""
    value = float(value.detach()) if isinstance(value, Tensor) else float(value)
    return value if math.isfinite(value) else None


def _resolve_device(device: str | torch.device | None, world: int) -> torch.device:
    """``device``, by default CUDA when available, else CPU; under torchrun a CUDA device
    without an index is the local rank's (one GPU per process)."""
    device = torch.device(device) if device is not None else torch.device(
        "cuda" if torch.cuda.is_available() else "cpu")
    if device.type == "cuda" and device.index is None and world > 1:
        device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", 0)))
    return device
