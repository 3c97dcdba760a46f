"""``lsn train``: self-supervised training from a run spec (model, data, optimisation)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lsn.commands import UsageError, add_runtime_options, apply_runtime_options

NAME = "train"
HELP = "train a model self-supervised (feedback loop + the paper's losses) from a run spec"
EXAMPLE = """lsn train pretrain-lite --out runs/lite --export lsn/weights/lidarstereonet-lite.safetensors
                                                    # how the shipped weights were made
lsn train my_run.json --out runs/a --steps 5000     # resumes from runs/a/last.pt if present
torchrun --nproc_per_node 4 -m lsn train my_run.json --out runs/ddp   # DistributedDataParallel
lsn spec lidarstereonet-lite   # a model spec to put in a run spec's "model" field"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("spec", help="a run spec: a JSON file {model, data, train} (see "
                        "lsn/training/run_spec.py), or the name of one shipped in lsn/specs "
                        "(pretrain-lite)")
    parser.add_argument("--out", required=True,
                        help="run folder: last.pt (checkpoint), log.jsonl, run.json; an "
                        "existing last.pt is resumed")
    parser.add_argument("--steps", type=int, default=None,
                        help="total steps, overriding the spec's train.steps")
    parser.add_argument("--lr", type=float, default=None,
                        help="Adam learning rate, overriding the spec's train.lr (also on a "
                        "resumed run), e.g. a low-rate last phase: --init runs/a/last.pt --lr 1e-4")
    parser.add_argument("--init", default=None,
                        help="weights to start from (the optimiser starts afresh): a "
                        "safetensors file, an lsn checkpoint, or a PSMNet-family state dict")
    parser.add_argument("--export", default=None,
                        help="after training, also write the weights alone as safetensors "
                        "(with the model spec in the JSON beside them), e.g. "
                        "lsn/weights/lidarstereonet-lite.safetensors; with --steps at or "
                        "below the run's step, exports its last checkpoint without training")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_runtime_options(parser)


def run(args: argparse.Namespace) -> int:
    import difflib
    import sys

    import torch

    from lsn.pretrained import save_weights
    from lsn.files import atomic_write_bytes
    from lsn.training.run_spec import run_spec, shipped_spec, shipped_specs
    from lsn.training.trainer import Trainer, TrainingDiverged

    if args.steps is not None and args.steps < 0:
        raise UsageError(f"--steps: expected a number of steps >= 0, got {args.steps}")
    if args.lr is not None and not args.lr > 0:
        raise UsageError(f"--lr: expected a learning rate > 0, got {args.lr}")
    device = apply_runtime_options(args)
    if args.device is None:
        device = None  # the Trainer's choice: under torchrun, the local rank's GPU
    source = Path(args.spec)
    if not source.is_file():
        shipped = shipped_spec(args.spec)
        if shipped is None:
            names = shipped_specs()
            near = difflib.get_close_matches(args.spec, names, n=1, cutoff=0.5)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise UsageError(f"spec: expected a run spec JSON file or the name of a shipped "
                             f"one ({', '.join(names)}), got {args.spec!r}{hint}")
        source = shipped
    spec = run_spec(source)
    if args.steps is not None:
        spec.train.steps = args.steps
    if args.seed is not None:
        spec.train.seed = args.seed
    if args.lr is not None:
        spec.train.lr = args.lr
    if args.export is not None and Path(args.export).suffix != ".safetensors":
        raise UsageError(f"--export: expected a file name ending in .safetensors, got "
                         f"{args.export!r}")
    if args.init is not None and not Path(args.init).is_file():
        raise UsageError(f"--init: no checkpoint at {args.init!r}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out: expected a run folder, got the file {str(out)!r}")
    trainer = Trainer(spec.model, spec.data.build(train=True), out_dir=out,
                      options=spec.train, device=device, init=args.init,
                      progress=not args.no_progress)
    if trainer.rank == 0:  # after the Trainer, so a run that cannot resume keeps its run.json
        atomic_write_bytes(out / "run.json", spec.model_dump_json(indent=2).encode())
    try:
        records = trainer.fit()
    except TrainingDiverged as error:
        print(f"lsn train: error: {' '.join(str(error).split())}", file=sys.stderr)
        return 1
    finally:
        if trainer.world > 1 and torch.distributed.is_initialized():
            torch.distributed.destroy_process_group()
    done = [r for r in records if "loss" in r]
    summary = {"step": trainer.step, "checkpoint": str(trainer.checkpoint_path)}
    if args.export is not None and trainer.rank == 0:
        save_weights(args.export, trainer.net, trainer.spec,
                     notes=f"lsn train {args.spec}, step {trainer.step}; run spec: "
                     f"{spec.model_dump_json()}")
        summary["exported"] = args.export
    if done:
        summary["last_loss"] = done[-1]["loss"]
    if trainer.rank == 0:
        print(json.dumps(summary))
    return 0
