"""tests/shared_data.py, the gate of the tests that need the shared data or an optional
package: skipped without it, failed under LSN_REQUIRE_DATA (as .ci/run sets it)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import shared_data
from shared_data import REQUIRE_ENV, require_module, require_shared_data

TESTS = Path(__file__).resolve().parent


@pytest.fixture
def data(tmp_path, monkeypatch):
    """A shared data folder with kitti_object/ only, as LSN_SHARED_DATA; the switch unset."""
    (tmp_path / "data" / "kitti_object").mkdir(parents=True)
    monkeypatch.setenv("LSN_SHARED_DATA", str(tmp_path / "data"))
    monkeypatch.delenv(REQUIRE_ENV, raising=False)
    return tmp_path / "data"


def test_present_data_is_returned(data):
    assert require_shared_data() == data
    assert require_shared_data("kitti_object") == data


@pytest.mark.parametrize("switch", [None, "", "0"])
def test_without_the_switch_missing_data_skips(data, monkeypatch, switch):
    if switch is not None:
        monkeypatch.setenv(REQUIRE_ENV, switch)
    with pytest.raises(pytest.skip.Exception, match="kitti2015/ not found in"):
        require_shared_data("kitti_object", "kitti2015")
    monkeypatch.setenv("LSN_SHARED_DATA", str(data / "missing"))
    with pytest.raises(pytest.skip.Exception, match="shared data not found: no folder .*missing"):
        require_shared_data()
    with pytest.raises(pytest.skip.Exception, match="'lsn_not_installed' not importable"):
        require_module("lsn_not_installed")


def test_under_the_switch_missing_data_fails(data, monkeypatch):
    monkeypatch.setenv(REQUIRE_ENV, "1")
    assert shared_data.required()
    assert require_shared_data("kitti_object") == data  # present: no failure
    with pytest.raises(pytest.fail.Exception, match=rf"kitti2015/ not found.*{REQUIRE_ENV} is set"):
        require_shared_data("kitti2015")
    monkeypatch.setenv("LSN_SHARED_DATA", str(data / "missing"))
    with pytest.raises(pytest.fail.Exception, match="shared data not found: no folder"):
        require_shared_data()
    with pytest.raises(pytest.fail.Exception, match=r"pip install -e '\.\[onnx\]'"):
        require_module("lsn_not_installed")
    assert require_module("json") is json


TEST_FILE = '''
import pytest
from shared_data import needs_shared_data, require_module, require_shared_data

@needs_shared_data("kitti_object")
def test_marked():
    pass

@pytest.fixture
def shared():
    return require_shared_data()

def test_fixture(shared):
    pass

def test_package():
    require_module("lsn_not_installed")

def test_plain():
    pass
'''


def test_a_pytest_run_under_the_switch_fails_the_tests_that_need_missing_data(tmp_path):
    """The whole path, in a pytest run of its own: the mark (checked at setup), a fixture
    and an optional package, with LSN_REQUIRE_DATA=1 and no data folder: each fails (an
    error at setup, a failure in the test), none skips, and the run exits 1."""
    (tmp_path / "test_gate.py").write_text(TEST_FILE)
    env = {**os.environ, REQUIRE_ENV: "1", "LSN_SHARED_DATA": str(tmp_path / "no_data"),
           "PYTHONPATH": os.pathsep.join(filter(None, [str(TESTS), os.environ.get("PYTHONPATH")]))}
    run = subprocess.run([sys.executable, "-m", "pytest", "-p", "shared_data", "-p",
                          "no:cacheprovider", "-q", "-rA", "test_gate.py"], cwd=tmp_path,
                         env=env, capture_output=True, text=True, timeout=120)
    out = run.stdout + run.stderr
    assert run.returncode == 1, out
    assert "1 failed, 1 passed, 2 errors" in out, out
    assert "skipped" not in out, out
    assert out.count(f"{REQUIRE_ENV} is set: a missing requirement fails") >= 3, out
    assert "ERROR test_gate.py::test_marked" in out and "ERROR test_gate.py::test_fixture" in out
    assert "FAILED test_gate.py::test_package" in out and "PASSED test_gate.py::test_plain" in out
