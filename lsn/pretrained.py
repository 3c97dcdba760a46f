"""Weights: one resolver for every source, and the safetensors format lsn ships.

    net = lsn.create_model("lidarstereonet-lite", pretrained=True)         # shipped weights
    net = lsn.create_model(None, pretrained="runs/a/last.pt")               # a training run
    net = lsn.create_model("lidarstereonet", pretrained="psmnet.tar")       # PSMNet-family

:func:`read_weights` reads any of them and never runs code from a file:

- ``*.safetensors`` (the shipped format, as timm and the Hugging Face ecosystem ship):
  the tensors, and beside them ``*.json`` with the model spec and what trained them;
- an lsn training checkpoint (:mod:`lsn.checkpoint`, ``torch.load(weights_only=True)``);
- a PSMNet-family state dict (PSMNet, the released LidarStereoNet code): a bare state dict
  or ``{"state_dict": ...}``, with ``module.`` prefixes and their module names, also read
  with ``weights_only=True``. Their names are mapped to lsn's and whatever fits is loaded
  (:class:`LoadReport` says what); lsn's own formats must fit exactly.

:func:`load_weights` puts a state dict into a model and raises
:class:`~lsn.checkpoint.CheckpointError` naming what does not fit.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from torch import Tensor, nn

from lsn._version import __version__
from lsn.checkpoint import CheckpointError, is_checkpoint, parse_checkpoint, safe_load
from lsn.errors import InputError
from lsn.files import atomic_write_bytes

WEIGHTS_FORMAT = "lsn-weights-1"
"""The format tag of the JSON beside a safetensors file."""

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
"""Where the shipped weights live (package data)."""

SHIPPED = {"lidarstereonet-lite": WEIGHTS_DIR / "lidarstereonet-lite.safetensors"}
"""Model preset -> its shipped weights (``docs/weights.md`` says what trained them)."""

NETWORK_FIELDS = ("image_encoder", "lidar_encoder", "fusion", "matching")
"""The fields of a :class:`~lsn.ModelSpec` that define the network's weights; weights fit a
model when these agree (loss, filter and feedback may differ, and so may
``matching.max_disparity``: no weight depends on the range)."""


@dataclass
class Weights:
    """What :func:`read_weights` returns.

    Attributes:
        state_dict: parameter name -> tensor (lsn's names, or the foreign file's own).
        spec: the model spec stored with them (None for a PSMNet-family file).
        source: where they came from, for messages.
        foreign: a PSMNet-family state dict (names to map, a partial fit allowed).
        notes: what trained them (the JSON's ``notes``), or "".
    """

    state_dict: dict[str, Tensor]
    spec: Any
    source: str
    foreign: bool = False
    notes: str = ""


@dataclass
class LoadReport:
    """What :func:`load_weights` did.

    Attributes:
        loaded: model keys that received a value.
        missing: model keys the weights did not provide (they keep their values).
        unexpected: keys of the weights (after renaming) the model does not have.
        mismatched: ``(key, model shape, weights' shape)`` for keys in both with different
            shapes (not loaded).
    """

    loaded: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    unexpected: list[str] = field(default_factory=list)
    mismatched: list[tuple[str, tuple[int, ...], tuple[int, ...]]] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        """Every model key loaded, nothing left over."""
        return not (self.missing or self.unexpected or self.mismatched)

    def __str__(self) -> str:
        lines = [f"loaded {len(self.loaded)} tensors"]
        if self.missing:
            lines.append("missing (kept as initialised): " + ", ".join(self.missing))
        if self.unexpected:
            lines.append("unexpected (ignored): " + ", ".join(self.unexpected))
        for key, want, got in self.mismatched:
            lines.append(f"shape mismatch (ignored): {key}: model {want}, weights {got}")
        return "\n".join(lines)


# -- reading ----------------------------------------------------------------------------
def shipped_weights(spec: Any) -> Path:
    """The shipped weights whose network is ``spec``'s (:data:`NETWORK_FIELDS`).

    Raises:
        CheckpointError: no shipped weights fit (naming the presets that have some), or
            the file is not in this installation.
    """
    from lsn.build import model_spec

    for preset, path in SHIPPED.items():
        if not architecture_difference(spec, model_spec(preset)):
            if not path.is_file():
                raise CheckpointError(f"pretrained=True: the shipped weights {str(path)!r} are "
                                      f"not in this installation; train them with `lsn train "
                                      f"pretrain-lite` or pass a file")
            return path
    raise CheckpointError("pretrained=True: no shipped weights for this network; weights are "
                          f"shipped for {', '.join(SHIPPED)} (lsn.list_models(pretrained=True))"
                          "; pass pretrained=<file> for weights of your own")


def read_weights(path: str | Path) -> Weights:
    """The weights in ``path``: safetensors, an lsn checkpoint or a PSMNet-family file
    (see the module).

    Raises:
        CheckpointError: missing, damaged or unsafe file, or a safetensors file without
            its JSON.
    """
    path = Path(path)
    if path.suffix == ".safetensors":
        return _read_safetensors(path)
    payload = safe_load(path)
    if is_checkpoint(payload):
        ckpt = parse_checkpoint(payload, path)
        return Weights(ckpt.weights, ckpt.spec, f"checkpoint {str(path)!r}")
    if isinstance(payload, Mapping) and isinstance(payload.get("state_dict"), Mapping):
        payload = payload["state_dict"]
    if not isinstance(payload, Mapping) or not payload or not all(
            isinstance(k, str) and isinstance(v, Tensor) for k, v in payload.items()):
        raise CheckpointError(f"{str(path)!r}: expected an lsn checkpoint or a state dict of "
                              f"tensors, got {_describe(payload)}")
    return Weights(dict(payload), None, f"weights {str(path)!r}", foreign=True)


def _describe(payload: Any) -> str:
    if isinstance(payload, Mapping):
        kinds = sorted({type(v).__name__ for v in payload.values()})
        return f"a dict of {len(payload)} entries ({', '.join(kinds[:3]) or 'empty'})"
    return type(payload).__name__


def read_tensors(path: Path, beside: str) -> tuple[dict[str, Tensor], Path]:
    """The tensors of the safetensors file ``path`` and the path of the JSON beside it,
    which must exist (``beside`` names what it holds in the error: "the model spec").

    Raises:
        CheckpointError: ``path`` or its JSON is missing, or ``path`` is damaged.
    """
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    meta_path = path.with_suffix(".json")
    if not path.is_file():
        raise CheckpointError(f"weights {str(path)!r} do not exist")
    try:
        state_dict = load_file(path)
    except (SafetensorError, OSError, ValueError) as error:
        raise CheckpointError(f"weights {str(path)!r} are damaged or not safetensors "
                              f"({' '.join(str(error).split())[:200]})") from None
    if not meta_path.is_file():
        raise CheckpointError(f"weights {str(path)!r}: {beside} beside them "
                              f"({meta_path.name}) is missing")
    return state_dict, meta_path


def _read_safetensors(path: Path) -> Weights:
    from lsn.build import model_spec

    state_dict, meta_path = read_tensors(path, "the model spec")
    try:
        meta = json.loads(meta_path.read_text())
        if meta.get("format") != WEIGHTS_FORMAT:
            raise InputError(f"no '{WEIGHTS_FORMAT}' format tag")
        spec = model_spec(meta["spec"])
    except Exception as error:
        raise CheckpointError(f"{str(meta_path)!r} is not the spec of lsn weights "
                              f"({' '.join(str(error).split())[:200]})") from None
    return Weights(state_dict, spec, f"weights {str(path)!r}", notes=meta.get("notes", ""))


# -- writing ----------------------------------------------------------------------------
def save_weights(path: str | Path, model: nn.Module, spec: Any, notes: str = "") -> None:
    """Write ``model``'s weights as ``path`` (safetensors) and its spec as the JSON beside
    it, both atomically.

    Args:
        path: ends in ``.safetensors``.
        model: the network (a DistributedDataParallel wrapper is unwrapped).
        spec: its :class:`~lsn.ModelSpec`.
        notes: what trained the weights (data, losses, steps), kept in the JSON.
    """
    from safetensors.torch import save

    path = Path(path)
    if path.suffix != ".safetensors":
        raise CheckpointError(f"path: expected a file name ending in .safetensors, got "
                              f"{str(path)!r}")
    module = getattr(model, "module", model)
    tensors = {k: v.detach().cpu().contiguous() for k, v in module.state_dict().items()}
    atomic_write_bytes(path, save(tensors))
    meta = {"format": WEIGHTS_FORMAT, "lsn_version": __version__,
            "spec": spec.model_dump(mode="json"), "notes": notes}
    atomic_write_bytes(path.with_suffix(".json"), (json.dumps(meta, indent=2) + "\n").encode())


# -- fitting ----------------------------------------------------------------------------
def _network(spec: Any) -> dict[str, Any]:
    dumped = spec.model_dump(mode="json")
    network = {name: dumped.get(name) for name in NETWORK_FIELDS}
    if isinstance(network["matching"], dict):  # the range is no weight: any D fits
        network["matching"].pop("max_disparity", None)
    return network


def _brief(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":")) if not isinstance(
        value, str) else value


def architecture_difference(requested: Any, stored: Any) -> list[str]:
    """The network fields (:data:`NETWORK_FIELDS`) in which two model specs differ, as
    ``"field: requested X, stored Y"`` lines; empty when the weights fit."""
    want, have = _network(requested), _network(stored)
    out = []
    for name in NETWORK_FIELDS:
        if want[name] != have[name]:
            a, b = want[name], have[name]
            if isinstance(a, dict) and isinstance(b, dict):  # show only the keys that differ
                keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
                a = {k: a.get(k) for k in keys}
                b = {k: b.get(k) for k in keys}
            out.append(f"{name}: requested {_brief(a)}, stored {_brief(b)}")
    return out


# PSMNet-family names -> ours: PSMNet and the released LidarStereoNet code keep the image
# encoder in ``feature_extraction``, the Lidar branch in ``feature_disp_pre`` and the 3D
# modules at the top level.
_RENAMES = (
    (re.compile(r"^feature_extraction\."), "image_encoder."),
    (re.compile(r"^feature_disp_pre\.sparse_convs\.(\d+)\.sparse_conv\."),
     r"lidar_encoder.layers.\1."),
    (re.compile(r"^feature_disp_pre\."), "lidar_encoder."),
    (re.compile(r"^((?:dres|classif)\d+\.)"), r"matching.\1"),
)


def is_psmnet(weights: Weights) -> bool:
    """PSMNet's own weights: a PSMNet-family file without the Lidar branch (the released
    LidarStereoNet code's files have one, ``feature_disp_pre``). PSMNet trained on images
    normalised with ImageNet's mean and std; the released LidarStereoNet code on [-1, 1]."""
    return weights.foreign and not any(_rename(k).startswith("lidar_encoder.")
                                       for k in weights.state_dict)


def _rename(key: str) -> str:
    while key.startswith("module."):
        key = key[len("module."):]
    for pattern, replacement in _RENAMES:
        key, n = pattern.subn(replacement, key)
        if n:
            break
    return key


def load_weights(model: nn.Module, weights: Mapping[str, Any] | Weights,
                 source: str = "weights", *, strict: bool = True) -> LoadReport:
    """Put ``weights`` into ``model`` (a DistributedDataParallel wrapper is unwrapped).

    Args:
        model: the network.
        weights: a state dict, or what :func:`read_weights` returned (its ``source`` and
            ``foreign`` then apply).
        source: names the weights in messages.
        strict: every key must fit exactly (lsn's own formats); False: PSMNet-family names
            are mapped to lsn's and whatever fits by name and shape is loaded, the rest
            reported (``batch norm``'s ``num_batches_tracked`` counters are optional).

    Returns:
        A :class:`LoadReport` (complete when ``strict``).

    Raises:
        CheckpointError: ``strict`` and something is missing, unexpected or of another
            shape (named, three of each at most), or not a state dict of tensors.
    """
    if isinstance(weights, Weights):
        source, strict = weights.source, strict and not weights.foreign
        weights = weights.state_dict
    if not isinstance(weights, Mapping) or not all(isinstance(v, Tensor)
                                                   for v in weights.values()):
        raise CheckpointError(f"{source}: expected a state dict of tensors, got "
                              f"{_describe(weights) if isinstance(weights, Mapping) else type(weights).__name__}")
    module = getattr(model, "module", model)
    own = module.state_dict()
    report = LoadReport()
    values: dict[str, Tensor] = {}
    for raw_key, value in weights.items():
        key = raw_key if strict else _rename(raw_key)
        if key not in own:
            if strict or not key.endswith("num_batches_tracked"):
                report.unexpected.append(raw_key)
        elif tuple(value.shape) != tuple(own[key].shape):
            report.mismatched.append((key, tuple(own[key].shape), tuple(value.shape)))
        else:
            values[key] = value
    skipped = {m for m, _, _ in report.mismatched}
    report.missing = [k for k in own if k not in values and k not in skipped
                      and (strict or not k.endswith("num_batches_tracked"))]
    if strict and not report.complete:
        def few(names: list[str]) -> str:
            return ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
        shapes = [f"{k} {tuple(got)} (model: {tuple(want)})" for k, want, got in report.mismatched]
        parts = [f"{len(v)} {what}: {few(v)}" for what, v in
                 (("missing", report.missing), ("unexpected", report.unexpected),
                  ("of another shape", shapes)) if v]
        raise CheckpointError(f"{source} does not fit this model (another architecture?): "
                              + "; ".join(parts))
    module.load_state_dict(values, strict=strict)
    report.loaded = sorted(values)
    return report
