"""The one gate of the tests that need what a clone may lack: the shared sample data and the
optional packages (the ``onnx`` extra).

Without it a test that needs it skips, saying what is missing. With ``LSN_REQUIRE_DATA=1``
(``.ci/run`` sets it: CI has the data and installs the extra) the same test fails with that
message instead, so a moved data folder or a dropped package fails CI rather than skipping.

- ``@needs_shared_data("kitti_object", ...)`` (or ``pytestmark = needs_shared_data(...)``)
  marks a test; the check runs at setup (:func:`pytest_runtest_setup`, imported by
  ``tests/conftest.py``), before the test's fixtures.
- :func:`require_shared_data` does the same from a fixture or a test body and returns the
  folder.
- :func:`require_module` is ``pytest.importorskip`` under the same switch, for optional
  packages only: a required dependency (pyproject's ``dependencies``) is imported plainly.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from types import ModuleType

import pytest

from lsn.data.sample import SAMPLE_DATA_ENV, sample_data_dir

#: Environment variable: set (to anything but "" or "0"), a missing requirement fails.
REQUIRE_ENV = "LSN_REQUIRE_DATA"
MARK = "shared_data"

#: The shared data folder of this run (None without one), for paths at module level; a test
#: that reads under it must be marked with :func:`needs_shared_data`.
DATA = sample_data_dir()


def required() -> bool:
    """Whether ``LSN_REQUIRE_DATA`` asks for a failure instead of a skip."""
    return os.environ.get(REQUIRE_ENV, "").strip() not in ("", "0")


def _missing(message: str) -> None:
    """Skip the running test, or fail it under ``LSN_REQUIRE_DATA``."""
    if required():
        pytest.fail(f"{message} ({REQUIRE_ENV} is set: a missing requirement fails instead "
                    "of skipping)", pytrace=False)
    pytest.skip(message)


def require_shared_data(*folders: str) -> Path:
    """The shared data folder (``$LSN_SHARED_DATA`` or ``<repo>/../shared/data``), after
    checking that every one of ``folders`` is in it; else skip (fail under
    ``LSN_REQUIRE_DATA``)."""
    root = sample_data_dir()
    missing = list(folders) if root is None else [f for f in folders if not (root / f).is_dir()]
    if root is None:
        where = os.environ.get(SAMPLE_DATA_ENV) or "<repo>/../shared/data"
        _missing(f"shared data not found: no folder {where} (set {SAMPLE_DATA_ENV} or place the "
                 "data at <repo>/../shared/data; see README.md, Licence and data)")
    if missing:
        _missing(f"shared data: {', '.join(f + '/' for f in missing)} not found in {root}")
    return root


def needs_shared_data(*folders: str) -> pytest.MarkDecorator:
    """The mark of a test that reads the shared data with every one of ``folders`` in it:
    skipped without it, failed under ``LSN_REQUIRE_DATA``."""
    return getattr(pytest.mark, MARK)(*folders)


def require_module(name: str, extra: str = "onnx") -> ModuleType:
    """Import the optional package ``name`` (of pyproject's ``extra``); without it skip the
    test (fail it under ``LSN_REQUIRE_DATA``)."""
    try:
        return importlib.import_module(name)
    except ImportError as error:
        _missing(f"optional package {name!r} not importable ({error}): pip install -e "
                 f"'.[{extra}]'")
        raise  # not reached: _missing raises


# -- the pytest hooks (tests/conftest.py imports them) -----------------------------------------
def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", f"{MARK}(*folders): the test reads the shared sample "
                            f"data (skipped without it; failed under {REQUIRE_ENV}=1)")


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    for mark in item.iter_markers(MARK):
        require_shared_data(*mark.args)
