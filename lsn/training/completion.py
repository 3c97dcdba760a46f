"""Supervised training of the depth-completion baselines (:mod:`lsn.completion`) on the
synthetic scenes' ground truth.

SINet and S2D are supervised methods: unlike lsn, they learn from true disparities. Here
they learn from :class:`lsn.data.synthetic.SyntheticScenes` (exact ground truth), with the
input of the paper's Synthia protocol: ``density`` (10 %) of the pixels at random, each with
its true disparity (no noise: the noise is what the comparison then adds)::

    net = build_completion("sinet", seed=0)
    net = train_completion(net, 300, out="runs/sinet")    # resumes from runs/sinet/last.pt

The loss is the L1 distance to the ground truth over the pixels that have one, in px; the
optimiser Adam at a constant learning rate. Training draws nothing from the caller's random
generators: the frames are rendered once per process from ``seed`` (a pool of ``frames``
scenes, cached), and the batch of step ``s`` (which frames, which of them mirrored left to
right) is a function of ``seed`` and ``s`` alone (:func:`lsn.random_state.derive_seeds`), so
a resumed run draws what the uninterrupted one drew. :func:`build_completion` builds a
network with its initialisation seeded the same way.

This module lives outside :mod:`lsn.completion` because it reads data: the components import
no ``lsn.data`` (the import contracts of ``pyproject.toml``).
"""

from __future__ import annotations

import io
import json
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

import lsn.completion  # noqa: F401  (registers the completion networks)
from lsn._version import __version__
from lsn.checkpoint import CheckpointError, safe_load
from lsn.errors import InputError
from lsn.files import atomic_write_bytes
from lsn.pretrained import load_weights
from lsn.random_state import derive_seeds, seeded
from lsn.config.registries import COMPLETION

FORMAT = "lsn-completion-checkpoint-1"
"""The format tag of a completion network's training checkpoint (``out/last.pt``)."""

CHECKPOINT = "last.pt"
"""The checkpoint's file name in ``out``."""

_INIT, _DATA, _BATCHES = 0, 1, 2
"""Streams of :func:`derive_seeds`: the initialisation, the frames, the batches."""


def build_completion(spec: Any, seed: int = 0) -> nn.Module:
    """The completion network of ``spec`` (a name, dict or spec of
    :data:`lsn.config.registries.COMPLETION`), its initialisation seeded from ``seed``; the caller's
    generators are left as they were."""
    with seeded(derive_seeds(seed, (_INIT,))[0]):
        return COMPLETION.build(spec)


def network_name(net: nn.Module) -> str:
    """The registered name of a completion network (its spec's ``type`` tag)."""
    spec = getattr(type(net), "Spec", None)
    fields = getattr(spec, "model_fields", {})
    if "type" not in fields:
        raise InputError(f"net: expected a completion network of lsn.config.registries.COMPLETION "
                         f"({', '.join(COMPLETION.names())}), got {type(net).__name__}")
    return str(fields["type"].default)


@lru_cache(maxsize=4)
def training_frames(size: tuple[int, int], seed: int, frames: int, max_disparity: float,
                    density: float) -> tuple[Tensor, Tensor, Tensor]:
    """The pool of synthetic frames: ``(left (N, 3, H, W), lidar (N, 1, H, W), gt (N, 1, H,
    W))``, the Lidar ``density`` of the pixels at random with their true disparity. Rendered
    once per process and argument set (about 0.14 s a frame at 128 x 256)."""
    from lsn.data.noise import LidarNoiseSpec
    from lsn.data.synthetic import SyntheticScenes

    scenes = SyntheticScenes(length=frames, size=size, max_disparity=max_disparity,
                             seed=derive_seeds(seed, (_DATA,))[0] % 2**32,
                             noise=LidarNoiseSpec(sampling="random", density=density))
    samples = [scenes[i] for i in range(frames)]
    return tuple(torch.stack([s[key] for s in samples]).float()
                 for key in ("left", "lidar_left", "gt_left"))


def batch_of_step(seed: int, step: int, frames: int, batch: int) -> tuple[np.ndarray, np.ndarray]:
    """Step ``step``'s batch: ``batch`` frame indices of the pool and which are mirrored."""
    rng = np.random.default_rng(derive_seeds(seed, (_BATCHES, step))[0])
    return rng.integers(0, frames, batch), rng.random(batch) < 0.5


def completion_loss(prediction: Tensor, truth: Tensor) -> Tensor:
    """Mean absolute error, px, over the pixels with a (finite, positive) true disparity."""
    valid = torch.isfinite(truth) & (truth > 0)
    if not bool(valid.any()):
        raise InputError("truth: expected some pixels with a true disparity (> 0), got none")
    return (prediction - torch.where(valid, truth, torch.zeros_like(truth))).abs()[valid].mean()


def _options(net: nn.Module, size: tuple[int, int], seed: int, lr: float, batch: int,
             frames: int, max_disparity: float, density: float) -> dict[str, Any]:
    return {"network": network_name(net), "size": [int(size[0]), int(size[1])],
            "seed": int(seed), "lr": float(lr), "batch": int(batch), "frames": int(frames),
            "max_disparity": float(max_disparity), "density": float(density)}


