"""Trained weights of the depth-completion baselines, and the factory that loads them.

    net = lsn.completion.create_completion("s2d", pretrained=True)     # shipped weights
    net = lsn.completion.create_completion("sinet", pretrained="my.safetensors")
    net = lsn.completion.create_completion("s2d")                      # random weights

The shipped files (:data:`SHIPPED`, ``lsn/weights/<name>.safetensors``) are safetensors
(loading them runs no code) with a JSON beside them: the network's spec, what the weights
were fitted on (data, steps, the split the recipe was chosen on) and the figures that chose
it. ``pretraining/completion/train.py`` writes them (:func:`save_completion_weights`). Both
networks are supervised: theirs were fitted on the synthetic scenes' ground truth (and real
KITTI raw frames' own scans), never on KITTI ground truth; the JSON says which.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from torch import nn

from lsn._version import __version__
from lsn.checkpoint import CheckpointError
from lsn.config.registries import COMPLETION
from lsn.errors import InputTypeError
from lsn.files import atomic_write_bytes

WEIGHTS_FORMAT = "lsn-completion-weights-1"
"""The format tag of the JSON beside a completion network's safetensors file."""

WEIGHTS_DIR = Path(__file__).resolve().parents[1] / "weights"
"""Where the shipped weights live (package data)."""

SHIPPED = {"s2d": WEIGHTS_DIR / "s2d.safetensors", "sinet": WEIGHTS_DIR / "sinet.safetensors"}
"""Completion network -> its shipped weights (at the network's default spec)."""

TRAIN_COMMAND = "python pretraining/completion/train.py"
"""What writes the shipped weights (named in the message when they are missing)."""


def _spec(name_or_spec: Any) -> Any:
    """The completion spec of a name, dict or spec."""
    from lsn.config.spec import resolve_spec

    return resolve_spec(COMPLETION, name_or_spec)


def read_completion_weights(path: str | Path) -> tuple[dict[str, Any], Any, dict[str, Any]]:
    """The weights in ``path`` (safetensors, with its JSON beside): ``(state dict, spec,
    the JSON)``.

    Raises:
        CheckpointError: a missing or damaged file, or a JSON that is not a completion
            network's (each naming the file).
    """
    from lsn.pretrained import read_tensors

    path = Path(path)
    if path.suffix != ".safetensors":
        raise CheckpointError(f"weights: expected a .safetensors file, got {str(path)!r}")
    state_dict, meta_path = read_tensors(path, "the spec")
    try:
        meta = json.loads(meta_path.read_text())
        if meta.get("format") != WEIGHTS_FORMAT:
            raise ValueError(f"no '{WEIGHTS_FORMAT}' format tag")
        spec = _spec(meta["spec"])
    except Exception as error:
        raise CheckpointError(f"{str(meta_path)!r} is not the spec of completion weights "
                              f"({' '.join(str(error).split())[:200]})") from None
    return state_dict, spec, meta


def shipped_completion_weights(name: str) -> Path:
    """The shipped weights of completion network ``name``.

    Raises:
        CheckpointError: none are shipped for it, or the file is not in this installation
            (naming the file and the command that writes it).
    """
    if name not in SHIPPED:
        raise CheckpointError(f"pretrained=True: no shipped weights for the completion network "
                              f"{name!r}; shipped for {', '.join(SHIPPED)}; pass "
                              "pretrained=<file> for weights of your own")
    path = SHIPPED[name]
    if not path.is_file():
        raise CheckpointError(f"pretrained=True: the shipped weights {str(path)!r} are not in "
                              f"this installation; train them with `{TRAIN_COMMAND} --networks "
                              f"{name}` or pass pretrained=<file>")
    return path


def create_completion(name_or_spec: Any = "s2d", pretrained: bool | str | Path = False
                      ) -> nn.Module:
    """A completion network of :data:`lsn.config.registries.COMPLETION`, in eval mode.

    Args:
        name_or_spec: ``"s2d"``, ``"sinet"``, a dict or a spec; None: the spec stored with
            ``pretrained`` (a file).
        pretrained: False (random weights), True (the shipped weights, :data:`SHIPPED`: for
            the network's default spec only), or a safetensors file of
            :func:`save_completion_weights`.

    Returns:
        ``forward(image (B, 3, H, W) in [0, 1], lidar (B, 1, H, W) px, 0 = no point) ->
        (B, 1, H, W)`` disparity, px.

    Raises:
        CheckpointError: missing weights (naming the file), or weights of another spec.
    """
    if pretrained is not True and pretrained is not False and not isinstance(
            pretrained, (str, Path)):
        raise InputTypeError(f"pretrained: expected True, False or a file path, got "
                             f"{type(pretrained).__name__}")
    if pretrained is False:
        if name_or_spec is None:
            raise CheckpointError("name_or_spec=None takes the spec stored with the weights; "
                                  "pass pretrained=<file>")
        return COMPLETION.build(name_or_spec).eval()
    spec = None if name_or_spec is None else _spec(name_or_spec)
    path = (shipped_completion_weights(spec.type) if pretrained is True else Path(pretrained))
    state_dict, stored, _ = read_completion_weights(path)
    if spec is not None and spec.model_dump() != stored.model_dump():
        raise CheckpointError(f"weights {str(path)!r} are of another network: stored "
                              f"{stored.model_dump(mode='json')}, requested "
                              f"{spec.model_dump(mode='json')}")
    from lsn.pretrained import load_weights

    net = COMPLETION.build(stored)
    load_weights(net, state_dict, f"weights {str(path)!r}")
    return net.eval()


def save_completion_weights(path: str | Path, net: nn.Module, spec: Any,
                            **meta: Any) -> None:
    """Write ``net``'s weights as ``path`` (safetensors, no optimiser state) and the JSON
    beside it (format tag, spec, lsn version and ``meta``: what they were fitted on), both
    atomically."""
    from safetensors.torch import save

    path = Path(path)
    if path.suffix != ".safetensors":
        raise CheckpointError(f"path: expected a file name ending in .safetensors, got "
                              f"{str(path)!r}")
    tensors = {k: v.detach().cpu().contiguous() for k, v in net.state_dict().items()}
    atomic_write_bytes(path, save(tensors))
    payload = {"format": WEIGHTS_FORMAT, "lsn_version": __version__,
               "spec": _spec(spec).model_dump(mode="json"), **meta}
    atomic_write_bytes(path.with_suffix(".json"), (json.dumps(payload, indent=1) + "\n").encode())
