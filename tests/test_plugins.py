"""Entry-point plugins for real: a distribution's metadata on sys.path.

The example plugin of ``examples/plugin`` is put on a path beside a ``*.dist-info``
folder holding its ``entry_points.txt``, as ``pip install`` would leave it, together with
a second, broken plugin. lsn must find both, import the good one on demand, report the
broken one by name without breaking anything else, and ignore both when discovery is off.
"""

import shutil
import sys
from pathlib import Path

import pytest
import torch

import lsn
from lsn.cli import main
from lsn.config.registry import PluginError

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "plugin" / "lsn_tiny"


def make_site(root: Path) -> Path:
    site = root / "site"
    shutil.copytree(EXAMPLE, site / "lsn_tiny")
    (site / "lsn_broken.py").write_text("raise RuntimeError('this plugin is broken on purpose')\n")
    for dist, group_lines in {
        "lsn_tiny-0.1.0": "[lsn.encoders]\ntiny = lsn_tiny:TinyEncoder\n",
        "lsn_broken-0.2.0": "[lsn.encoders]\nbroken = lsn_broken:Encoder\n",
    }.items():
        info = site / f"{dist}.dist-info"
        info.mkdir()
        name, version = dist.split("-")
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
        (info / "entry_points.txt").write_text(group_lines)
    return site


@pytest.fixture
def site(tmp_path, monkeypatch):
    site = make_site(tmp_path)
    monkeypatch.syspath_prepend(str(site))
    lsn.ENCODERS.refresh()
    yield site
    sys.modules.pop("lsn_tiny", None)
    sys.modules.pop("lsn_broken", None)
    monkeypatch.undo()
    lsn.ENCODERS.refresh()


def test_plugins_are_listed_without_import(site):
    assert {"tiny", "broken"} <= set(lsn.ENCODERS.names())
    assert "lsn_tiny" not in sys.modules
    assert "not imported yet" in lsn.ENCODERS.describe("tiny")


def test_plugin_is_imported_on_demand_and_builds(site):
    encoder = lsn.ENCODERS.build({"type": "tiny", "channels": 8}, in_channels=3)
    assert "lsn_tiny" in sys.modules and encoder.out_channels == 8
    assert lsn.ENCODERS.get("tiny").plugin == "lsn_tiny 0.1.0"
    assert "plugin lsn_tiny 0.1.0" in lsn.ENCODERS.describe("tiny")


def test_broken_plugin_is_reported_by_name_and_others_keep_working(site):
    with pytest.raises(PluginError) as info:
        lsn.ENCODERS.get("broken")
    message = str(info.value)
    assert "plugin encoder 'broken' from lsn_broken 0.2.0" in message
    assert "broken on purpose" in message
    assert isinstance(info.value.__cause__, RuntimeError)
    # the others still work, and asking again gives the same report
    assert lsn.ENCODERS.build("tiny").out_channels == 16
    assert lsn.ENCODERS.build("psm") is not None
    with pytest.raises(PluginError):
        lsn.ENCODERS.get("broken")


def test_broken_plugin_in_a_spec_is_a_spec_error(site):
    with pytest.raises(lsn.SpecError, match="plugin encoder 'broken'"):
        lsn.model_spec({"image_encoder": {"type": "broken"}})


def test_discovery_can_be_turned_off(site, monkeypatch):
    monkeypatch.setenv("LSN_NO_PLUGINS", "1")
    lsn.ENCODERS.refresh()
    assert "tiny" not in lsn.ENCODERS.names()
    assert "psm" in lsn.ENCODERS.names()


def test_lsn_list_and_build_model_pick_the_plugin_up(site, capsys, monkeypatch):
    monkeypatch.delenv("LSN_NO_PLUGINS", raising=False)
    lsn.ENCODERS.refresh()
    assert main(["list"]) == 0
    listing = capsys.readouterr().out
    assert "tiny" in listing and "plugin lsn_tiny 0.1.0" in listing
    assert "broken" in listing and "psm" in listing
    assert "lsn_tiny" not in sys.modules  # listed, not imported

    spec = lsn.model_spec("lidarstereonet-lite")
    spec.image_encoder = {"type": "tiny", "channels": 8}
    model = lsn.build_model(spec).eval()
    with torch.no_grad():
        out = model(torch.rand(1, 3, 32, 64), torch.rand(1, 3, 32, 64))
    assert type(model.image_encoder).__module__ == "lsn_tiny"
    assert tuple(out.left.shape) == (1, 1, 32, 64)


def test_no_submodule_is_shadowed_by_a_name_of_its_package():
    """``import lsn.x.y as m`` gives the module y, for every module of lsn: no package binds a
    function or class under the name of one of its modules (as ``lsn.fuse`` once did), and
    ``lsn`` holds no name ``lsn``."""
    import importlib
    import pkgutil
    import types

    import lsn

    assert not hasattr(lsn, "lsn")
    for info in pkgutil.walk_packages(lsn.__path__, "lsn."):
        if info.name.startswith("lsn.__main__"):
            continue
        module = importlib.import_module(info.name)
        parent, _, child = info.name.rpartition(".")
        bound = getattr(importlib.import_module(parent), child)
        assert isinstance(bound, types.ModuleType) and bound is module, (
            f"lsn: {parent}.{child} is {bound!r}, not the module {info.name}")
