"""Named specs: one preset per row of the paper's tables.

A preset is a plain function, named after its row, that returns a fresh spec; the
decorator registers it under the function's name with ``_`` written as ``-``::

    @MODEL_PRESETS.register
    def lidarstereonet_stereo_only() -> ModelSpec:
        return ModelSpec(lidar_encoder="none")
"""

from __future__ import annotations

import inspect
from typing import Any, Callable

from lsn.config.registry import RegistryError, UnknownComponentError


class Presets:
    """Named spec factories of one kind (model, loss or filter)."""

    def __init__(self, kind: str):
        self.kind = kind
        self._factories: dict[str, Callable[[], Any]] = {}

    def register(self, factory: Callable[[], Any]) -> Callable[[], Any]:
        name = factory.__name__.replace("_", "-")
        if name in self._factories:
            raise RegistryError(
                f"{self.kind} preset {name!r} is defined twice: in {self.where(name)} "
                f"and in {_where(factory)}"
            )
        self._factories[name] = factory
        return factory

    def names(self) -> list[str]:
        return sorted(self._factories)

    def __contains__(self, name: object) -> bool:
        return name in self._factories

    def get(self, name: str) -> Any:
        """A fresh spec of the preset ``name``."""
        if name not in self._factories:
            raise UnknownComponentError(f"{self.kind} preset", name, self.names())
        return self._factories[name]()

    def describe(self, name: str) -> str:
        """The first line of the preset's docstring."""
        doc = inspect.getdoc(self._factories[name]) or ""
        return doc.splitlines()[0] if doc else ""

    def where(self, name: str) -> str:
        return _where(self._factories[name])


def _where(fn: Callable) -> str:
    return f"{inspect.getsourcefile(fn)}:{inspect.getsourcelines(fn)[1]}"


MODEL_PRESETS = Presets("model")
LOSS_PRESETS = Presets("loss")
FILTER_PRESETS = Presets("filter")
