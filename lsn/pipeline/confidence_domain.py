"""Where :func:`lsn.fuse`'s confidence holds (issue 38): it is given only where it was measured.

``FuseResult.confidence`` is a probability that a pixel is within 3 px because isotonic
curves fitted on the tune split make it one (:mod:`lsn.merging.calibration`). Those curves
were fitted with one network (the shipped weights), one matcher and one Lidar path; applied
to another network, another matcher or another scale they are only a guess. So each call is
described by :func:`setting` (the network's weights by the sha256 of its state, the
classical matcher's and the merge's specs, the working scale, whether a Lidar came and
which Lidar guides the matcher, ``bf16``, ``clean_lidar``), and the confidence is given only
in a setting where its calibration was measured on the tune split and held
(``benchmarks/bench_confidence_settings.py`` records them in the shipped merge's file,
``lsn/weights/merge-learned.json``, key :data:`KEY`, with each domain's calibration error).
Elsewhere :func:`withheld` says why, and :func:`lsn.fuse` gives no confidence (None) with a
warning: never a probability measured for something else.

A merge from outside lsn (a plugin) that gives its own confidence keeps it: its calibration
is its own.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
from collections.abc import Iterator
from contextvars import ContextVar
from functools import lru_cache
from pathlib import Path
from typing import Any

import torch

from lsn.config.registries import CLASSICAL, MERGES
from lsn.config.spec import resolve_spec
from lsn.pipeline.inference import cleans_at_test

KEY = "calibration holds"
"""The key of the shipped merge's JSON that lists the measured settings."""

MAX_ECE = 0.05
"""The largest expected calibration error (10 bins, per domain: driving and indoor) at which
a measured setting counts as calibrated (the figure at which issue 38 judged scale 0.5 on
Cones to hold, 0.049)."""

_MEASURING: ContextVar[bool] = ContextVar("measuring", default=False)

RECORD = Path(__file__).resolve().parents[1] / "weights" / "merge-learned.json"
"""Where the measured settings are recorded (the shipped merge's file)."""


def network_digest(net: torch.nn.Module) -> str:
    """The sha256 of a network's state (names, dtypes, shapes and values; hex): the same
    weights give the same digest whatever file or device they came from."""
    digest = hashlib.sha256()
    for name, value in net.state_dict().items():
        value = value.detach().cpu().contiguous()
        digest.update(f"{name}:{value.dtype}:{tuple(value.shape)}".encode())
        digest.update(value.reshape(-1).view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()


def component(registry: Any, value: Any) -> Any:
    """A matcher's or merge's spec as plain data (its ``device`` and ``backend`` left out:
    where and by which code it runs does not change what it computes, the census SGM's
    backends give the same maps bit for bit); None for None; an object built outside the registry,
    by its spec where it keeps one (``.spec``), else its class's name."""
    if value is None:
        return None
    if callable(value):  # an object already built
        spec = getattr(value, "spec", None)
        if spec is None:
            return f"{type(value).__module__}.{type(value).__qualname__}"
    else:
        spec = resolve_spec(registry, value)
    return spec.model_dump(mode="json", exclude={"device", "backend"})


def setting(net: torch.nn.Module, classical: Any, merge: Any, *, scale: float, lidar: bool,
            guide_lidar: str, bf16: bool, clean_lidar: bool | None) -> dict[str, Any]:
    """What a :func:`lsn.fuse` call's confidence depends on, as plain data (arguments as
    :func:`lsn.fuse`'s; ``lidar``: whether a Lidar came). What a call does not use is None:
    the merge and the guide without a matcher, the guide without a Lidar."""
    matcher = component(CLASSICAL, classical)
    clean_lidar = cleans_at_test(net) if clean_lidar is None else clean_lidar
    return {"network": network_digest(net), "classical": matcher,
            "merge": None if matcher is None else component(MERGES, merge),
            "scale": float(scale), "lidar": bool(lidar),
            "guide_lidar": guide_lidar if lidar and matcher is not None else None,
            "bf16": bool(bf16), "clean_lidar": bool(clean_lidar)}


@lru_cache(maxsize=1)
def measured() -> tuple[dict[str, Any], ...]:
    """The recorded settings (:data:`RECORD`, :data:`KEY`): each ``{"setting": ..., "ece":
    {domain: ECE}, "holds": bool}``; none recorded: ()."""
    found = json.loads(RECORD.read_text()).get(KEY, []) if RECORD.is_file() else []
    return tuple(found)


def _describe(key: str, value: Any) -> str:
    if key == "network":
        return f"weights sha256 {value[:12]}"
    if isinstance(value, dict):
        return str(value.get("type", value))
    return repr(value)


def withheld(call: dict[str, Any], records: tuple[dict[str, Any], ...] | None = None
             ) -> str | None:
    """None where ``call`` (a :func:`setting`) is a recorded setting whose calibration
    holds; else why the confidence is withheld: the measured setting's errors, or how the
    call differs from the nearest measured one."""
    records = measured() if records is None else records
    for record in records:
        if record["setting"] == call:
            if record["holds"]:
                return None
            errors = ", ".join(f"{d} {e:.3f}" for d, e in record["ece"].items())
            return (f"its calibration was measured in this setting and does not hold "
                    f"(ECE {errors}; at most {MAX_ECE} counts)")
    if not records:
        return "no setting's calibration is recorded"
    nearest = min(records, key=lambda r: sum(r["setting"].get(k) != v for k, v in call.items()))
    differ = [f"{k} {_describe(k, v)} (measured: {_describe(k, nearest['setting'].get(k))})"
              for k, v in call.items() if nearest["setting"].get(k) != v]
    return "its calibration was not measured with " + "; ".join(differ)


@contextlib.contextmanager
def measuring() -> Iterator[None]:
    """Within it :func:`lsn.fuse` gives its confidence in every setting (for the benchmark
    that measures where it holds, ``benchmarks/bench_confidence_settings.py``)."""
    token = _MEASURING.set(True)
    try:
        yield
    finally:
        _MEASURING.reset(token)


def is_measuring() -> bool:
    """Whether the caller is inside :func:`measuring`."""
    return _MEASURING.get()
