"""The same battery for every built-in loss: registered, buildable, spec defaults, docs."""

import doctest
import importlib
import inspect
import json

import pytest
import torch

import lsn
from lsn.losses import ImageLoss, LidarStereoNetLoss, ViewLoss
from lsn.config.registries import LOSSES

BUILT_IN = [n for n in LOSSES.names() if LOSSES.describe(n).startswith("built-in")
            and LOSSES.get(n).component.__module__.startswith("lsn.losses.")]
MODULES = ["lsn.warp", "lsn.losses.common", "lsn.losses.view", "lsn.losses.photometric",
           "lsn.losses.census", "lsn.losses.gradient", "lsn.losses.warping", "lsn.losses.lidar",
           "lsn.losses.smoothness", "lsn.losses.plane", "lsn.losses.proxy",
           "lsn.losses.lidarstereonet",
           "lsn.losses.presets"]


def test_the_papers_terms_are_registered():
    assert set(BUILT_IN) == {"lidarstereonet", "lidar", "warping", "photometric", "census",
                             "gradient", "smoothness", "plane", "supervised", "proxy"}


@pytest.mark.parametrize("name", BUILT_IN)
def test_builds_by_name_with_the_spec_defaults(name):
    entry = LOSSES.get(name)
    loss = lsn.build_loss(name)
    assert type(loss) is entry.component and isinstance(loss, torch.nn.Module)
    assert isinstance(loss, ViewLoss) or isinstance(loss, LidarStereoNetLoss)
    spec = entry.spec()
    assert spec.type == name and entry.spec.__doc__
    params = {p: v for p, v in inspect.signature(entry.component).parameters.items()
              if v.kind not in (v.VAR_POSITIONAL, v.VAR_KEYWORD)}
    assert set(params) == set(entry.spec.model_fields) - {"type"}
    for param, value in params.items():
        assert value.default == getattr(spec, param), f"{name}.{param}"
    assert lsn.build.loss_spec(json.loads(spec.model_dump_json())) == spec


@pytest.mark.parametrize("name", ["photometric", "census", "gradient", "warping"])
def test_image_terms_share_one_call(name):
    loss = lsn.build_loss(name)
    assert isinstance(loss, ImageLoss)
    image = torch.rand(1, 3, 8, 12)
    mask = torch.rand(1, 1, 8, 12) > 0.5
    value = loss(image, image.flip(-1), mask)
    assert value.dim() == 0 and bool(torch.isfinite(value))


@pytest.mark.parametrize("module", MODULES)
def test_docstring_examples(module):
    result = doctest.testmod(importlib.import_module(module), extraglobs={"torch": torch})
    assert result.failed == 0