def save_completion_checkpoint(path: str | Path, net: nn.Module, optimizer: torch.optim.Optimizer,
                               step: int, options: dict[str, Any]) -> None:
    """Write a training checkpoint of a completion network atomically (read it back with
    :func:`read_completion_checkpoint`)."""
    payload = {"format": FORMAT, "lsn_version": __version__, "options": json.dumps(options),
               "weights": {k: v.detach().cpu() for k, v in net.state_dict().items()},
               "optimizer": optimizer.state_dict(), "step": int(step)}
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def read_completion_checkpoint(path: str | Path) -> dict[str, Any]:
    """A checkpoint of :func:`save_completion_checkpoint`, read without running code:
    ``{"options", "weights", "optimizer", "step"}``.

    Raises:
        CheckpointError: a missing, damaged or foreign file.
    """
    payload = safe_load(path)
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{str(path)!r} is not a completion network's training checkpoint "
                              f"(no '{FORMAT}' format tag)")
    try:
        options = json.loads(payload["options"])
        step = int(payload["step"])
        weights, optimizer = payload["weights"], payload["optimizer"]
    except (KeyError, TypeError, ValueError) as error:
        raise CheckpointError(f"{str(path)!r} is damaged: {type(error).__name__}: {error}") \
            from None
    return {"options": options, "weights": weights, "optimizer": optimizer, "step": step}


def train_completion(net: nn.Module, steps: int, *, size: tuple[int, int] = (128, 256),
                     seed: int = 0, lr: float = 1e-3, out: str | Path | None = None,
                     batch: int = 4, frames: int = 256, max_disparity: float = 80.0,
                     density: float = 0.1, checkpoint_every: int = 50,
                     history: list[float] | None = None, progress: bool = False) -> nn.Module:
    """Train a completion network on the synthetic scenes' ground truth (see the module).

    Args:
        net: a network of :data:`lsn.config.registries.COMPLETION` (:func:`build_completion`).
        steps: the total number of steps (a resumed run trains the remaining ones).
        size: ``(H, W)`` of the training frames.
        seed: the frames and the batches (the initialisation is :func:`build_completion`'s).
        lr: Adam's learning rate.
        out: a folder for the checkpoint ``last.pt``, written every ``checkpoint_every``
            steps and at the end; an existing one (of the same network and options) is
            resumed. None: no checkpoint.
        batch: frames per step. frames: size of the pool of rendered frames.
        max_disparity: no true disparity of a frame reaches it, px.
        density: the share of pixels with an input point.
        history: a list to which each step's loss (px) is appended.
        progress: print a progress line on stderr.

    Returns:
        ``net``, trained, in eval mode.

    Raises:
        InputError: a checkpoint in ``out`` of another network or other options, or of more
            steps than ``steps``.
    """
    from lsn.progress import progress as bar

    if int(steps) != steps or steps < 0:
        raise InputError(f"steps: expected a whole number >= 0, got {steps!r}")
    for name, value in (("batch", batch), ("frames", frames), ("checkpoint_every",
                                                                checkpoint_every)):
        if int(value) != value or value < 1:
            raise InputError(f"{name}: expected a whole number >= 1, got {value!r}")
    options = _options(net, size, seed, lr, batch, frames, max_disparity, density)
    optimizer = torch.optim.Adam(net.parameters(), lr=float(lr))
    start = 0
    path = None if out is None else Path(out) / CHECKPOINT
    if path is not None and path.is_file():
        ckpt = read_completion_checkpoint(path)
        if ckpt["options"] != options:
            differ = sorted(k for k in set(options) | set(ckpt["options"])
                            if options.get(k) != ckpt["options"].get(k))
            raise InputError(f"out: {str(path)!r} was trained with other options ("
                             + ", ".join(f"{k}: {ckpt['options'].get(k)!r} there, "
                                         f"{options.get(k)!r} asked" for k in differ)
                             + "); use another folder")
        if ckpt["step"] > steps:
            raise InputError(f"out: {str(path)!r} holds {ckpt['step']} steps, more than the "
                             f"{steps} asked; ask for >= {ckpt['step']} or use another folder")
        load_weights(net, ckpt["weights"], f"checkpoint {str(path)!r}")
        optimizer.load_state_dict(ckpt["optimizer"])
        start = ckpt["step"]
    if start < steps:
        left, lidar, gt = training_frames((int(size[0]), int(size[1])), int(seed), int(frames),
                                          float(max_disparity), float(density))
        param = next(net.parameters())
        net.train()
        for step in bar(range(start, int(steps)), total=int(steps), desc=options["network"],
                        enabled=progress, initial=start):
            index, mirror = batch_of_step(seed, step, int(frames), int(batch))
            chosen = [x[torch.from_numpy(index)] for x in (left, lidar, gt)]
            flip = torch.from_numpy(mirror)[:, None, None, None]
            image, sparse, truth = (torch.where(flip, x.flip(-1), x).to(param.device, param.dtype)
                                    for x in chosen)
            loss = completion_loss(net(image, sparse), truth)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            if history is not None:
                history.append(float(loss.detach()))
            done = step + 1
            if path is not None and (done % int(checkpoint_every) == 0 or done == steps):
                save_completion_checkpoint(path, net, optimizer, done, options)
    return net.eval()
