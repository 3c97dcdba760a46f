"""The ``lsn`` command: ``lsn demo | train | infer | eval | export | list | spec``.

Each subcommand lives in its own module under :mod:`lsn.commands`. A mistake in the input
(any :class:`lsn.errors.LsnError`) or a file-system error exits with code 2 and one line that
says what was wrong (``LSN_DEBUG=1`` shows the traceback instead); anything else is a bug of
lsn and shows its traceback. Ctrl-C (``KeyboardInterrupt``) ends a command with one line and
exit code 130, as a shell reports SIGINT (``lsn infer`` says how many frames it wrote).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from typing import Sequence

from lsn.commands import COMMANDS, UsageError
from lsn.errors import LsnError
from lsn.memory import keep_freed_memory

__all__ = ["UsageError", "main"]


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lsn",
        description="LidarStereoNet: dense disparity from a stereo pair and a noisy Lidar.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        module = importlib.import_module(f"lsn.commands.{name}")
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP,
                           epilog="example:\n  " + module.EXAMPLE.replace("\n", "\n  "),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(p)
        p.set_defaults(run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    keep_freed_memory()  # a command fuses, trains or evaluates frame after frame
    try:
        return args.run(args)
    except (LsnError, OSError) as error:
        if os.environ.get("LSN_DEBUG"):
            raise
        message = " ".join(str(error).split())
        print(f"lsn {args.command}: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if os.environ.get("LSN_DEBUG"):
            raise
        print(f"lsn {args.command}: stopped (Ctrl-C)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
