"""``RunSpec``: everything ``lsn train`` needs in one JSON file.

    {"model": "lidarstereonet-lite",
     "data": {"dataset": "synthetic", "args": {"length": 20000, "size": [256, 512]},
              "crop": [256, 512], "superpixels": 1000},
     "train": {"steps": 4000, "lr": 0.001}}

A spec may start from another one: ``"base"`` names a spec shipped in ``lsn/specs`` (or a JSON
file, relative to this one), and the other fields change it, dictionaries merged key by key::

    {"base": "pretrain-lite-kitti", "model": {"matching": {"max_disparity": 160}}}

``model`` is a preset name or a full model spec; ``data.dataset`` one of :data:`lsn.config.registries.DATASETS`,
whose keyword arguments go in ``data.args`` (dataset roots included); ``train`` the
:class:`~lsn.training.trainer.TrainOptions`. The training transforms are built from ``data``:
proxy labels and superpixels on the full frame (cached), then a random flip, a random crop,
then photometric augmentation.
"""

from __future__ import annotations

import collections.abc
import difflib
import inspect
import json
import types
import typing
from pathlib import Path
from typing import Annotated, Any

from pydantic import AfterValidator, Field, field_validator

from lsn.build import model_spec
import lsn.data  # noqa: F401  (registers the datasets)
from lsn.data.interleave import Interleave
from lsn.data.transforms import (ClassicalProxy, Compose, DropLidar, PhotometricAugment,
                                 RandomCrop, RandomFlip, Superpixels)
from lsn.errors import InputError
from lsn.config.modelspec import ModelSpec
from lsn.config.registries import CLASSICAL, DATASETS
from lsn.config.registry import unknown_message
from lsn.config.spec import Options, SpecError, read_json, validate
from lsn.training.trainer import TrainOptions




def _known_dataset(value: str) -> str:
    if value not in DATASETS:
        raise InputError(unknown_message("dataset", value, DATASETS.names()))
    return value


DatasetName = Annotated[str, AfterValidator(_known_dataset)]
"""The name of a registered dataset (:data:`lsn.config.registries.DATASETS`)."""


class PartSpec(Options):
    """One more dataset of a mix (``data.mix``)."""

    dataset: DatasetName = Field(description="one of " + ", ".join(DATASETS))
    args: dict[str, Any] = Field(default_factory=dict,
                                 description="keyword arguments of the dataset (roots included)")
    weight: int = Field(1, ge=1, description="its consecutive items per cycle of the mix")


