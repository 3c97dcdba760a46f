"""The ``lsn`` command: one smoke test of the installed console script, then ``lsn list``,
``lsn spec`` and argparse's exits through :func:`lsn.cli.main`, in-process."""

import json
import os
import shutil
import subprocess
import sys

import pytest

import lsn
from lsn.data.noise import NOISE_PRESETS
from lsn.cli import main


def test_console_script_lists_builtins():
    """The one test that runs the installed ``lsn`` executable (the entry point of
    pyproject's ``[project.scripts]``); every other test calls :func:`lsn.cli.main`."""
    exe = shutil.which("lsn", path=os.path.dirname(sys.executable)) or shutil.which("lsn")
    if exe is None:
        pytest.skip("the lsn console script is not installed beside this Python")
    result = subprocess.run([exe, "list"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    for name in ("psm", "sparse_conv", "hourglass", "feedback", "robust_only", "lidarstereonet"):
        assert name in result.stdout
    assert "built-in" in result.stdout


def test_spec_prints_a_valid_preset(capsys):
    assert main(["spec", "lidarstereonet"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert lsn.model_spec(printed) == lsn.model_spec("lidarstereonet")


def test_spec_of_a_loss_preset(capsys):
    name = lsn.LOSS_PRESETS.names()[0]
    assert main(["spec", name]) == 0
    assert json.loads(capsys.readouterr().out)["type"]


def test_schema(capsys):
    assert main(["spec", "--schema"]) == 0
    assert json.loads(capsys.readouterr().out)["title"] == "ModelSpec"


def test_unknown_preset_exits_2_with_one_line(capsys):
    assert main(["spec", "lidarstereonet-lit"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    assert err.startswith("lsn spec: error: unknown model preset 'lidarstereonet-lit'")


def test_help_has_examples(capsys):
    with pytest.raises(SystemExit) as info:  # argparse prints the help and exits 0
        main(["spec", "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert "example:" in out and "lsn spec lidarstereonet-lite" in out


def test_a_bad_command_line_exits_2_with_the_usage(capsys):
    with pytest.raises(SystemExit) as info:  # argparse's own errors: usage, exit code 2
        main(["no-such-command"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: lsn") and "invalid choice: 'no-such-command'" in err


def test_list_names_every_registered_component(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for registry in lsn.config.registries.ALL.values():
        for name in registry.names():
            assert f"  {name} " in out, name
    for presets in (lsn.MODEL_PRESETS, lsn.LOSS_PRESETS, lsn.FILTER_PRESETS, NOISE_PRESETS):
        for name in presets.names():
            assert f"  {name} " in out, name
    assert "datasets (entry-point group lsn.datasets):\n  eth3d " in out
    assert "Lidar noise presets:\n  clean " in out and "losss" not in out
    lines = out.splitlines()  # every header is followed by at least one entry
    for header, following in zip(lines, lines[1:] + [""]):
        if header.endswith(":"):
            assert following.startswith("  "), header


def test_only_lsns_own_errors_are_one_line_reports(capsys, monkeypatch):
    """An LsnError (bad input) exits 2 with one line; any other exception is a bug of lsn
    and propagates with its traceback."""
    import lsn.commands.list as listing

    def bad_input(args):
        raise lsn.InputError("left: expected an image\nof shape (H, W, 3)")

    monkeypatch.setattr(listing, "run", bad_input)
    assert main(["list"]) == 2
    assert capsys.readouterr().err == ("lsn list: error: left: expected an image of shape "
                                       "(H, W, 3)\n")

    def bug(args):
        raise ValueError("a bug of lsn, not the user's")

    monkeypatch.setattr(listing, "run", bug)
    with pytest.raises(ValueError, match="a bug of lsn"):
        main(["list"])
