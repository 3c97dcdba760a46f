"""Committed runs: an ablation row trained as ``lsn train`` trains, once a seed, into a folder
a later session (or the example regenerating the table) reuses.

A :class:`RunRow` names a shipped run spec (``lsn/specs/<spec>.json``: the table's one shared
recipe with the row's factor) and the folder prefix of its runs; seed ``s`` of the row trains
into ``<runs>/<folder>-seed<s>/`` exactly as::

    lsn train <spec> --init <start> --seed <s> --out <runs>/<folder>-seed<s> \\
        --export <runs>/<folder>-seed<s>/weights.safetensors

(``pretraining/ablations/tables.sh TABLE`` runs those commands in the background; :func:`train_run`
is the same in-process, for what is missing.) A run folder holds ``last.pt`` (resumable),
``log.jsonl`` (a record a step: the loss and its terms), ``run.json`` (the run spec) and
``weights.safetensors`` (what the table judges).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import torch

from lsn.errors import InputError


@dataclass(frozen=True)
class RunRow:
    """A row of an ablation table trained as committed runs.

    Attributes:
        name: the row's label, as the paper prints it.
        spec: the shipped run spec of the row (a name of ``lsn/specs``, or a JSON file).
        folder: the prefix of its run folders (``<folder>-seed<s>``).
        paper: the paper's figures for the row, by metric name (None: not a row of the paper).
        runs: the folder of this row's runs where it is not the table's (a row two tables
            share: Table 6's late fusion is Table 5's all-four-losses run); None: the table's.
        start: this row's own start where it is not the table's (Table 6's rows: the start
            fitted to their architecture); None: the table's.
    """

    name: str
    spec: str
    folder: str
    paper: dict[str, float] | None = None
    runs: str | Path | None = None
    start: str | Path | None = None


def run_folder(runs: str | Path, row: RunRow, seed: int) -> Path:
    """Where seed ``seed`` of ``row`` trains: ``<runs>/<row.folder>-seed<seed>`` (``runs``:
    the table's runs, unless the row has its own, :attr:`RunRow.runs`)."""
    return Path(row.runs if row.runs is not None else runs) / f"{row.folder}-seed{int(seed)}"


def row_run_spec(row: RunRow, *, steps: int | None = None, seed: int = 0) -> Any:
    """The :class:`~lsn.training.run_spec.RunSpec` of ``row``, with ``seed`` (and ``steps``
    where given), as ``lsn train`` reads it."""
    from lsn.training.run_spec import run_spec, shipped_spec, shipped_specs

    source = Path(row.spec) if Path(row.spec).is_file() else shipped_spec(row.spec)
    if source is None:
        raise InputError(f"row {row.name!r}: spec: expected a run spec JSON file or one of "
                         f"{', '.join(shipped_specs())}, got {row.spec!r}")
    spec = run_spec(source)
    spec.train.seed = int(seed)
    if steps is not None:
        spec.train.steps = int(steps)
    return spec


def steps_done(folder: str | Path) -> int:
    """The last step the run in ``folder`` logged (0: none)."""
    log = Path(folder) / "log.jsonl"
    if not log.is_file():
        return 0
    steps = [json.loads(line).get("step", 0) for line in log.read_text().splitlines()
             if line.startswith("{")]
    return max(steps, default=0)


def train_run(row: RunRow, seed: int, runs: str | Path, start: str | Path | None, *,
              steps: int | None = None, progress: bool = False) -> Path:
    """Train (or resume) seed ``seed`` of ``row`` from ``start`` (None: the model's
    initialisation) into its run folder and export its weights (what ``lsn train`` does with
    the module's options); returns the weights' path. A finished run only exports again."""
    from lsn.files import atomic_write_bytes
    from lsn.pretrained import save_weights
    from lsn.training.trainer import Trainer

    spec = row_run_spec(row, steps=steps, seed=seed)
    folder = run_folder(runs, row, seed)
    trainer = Trainer(spec.model, spec.data.build(train=True), out_dir=folder,
                      options=spec.train, init=None if start is None else str(start),
                      progress=progress)
    atomic_write_bytes(folder / "run.json", spec.model_dump_json(indent=2).encode())
    trainer.fit()
    weights = folder / "weights.safetensors"
    origin = "" if start is None else f" --init {start}"
    save_weights(weights, trainer.net, trainer.spec,
                 notes=f"lsn train {row.spec}{origin} --seed {seed}, step {trainer.step}; "
                 f"run spec: {spec.model_dump_json()}")
    return weights


def trained_runs(rows: Sequence[RunRow], seeds: Sequence[int], runs: str | Path,
                 start: str | Path | None, *, train: bool = True, steps: int | None = None,
                 progress: bool = False) -> dict[str, dict[int, torch.nn.Module]]:
    """Every row's network of every seed, in eval mode: the committed weights where a run has
    finished its spec's steps (or ``steps``), else, with ``train``, trained (resumed) from
    ``start`` (None: the initialisation; a row's own :attr:`RunRow.start` first) first.

    Raises:
        InputError: a run is unfinished and ``train`` is False, or ``start`` is missing.
    """
    from lsn.factory import create_model

    nets: dict[str, dict[int, torch.nn.Module]] = {}
    for row in rows:
        for seed in seeds:
            folder = run_folder(runs, row, seed)
            weights = folder / "weights.safetensors"
            want = row_run_spec(row, steps=steps, seed=seed).train.steps
            done = steps_done(folder)
            origin = row.start if row.start is not None else start
            if not (weights.is_file() and done >= want):
                if not train or (origin is not None and not Path(origin).is_file()):
                    why = "training is off" if not train else f"its start {origin} is missing"
                    raise InputError(f"runs: row {row.name!r} seed {seed} is unfinished in "
                                     f"{folder} ({done} of {want} steps) and {why}")
                weights = train_run(row, seed, runs, origin, steps=steps, progress=progress)
            nets.setdefault(row.name, {})[int(seed)] = create_model(None, pretrained=weights)
    return nets


def learning_curves(rows: Sequence[RunRow], seeds: Sequence[int], runs: str | Path, *,
                    key: str = "loss", window: int = 100) -> dict[str, list[float]]:
    """Each row's training curve of ``key`` (a term of ``log.jsonl``: ``"loss"``, ``"lidar"``,
    ``"warping"``...): its mean over consecutive windows of ``window`` steps, then over the
    seeds (NaN where no seed logged the window). Steps without the term, and for
    ``"lidar"`` the frames without Lidar points (a zero term), are left out of their
    window's mean."""
    curves: dict[str, list[float]] = {}
    for row in rows:
        per_seed = []
        for seed in seeds:
            log = run_folder(runs, row, seed) / "log.jsonl"
            records = [json.loads(line) for line in log.read_text().splitlines()
                       if line.startswith("{")] if log.is_file() else []
            sums: dict[int, list[float]] = {}
            for record in records:
                value = record.get(key)
                if key == "lidar" and value == 0:
                    continue  # no Lidar point in the frame (a Middlebury pair)
                if isinstance(value, (int, float)) and math.isfinite(value):
                    sums.setdefault((record["step"] - 1) // window, []).append(float(value))
            per_seed.append({w: sum(v) / len(v) for w, v in sums.items()})
        windows = max((max(s, default=-1) for s in per_seed), default=-1) + 1
        curves[row.name] = []
        for w in range(windows):
            values = [s[w] for s in per_seed if w in s]
            curves[row.name].append(sum(values) / len(values) if values else math.nan)
    return curves