class DataSpec(Options):
    """A dataset (or a mix of datasets) and its training transforms."""

    dataset: DatasetName = Field("synthetic", description="one of " + ", ".join(DATASETS))
    args: dict[str, Any] = Field(default_factory=dict,
                                 description="keyword arguments of the dataset (roots included)")
    weight: int = Field(1, ge=1, description="with mix: this dataset's consecutive items "
                        "per cycle")
    mix: list[PartSpec] = Field(default_factory=list, description="more datasets, interleaved "
                                "with this one (lsn.data.Interleave); the transforms apply to all")
    proxy: float | None = Field(None, gt=0, description="proxy labels of a classical matcher "
                                "up to this disparity (px) for the loss's proxy term "
                                "(lsn.data.transforms.ClassicalProxy); None: off")
    proxy_matcher: str | dict[str, Any] = Field(
        "sgbm", description="the proxies' matcher: a lsn.CLASSICAL name or spec dict "
        "('census-sgm': census SGM guided by each frame's Lidar)")
    crop: tuple[int, int] | None = Field((256, 512), description="random crop (H, W); None: off")
    superpixels: int | None = Field(
        1000, ge=1, description="SLIC segments per frame for the plane loss; None: off")
    cache_dir: str | None = Field(None, description="where superpixels (cache_dir/slic) and "
                                  "proxy labels (cache_dir/proxy) are cached on disk")
    augment: bool = Field(True, description="photometric augmentation, the same on both views")
    colour: float = Field(0.0, ge=0, lt=1, description="with augment: colour jitter, a gain "
                          "per channel in 1 +- colour, the same on both views")
    flip: bool = Field(False, description="mirror half of the pairs with their views swapped "
                       "(lsn.data.transforms.RandomFlip)")
    lidar: bool = Field(True, description="False: the samples' Lidar is dropped "
                        "(lsn.data.transforms.DropLidar): the network trains on stereo alone")

    @field_validator("proxy_matcher")
    @classmethod
    def _known_matcher(cls, value: str | dict[str, Any]) -> str | dict[str, Any]:
        CLASSICAL.build(value)  # an unknown name or a bad field: an error with its path now
        return value

    def _cache(self, kind: str) -> str | None:
        return None if self.cache_dir is None else str(Path(self.cache_dir) / kind)

    def build(self, train: bool = True):
        """The dataset, with the training transforms when ``train``."""
        steps = [] if self.lidar else [DropLidar()]
        if train and self.proxy is not None:
            steps.append(ClassicalProxy(self.proxy, self.proxy_matcher,
                                        cache_dir=self._cache("proxy")))
        if train and self.superpixels is not None:
            steps.append(Superpixels(n_segments=self.superpixels, cache_dir=self._cache("slic")))
        if train and self.flip:
            steps.append(RandomFlip())
        if train and self.crop is not None:
            steps.append(RandomCrop(tuple(self.crop)))
        if train and self.augment:
            steps.append(PhotometricAugment(colour=self.colour))
        transform = Compose(steps) if steps else None
        if not self.mix:
            return make_dataset(self.dataset, self.args, transform)
        parts = [make_dataset(self.dataset, self.args)] + [
            make_dataset(part.dataset, part.args) for part in self.mix]
        return Interleave(parts, weights=[self.weight] + [part.weight for part in self.mix],
                          transform=transform)


_COLLECTIONS = (list, tuple, set, frozenset, collections.abc.Collection,
                collections.abc.Sequence, collections.abc.Iterable)
"""The origins of the annotations that ask for several values."""


def _wanted_list(hint: Any) -> tuple[int | None, str] | None:
    """``(length, what)`` for an annotation that asks for a list (``Sequence[X]``,
    ``Iterable[X]``, ``tuple[X, ...]``: length None; ``tuple[int, int]``: 2) and takes no
    single value (``Sequence[...] | PathLike`` takes a path: None), ``what`` saying what it
    wants; else None."""
    members = (typing.get_args(hint) if typing.get_origin(hint) in (typing.Union,
                                                                    types.UnionType)
               else (hint,))
    members = [m for m in members if m is not type(None)]
    if not members or any((typing.get_origin(m) or m) not in _COLLECTIONS for m in members):
        return None
    items = typing.get_args(members[0])
    names = [getattr(t, "__name__", str(t)) for t in items if t is not Ellipsis]
    if typing.get_origin(members[0]) is tuple and items and items[-1] is not Ellipsis:
        return len(items), f"a list of {len(items)} ({', '.join(names)})"
    return None, "a list" + (f" of {names[0]}" if len(names) == 1 else "")


def _fitted_args(name: str, cls, args: dict[str, Any], label: str) -> dict[str, Any]:
    """``args`` of dataset ``name`` (``cls``) fitted to the annotations of its parameters:
    a single value where a list is wanted (``--arg ids=46``, ``"ids": "000046"``) becomes a
    one-item list, as a string would otherwise be read character by character; where a list
    of a fixed length is wanted (``cameras: tuple[int, int]``) a single value or a list of
    another length is an error (SpecError naming ``label`` and the argument)."""
    try:
        hints = typing.get_type_hints(cls.__init__ if inspect.isclass(cls) else cls)
    except (NameError, TypeError):  # a plugin's annotations that do not resolve: as given
        return args
    defaults = {key: p.default for key, p in inspect.signature(cls).parameters.items()}
    fitted = dict(args)
    for key, value in args.items():
        wanted = None if value is None else _wanted_list(hints.get(key))
        if wanted is None:
            continue
        length, what = wanted
        single = isinstance(value, (str, bytes, int, float))
        if single and length is None:
            fitted[key] = [value]
        elif single or (length is not None and isinstance(value, (list, tuple))
                        and len(value) != length):
            default = defaults.get(key)
            example = (f" (its default: {json.dumps(list(default))})"
                       if isinstance(default, (list, tuple)) else "")
            raise SpecError(f"{label} {key!r}: expected {what} for dataset {name!r}{example}, "
                            f"got {value!r}")
    return fitted


