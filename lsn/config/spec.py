"""Pydantic specs: the validated, JSON-serialisable description of every component.

Every component's spec derives from :class:`Spec` (``extra="forbid"``, so a misspelt
field fails at validation with its path) and carries a ``type`` tag, the component's
registered name. A field that holds a component of some registry is typed
``Component(REGISTRY)``: on validation it looks the ``type`` tag up in that registry
(built-ins and plugins alike) and validates the rest against that component's spec;
on serialisation it keeps every field of the concrete spec.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any, Union, get_args

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    SerializeAsAny,
    ValidationError,
    WrapValidator,
    create_model,
)
from pydantic_core import PydanticCustomError

from lsn.errors import LsnError
from lsn.config.registry import PluginError, Registry, UnknownComponentError, unknown_message


class Spec(BaseModel):
    """Base of all specs: unknown fields are errors, assignments are validated."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, protected_namespaces=())

    type: str


class Options(BaseModel):
    """Base of nested option groups that are not components (no ``type`` tag)."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, protected_namespaces=())


class SpecError(LsnError, ValueError):
    """A spec that does not validate; the message names every bad field by its path."""


def _resolver(registry: Registry):
    def resolve(value: Any, handler: Any, info: Any) -> Spec:
        if isinstance(value, Spec):
            if value.type not in registry:
                raise PydanticCustomError(
                    "unknown_component",
                    _braces(unknown_message(registry.kind, value.type, registry.names())),
                )
            return value
        if isinstance(value, str):
            value = {"type": value}
        if not isinstance(value, dict):
            raise PydanticCustomError(
                "spec_type",
                _braces(
                    f"expected a spec ({registry.kind}): a dict with a 'type' tag, a name "
                    f"or a spec object; got {type(value).__name__}"
                ),
            )
        name = value.get("type")
        if name is None:
            raise PydanticCustomError(
                "missing_type",
                _braces(f"a {registry.kind} spec needs a 'type' tag; registered: "
                        f"{', '.join(registry.names())}"),
            )
        try:
            entry = registry.get(name)
        except UnknownComponentError as error:
            raise PydanticCustomError(
                "unknown_component",
                _braces(error.args[0]),
                {"kind": registry.kind, "name": name, "registered": error.registered},
            ) from None
        except PluginError as error:
            raise PydanticCustomError("broken_plugin", _braces(str(error))) from None
        return entry.spec.model_validate(value)

    return resolve


def _braces(text: str) -> str:
    """Escape braces: PydanticCustomError treats its message as a template."""
    return text.replace("{", "{{").replace("}", "}}")


@lru_cache(maxsize=None)
def Component(registry: Registry) -> Any:  # noqa: N802 - reads as a type
    """The annotation of a field holding a spec of ``registry``'s components."""
    return Annotated[
        SerializeAsAny[Spec], WrapValidator(_resolver(registry)), _ComponentOf(registry)
    ]


class _ComponentOf:
    """Marker in a field's metadata: which registry its specs come from."""

    def __init__(self, registry: Registry):
        self.registry = registry

    def __hash__(self) -> int:
        return id(self.registry)


def default(registry: Registry, name: str, **fields: Any) -> Any:
    """A ``Field`` whose default is ``registry``'s component ``name`` with ``fields``.

    Resolved when a spec is created, so a default can name a component that is
    registered after the spec class is defined.
    """
    return Field(default_factory=lambda: resolve_spec(registry, {"type": name, **fields}))


def format_errors(error: ValidationError, root: str) -> str:
    """One line per error: ``root.path.to.field: message``."""
    lines = []
    for e in error.errors(include_url=False):
        loc = ".".join(str(p) for p in (root, *e["loc"]) if p != "")
        msg = e["msg"]
        if e["type"] == "unknown_component":
            ctx = e.get("ctx") or {}
            msg = unknown_message(ctx.get("kind", "component"), ctx.get("name"),
                                  ctx.get("registered", []), f"{loc}.type")
            lines.append(msg)
            continue
        if e["type"] == "extra_forbidden":
            msg = f"unknown field {e['loc'][-1]!r} (misspelt?)"
        lines.append(f"{loc}: {msg}")
    return "\n".join(lines)


def validate(cls: type[BaseModel], value: Any, root: str) -> Any:
    """``cls.model_validate(value)``, raising :class:`SpecError` with readable paths."""
    try:
        return cls.model_validate(value)
    except ValidationError as error:
        raise SpecError(f"invalid {root} spec:\n  " +
                        format_errors(error, root).replace("\n", "\n  ")) from None


def resolve_spec(registry: Registry, value: Any, root: str | None = None) -> Spec:
    """A spec of ``registry``'s components from a spec, a dict or a bare name."""
    holder = _holder(registry)
    root = root or registry.kind.split()[-1]
    try:
        return holder.model_validate({"spec": value}).spec
    except ValidationError as error:
        lines = format_errors(error, root).replace(f"{root}.spec", root)
        raise SpecError(f"invalid {registry.kind} spec:\n  " +
                        lines.replace("\n", "\n  ")) from None


@lru_cache(maxsize=None)
def _holder(registry: Registry) -> type[BaseModel]:
    return create_model(f"_{registry.group}", spec=(Component(registry), ...))


def read_json(path: str | Path) -> Any:
    """The JSON in ``path``, with a clear error for a missing or corrupt file."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise SpecError(f"spec file {str(path)!r} does not exist") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise SpecError(f"spec file {str(path)!r} is not valid JSON: {error}") from None


def json_schema(cls: type[BaseModel]) -> dict[str, Any]:
    """JSON schema of ``cls`` in which each component field lists the installed specs.

    Plugins imported at the time of the call are included, so the schema documents
    what this installation accepts.
    """
    return _schema_model(cls, frozenset()).model_json_schema()


@lru_cache(maxsize=None)
def _schema_model(cls: type[BaseModel], outer: frozenset) -> type[BaseModel]:
    """A copy of ``cls`` with concrete unions; ``outer`` are the specs that contain it,
    left out of its own unions so that a spec that may hold itself stays finite."""
    fields: dict[str, Any] = {}
    inner = outer | {cls}
    for name, info in cls.model_fields.items():
        annotation = info.annotation
        registry = _registry_of(info)
        if registry is not None:
            specs = [_schema_model(spec, inner) for spec in
                     (registry.get(n).spec for n in registry.names() if _importable(registry, n))
                     if spec not in inner]
            union = Annotated[Union[tuple(specs)], Field(discriminator="type")] \
                if len(specs) > 1 else specs[0]
            annotation = Union[union, None] if _accepts_none(info.annotation) else union
        if info.is_required():
            field = Field(..., description=info.description)
        elif info.default_factory is not None:
            field = Field(default_factory=info.default_factory, description=info.description)
        else:
            field = Field(info.default, description=info.description)
        fields[name] = (annotation, field)
    model = create_model(cls.__name__, __config__=ConfigDict(extra="forbid"), **fields)
    model.__doc__ = cls.__doc__
    return model


def _registry_of(info: Any) -> Registry | None:
    """The registry a component field draws from (also through ``| None``)."""
    candidates = list(info.metadata)
    for arg in get_args(info.annotation):
        candidates.extend(getattr(arg, "__metadata__", ()))
    marker = next((m for m in candidates if isinstance(m, _ComponentOf)), None)
    return marker.registry if marker else None


def _accepts_none(annotation: Any) -> bool:
    return type(None) in get_args(annotation)


def _importable(registry: Registry, name: str) -> bool:
    try:
        registry.get(name)
        return True
    except PluginError:
        return False
