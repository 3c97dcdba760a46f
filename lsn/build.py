"""``build_model``, ``build_loss``, ``build_filter``: specs in, components out.

Each accepts a preset name, a registered component name (loss and filter), the path of
a JSON spec file, a dict, or a spec object.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from lsn.config.modelspec import ModelSpec
from lsn.config.presets import FILTER_PRESETS, LOSS_PRESETS, MODEL_PRESETS, Presets
from lsn.config.registries import FILTERS, LOSSES
from lsn.config.registry import Registry, unknown_message
from lsn.config.spec import Spec, SpecError, read_json, resolve_spec, validate


def _raw(value: Any, presets: Presets, registry: Registry | None) -> Any:
    """A preset name, file path or component name turned into a spec or a dict."""
    if isinstance(value, Path) or (isinstance(value, str) and (
            value.endswith(".json") or os.sep in value or os.path.isfile(value))):
        return read_json(value)
    if isinstance(value, str):
        if value in presets:
            return presets.get(value)
        if registry is not None and value in registry:
            return {"type": value}
        names = presets.names() + ([n for n in registry.names() if n not in presets]
                                   if registry is not None else [])
        raise SpecError(unknown_message(f"{presets.kind} preset", value, names))
    return value


def model_spec(value: Any = "lidarstereonet") -> ModelSpec:
    """A validated :class:`ModelSpec` from a preset name, a JSON path, a dict or a spec."""
    value = _raw(value, MODEL_PRESETS, None)
    return value if isinstance(value, ModelSpec) else validate(ModelSpec, value, "model")


def loss_spec(value: Any) -> Spec:
    """A validated loss spec from a preset or loss name, a JSON path, a dict or a spec."""
    return resolve_spec(LOSSES, _raw(value, LOSS_PRESETS, LOSSES), "loss")


def filter_spec(value: Any) -> Spec:
    """A validated filter spec from a preset or filter name, a JSON path, a dict or a spec."""
    return resolve_spec(FILTERS, _raw(value, FILTER_PRESETS, FILTERS), "filter")


def build_model(value: Any = "lidarstereonet"):
    """The network that ``value`` describes (see :func:`model_spec`), with random weights."""
    from lsn.model import LidarStereoNet

    return LidarStereoNet.from_spec(model_spec(value))


def build_loss(value: Any = "lidarstereonet"):
    """The loss module that ``value`` describes (see :func:`loss_spec`)."""
    return LOSSES.build(loss_spec(value))


def build_filter(value: Any = "feedback"):
    """The Lidar filter that ``value`` describes (see :func:`filter_spec`)."""
    return FILTERS.build(filter_spec(value))