def make_dataset(name: str, args: dict[str, Any], transform=None, *, label: str = "data.args"):
    """The dataset ``name`` of :data:`lsn.config.registries.DATASETS` made with ``**args`` and
    ``transform``, with errors that name ``label`` (where the arguments come from) and the
    argument; a single value where the dataset wants a list is one (:func:`_fitted_args`)."""
    if name not in DATASETS:
        raise SpecError(unknown_message("dataset", name, DATASETS.names()))
    cls = DATASETS.get(name).component
    signature = inspect.signature(cls)
    try:
        signature.bind(**args, transform=transform)
    except TypeError as error:
        params = [p for p in signature.parameters if p != "transform"]
        hints = [f"{arg!r}: did you mean {near[0]!r}?" for arg in args if arg not in params
                 for near in [difflib.get_close_matches(arg, params, n=1, cutoff=0.6)] if near]
        hint = f" ({'; '.join(hints)})" if hints else ""
        raise SpecError(f"{label}: {error} for dataset {name!r}{hint}; it takes: "
                        f"{', '.join(params)}") from None
    return cls(**_fitted_args(name, cls, args, label), transform=transform)


class RunSpec(Options):
    """A training run: model, data, optimisation."""

    model: ModelSpec = Field(default_factory=lambda: model_spec("lidarstereonet-lite"))
    data: DataSpec = Field(default_factory=DataSpec)
    train: TrainOptions = Field(default_factory=TrainOptions)

    @field_validator("model", mode="before")
    @classmethod
    def _preset(cls, value: Any) -> Any:
        return model_spec(value) if isinstance(value, str) else value


SPECS = Path(__file__).resolve().parent.parent / "specs"
"""Where the shipped run specs live (``lsn train NAME``)."""


def shipped_specs() -> list[str]:
    """Names of the run specs shipped in ``lsn/specs``."""
    return sorted(p.stem for p in SPECS.glob("*.json"))


def shipped_spec(name: str) -> Path | None:
    """The run spec ``name`` shipped in ``lsn/specs``, or None."""
    return SPECS / f"{name}.json" if name in shipped_specs() else None


def merged(base: dict[str, Any], changes: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``changes``: dictionaries merged key by key, anything else replaced."""
    out = dict(base)
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            value = merged(out[key], value)
        out[key] = value
    return out


def _resolve_base(value: Any, folder: Path | None, chain: tuple[str, ...] = ()) -> Any:
    """``value`` with its ``"base"`` spec (and the base's own base) merged under it."""
    if not isinstance(value, dict) or "base" not in value:
        return value
    name = value["base"]
    if not isinstance(name, str):
        raise SpecError(f"run.base: expected the name of a shipped spec or a JSON file, got "
                        f"{name!r}")
    path = shipped_spec(name)
    if path is None:
        path = Path(name) if folder is None else folder / name
        if not path.is_file():
            raise SpecError(f"run.base: expected the name of a shipped spec "
                            f"({', '.join(shipped_specs())}) or a JSON file, got {name!r}")
    if str(path.resolve()) in chain:
        raise SpecError(f"run.base: {name!r} is its own base (through {' -> '.join(chain)})")
    base = _resolve_base(read_json(path), path.parent, chain + (str(path.resolve()),))
    if not isinstance(base, dict):
        raise SpecError(f"run.base: {name!r} is not a JSON object")
    return merged(base, {k: v for k, v in value.items() if k != "base"})


def run_spec(value: Any) -> RunSpec:
    """A :class:`RunSpec` from a JSON file path, a dict or a spec; a ``"base"`` field names
    the spec it starts from (see the module's docstring)."""
    if isinstance(value, RunSpec):
        return value
    folder = None
    if isinstance(value, str) or hasattr(value, "__fspath__"):
        folder = Path(value).parent
        value = read_json(value)
    return validate(RunSpec, _resolve_base(value, folder), "run")
