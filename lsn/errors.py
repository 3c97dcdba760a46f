"""lsn's own error types: what lsn raises for a mistake in its input.

Each is also the built-in type a caller would expect (a :class:`InputError` is a
``ValueError``), so ``except ValueError`` keeps working; the ``lsn`` command catches
:class:`LsnError` alone, so a bug in lsn itself still shows its traceback.
"""

from __future__ import annotations


def size_text(height: int, width: int) -> str:
    """A size as lsn writes it everywhere (messages, progress lines): ``"375 x 1242 (H x W)"``."""
    return f"{height} x {width} (H x W)"


class LsnError(Exception):
    """Base of every error lsn raises for bad input (arguments, files, specs, checkpoints)."""


class InputError(LsnError, ValueError):
    """An argument with the wrong value or shape (the message names it, what was expected
    and what came)."""


class InputTypeError(LsnError, TypeError):
    """An argument of the wrong type."""


class InputKeyError(LsnError, KeyError):
    """A sample or mapping without a key it must have."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class InputIndexError(LsnError, IndexError):
    """An index out of range (a dataset's item, a batch element)."""


class InputWarning(UserWarning):
    """An input lsn goes on with that is probably a mistake (a swapped pair, a Lidar map in
    the wrong unit): the message says what was seen and what it probably is."""


class ConfidenceWithheld(UserWarning):
    """:func:`lsn.fuse` gives no confidence for this call: its calibration was not measured
    (or does not hold) in the call's setting (:mod:`lsn.pipeline.confidence_domain`)."""


def warn_input(message: str, category: type[Warning] = InputWarning) -> None:
    """``warnings.warn`` pointing at the first caller outside lsn (the user's line that
    called :func:`lsn.fuse`, however deep in lsn the check is), as Python 3.12's
    ``skip_file_prefixes`` would."""
    import os
    import sys
    import warnings

    package = os.path.dirname(os.path.abspath(__file__)) + os.sep
    level, frame = 2, sys._getframe(1)
    while frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(package):
        frame, level = frame.f_back, level + 1
    warnings.warn(message, category, stacklevel=level)
