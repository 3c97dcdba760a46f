"""The subcommands of ``lsn``, one module each.

A command module defines ``NAME``, ``HELP`` (one line), ``EXAMPLE`` (shell lines shown by
``--help``), ``add_arguments(parser)`` and ``run(args) -> int``; :data:`COMMANDS` lists
them in the order ``lsn --help`` shows. Commands that compute take the runtime options of
:func:`add_runtime_options` and call :func:`apply_runtime_options` first.
"""

from __future__ import annotations

import argparse

from lsn.errors import LsnError

COMMANDS = ("demo", "train", "infer", "eval", "export", "list", "spec", "check_calibration")
"""Module names under ``lsn.commands``."""


class UsageError(LsnError):
    """A user mistake: reported on one line, exit code 2."""


def add_runtime_options(parser: argparse.ArgumentParser) -> None:
    """``--device``, ``--threads`` and ``--seed``."""
    group = parser.add_argument_group("runtime")
    group.add_argument("--device", default=None,
                       help="torch device, e.g. cpu, cuda, cuda:1 (default: cuda when "
                       "available, else cpu)")
    group.add_argument("--threads", type=int, default=None,
                       help="CPU threads for torch (default: torch's choice)")
    group.add_argument("--seed", type=int, default=None,
                       help="random seed (default: 0; for lsn train, the run spec's train.seed)")


def apply_runtime_options(args: argparse.Namespace):
    """Set threads and seeds; return the ``torch.device`` to use."""
    import torch

    if args.threads is not None:
        if args.threads < 1:
            raise UsageError(f"--threads: expected a positive number, got {args.threads}")
        torch.set_num_threads(args.threads)
    torch.manual_seed(0 if args.seed is None else args.seed)
    if args.device is None:
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(args.device)
    except RuntimeError as error:
        raise UsageError(f"--device: {error}") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise UsageError(f"--device: {args.device!r} asked for, but no CUDA device is available")
    return device
