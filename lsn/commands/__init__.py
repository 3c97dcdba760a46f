"""The subcommands of ``lsn``, one module each.

A command module defines ``NAME``, ``HELP`` (one line), ``EXAMPLE`` (shell lines shown by
``--help``), ``add_arguments(parser)`` and ``run(args) -> int``; :data:`COMMANDS` lists
them in the order ``lsn --help`` shows. Commands that compute take the runtime options of
:func:`add_runtime_options` and call :func:`apply_runtime_options` first.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import warnings
from typing import Iterator

from lsn.errors import InputWarning, LsnError

COMMANDS = ("demo", "train", "infer", "eval", "export", "list", "spec", "check_calibration",
            "view")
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

    from lsn.errors import InputError
    from lsn.pipeline.inference import default_device, usable_device

    if args.threads is not None:
        if args.threads < 1:
            raise UsageError(f"--threads: expected a positive number, got {args.threads}")
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
            os.cpu_count() or 1)
        if args.threads > cores:  # more threads than cores only fight over them
            print(f"lsn: warning: --threads {args.threads}: this machine gives {cores} cores; "
                  f"using {cores}", file=sys.stderr, flush=True)
        torch.set_num_threads(min(args.threads, cores))
    torch.manual_seed(0 if args.seed is None else args.seed)
    if args.device is None:
        return default_device()
    try:
        return usable_device(args.device, "--device")
    except InputError as error:
        raise UsageError(str(error)) from None


@contextlib.contextmanager
def said_warnings(command: str, where: str = "",
                  skip: tuple[type[Warning], ...] = ()) -> Iterator[None]:
    """Within it, each :class:`lsn.errors.InputWarning` (a likely mistake in the input) is
    said as lsn's other warnings are, once the block ends without an error: one line
    ``lsn COMMAND: warning: WHERE<message>`` on stderr (each text once), not Python's with
    its category and source line. Warnings of ``skip`` are left unsaid; any other is shown
    as Python shows it."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", InputWarning)
        yield
    said = set()
    for warning in caught:
        if issubclass(warning.category, skip):
            continue
        if issubclass(warning.category, InputWarning):
            line = " ".join(str(warning.message).split())
            if line not in said:
                said.add(line)
                print(f"lsn {command}: warning: {where}{line}", file=sys.stderr, flush=True)
        else:
            warnings.showwarning(warning.message, warning.category, warning.filename,
                                 warning.lineno)
