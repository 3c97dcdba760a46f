"""Supervised training of the depth-completion baselines (:mod:`lsn.completion`) on the
synthetic scenes' ground truth, optionally with real frames' own scans as sparse targets.

SINet and S2D are supervised methods: unlike lsn, they learn from true disparities. Here
they learn from :class:`lsn.data.synthetic.SyntheticScenes` (exact ground truth), by default
with the input of the paper's Synthia protocol: ``density`` (10 %) of the pixels at random,
each with its true disparity (no noise: the noise is what the comparison then adds); with
``noise="scanner"`` (any :data:`lsn.data.noise.NOISE_PRESETS` name) the input is that
simulated Lidar instead (a 64-beam scan with a real scanner's errors: a driving rig's)::

    net = build_completion("sinet", seed=0)
    net = train_completion(net, 300, out="runs/sinet")    # resumes from runs/sinet/last.pt

``real=<a KITTI raw folder>`` adds, to every step, ``real_batch`` crops of real frames with
their real scans (:class:`lsn.data.kitti.KittiRaw`; no ground truth): the input is the scan
with a share ``real_drop`` of its points dropped at random, the target the whole scan (what a
user without ground truth can do: the scan supervises itself at the points it holds out).
:func:`train_baseline` keeps each network's run in a folder named by its options.

The loss is the L1 distance to the ground truth over the pixels that have one, in px (plus
the same over the real crops' scan points); the optimiser Adam at a constant learning rate.
Training draws nothing from the caller's random generators: the frames are rendered once per
process from ``seed`` (a pool of ``frames`` scenes, cached), and the batch of step ``s``
(which frames, which of them mirrored left to right, the real crops and their dropped
points) is a function of ``seed`` and ``s`` alone (:func:`lsn.random_state.derive_seeds`), so
a resumed run draws what the uninterrupted one drew. :func:`build_completion` builds a
network with its initialisation seeded the same way.

This module lives outside :mod:`lsn.completion` because it reads data: the components import
no ``lsn.data`` (the import contracts of ``pyproject.toml``).
"""

from __future__ import annotations

import hashlib
import io
import json
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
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

_INIT, _DATA, _BATCHES, _REAL = 0, 1, 2, 3
"""Streams of :func:`derive_seeds`: the initialisation, the frames, the batches, the real
crops."""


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
                    density: float, noise: str | None = None) -> tuple[Tensor, Tensor, Tensor]:
    """The pool of synthetic frames: ``(left (N, 3, H, W), lidar (N, 1, H, W), gt (N, 1, H,
    W))``, the Lidar ``density`` of the pixels at random with their true disparity, or with
    ``noise`` (a :data:`lsn.data.noise.NOISE_PRESETS` name) that simulated Lidar. Rendered
    once per process and argument set (about 0.1 s a frame at 128 x 256)."""
    from lsn.data.noise import LidarNoiseSpec
    from lsn.data.synthetic import SyntheticScenes

    spec = LidarNoiseSpec(sampling="random", density=density) if noise is None else noise
    scenes = SyntheticScenes(length=frames, size=size, max_disparity=max_disparity,
                             seed=derive_seeds(seed, (_DATA,))[0] % 2**32, noise=spec)
    samples = [scenes[i] for i in range(frames)]
    return tuple(torch.stack([s[key] for s in samples]).float()
                 for key in ("left", "lidar_left", "gt_left"))


def real_names(root: str | Path) -> tuple[str, ...]:
    """The frames of a KITTI raw folder (:class:`lsn.data.kitti.KittiRaw`), ``<drive>/<frame>``.

    Raises:
        InputError: a frame of a drive of the validation set (``kitti2015_scans``' drives:
            lsn is judged on them, never trained on them).
    """
    from lsn.data.kitti import KittiRaw
    from lsn.data.validation import SCAN_DRIVES

    names = tuple(frame.name for frame in KittiRaw(root).frames)
    judged = sorted({n.split("/")[0] for n in names
                     if n.split("/")[0].removesuffix("_sync") in SCAN_DRIVES})
    if judged:
        raise InputError(f"real: {str(root)!r} holds drives of the validation set "
                         f"({', '.join(judged)}); lsn is judged on them and never trains on them")
    return names


@lru_cache(maxsize=2)
def real_frames(root: str) -> tuple[tuple[str, ...], tuple[Tensor, ...], tuple[Tensor, ...]]:
    """The real frames of a KITTI raw folder (:func:`real_names`): ``(names, left images (3,
    H, W) uint8, scan disparity maps (1, H, W) float32 px, 0 = no point)``, loaded once per
    process (about 2 s a frame)."""
    from lsn.data.kitti import KittiRaw

    names = real_names(root)
    data = KittiRaw(root)
    images, scans = [], []
    for i in range(len(data)):
        sample = data[i]
        images.append((sample["left"] * 255).round().clamp(0, 255).to(torch.uint8))
        scans.append(sample["lidar_left"].float())
    return names, tuple(images), tuple(scans)


def _real_key(names: tuple[str, ...]) -> dict[str, Any]:
    """The real frames as an option of a run: their count and a hash of their names (not
    where the folder is)."""
    digest = hashlib.sha256("\n".join(names).encode()).hexdigest()[:16]
    return {"frames": len(names), "names": digest}


def real_crops(seed: int, step: int, images: tuple[Tensor, ...], scans: tuple[Tensor, ...],
               size: tuple[int, int], count: int, drop: float) -> tuple[Tensor, Tensor, Tensor]:
    """Step ``step``'s real crops: ``(image (count, 3, h, w) in [0, 1], input scan, target
    scan (count, 1, h, w))``, each a random ``size`` window of a random frame (its rows from
    the scan's highest row down, so that it holds points), mirrored at random, its input the
    scan with a share ``drop`` of its points removed, its target the whole scan."""
    rng = np.random.default_rng(derive_seeds(seed, (_REAL, step))[0])
    h, w = int(size[0]), int(size[1])
    out: list[list[Tensor]] = [[], [], []]
    for _ in range(int(count)):
        i = int(rng.integers(0, len(images)))
        height, width = images[i].shape[-2:]
        if height < h or width < w:
            raise InputError(f"size: expected crops no larger than the real frames ({height} x "
                             f"{width}), got {h} x {w}")
        rows = torch.nonzero((scans[i] > 0).any(dim=-1)[0])
        first = min(int(rows.min()) if len(rows) else 0, height - h)
        top, left = int(rng.integers(first, height - h + 1)), int(rng.integers(0, width - w + 1))
        image = images[i][:, top:top + h, left:left + w].float() / 255.0
        scan = scans[i][:, top:top + h, left:left + w]
        keep = torch.from_numpy(rng.random((1, h, w)) >= drop)
        parts = [image, torch.where(keep, scan, torch.zeros_like(scan)), scan]
        if rng.random() < 0.5:
            parts = [x.flip(-1) for x in parts]
        for bucket, x in zip(out, parts):
            bucket.append(x)
    return tuple(torch.stack(x) for x in out)


def batch_of_step(seed: int, step: int, frames: int, batch: int) -> tuple[np.ndarray, np.ndarray]:
    """Step ``step``'s batch: ``batch`` frame indices of the pool and which are mirrored."""
    rng = np.random.default_rng(derive_seeds(seed, (_BATCHES, step))[0])
    return rng.integers(0, frames, batch), rng.random(batch) < 0.5


def within_reach(lidar: Tensor, reach: int) -> Tensor:
    """``(B, 1, H, W)`` bool: the pixels with an input point within ``reach`` px (a square
    window of side ``2 reach + 1``), where a completion has something to go by."""
    points = (lidar > 0).to(torch.float32)
    return F.max_pool2d(points, 2 * int(reach) + 1, stride=1, padding=int(reach)) > 0


def completion_loss(prediction: Tensor, truth: Tensor, where: Tensor | None = None) -> Tensor:
    """Mean absolute error, px, over the pixels with a (finite, positive) true disparity (and
    within ``where``, if given)."""
    valid = torch.isfinite(truth) & (truth > 0)
    if where is not None:
        valid = valid & where
    if not bool(valid.any()):
        raise InputError("truth: expected some pixels with a true disparity (> 0), got none")
    return (prediction - torch.where(valid, truth, torch.zeros_like(truth))).abs()[valid].mean()


def _options(net: nn.Module, size: tuple[int, int], seed: int, lr: float, batch: int,
             frames: int, max_disparity: float, density: float, noise: str | None = None,
             real: tuple[str, ...] = (), real_batch: int = 0, real_drop: float = 0.0,
             lr_drops: tuple[int, ...] = (), reach: int | None = None) -> dict[str, Any]:
    options = {"network": network_name(net), "size": [int(size[0]), int(size[1])],
               "seed": int(seed), "lr": float(lr), "batch": int(batch), "frames": int(frames),
               "max_disparity": float(max_disparity), "density": float(density)}
    if noise is not None:  # only when set: the checkpoints of the Synthia protocol resume
        options["noise"] = str(noise)
    if real:
        options["real"] = _real_key(real)
        options["real_batch"], options["real_drop"] = int(real_batch), float(real_drop)
    if lr_drops:
        options["lr_drops"] = [int(s) for s in lr_drops]
    if reach is not None:
        options["reach"] = int(reach)
    return options


LR_DROP = 0.2
"""The learning rate is multiplied by this at each step of ``lr_drops`` (Ma & Karaman's
schedule: a fifth at each drop)."""


def learning_rate(lr: float, step: int, drops: tuple[int, ...] = ()) -> float:
    """Step ``step``'s learning rate: ``lr`` times :data:`LR_DROP` per drop at or before it."""
    return float(lr) * LR_DROP ** sum(int(step) >= int(d) for d in drops)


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
                     density: float = 0.1, noise: str | None = None,
                     real: str | Path | None = None, real_batch: int = 2,
                     real_drop: float = 0.3, lr_drops: tuple[int, ...] = (),
                     reach: int | None = None, checkpoint_every: int = 50,
                     history: list[float] | None = None, progress: bool = False) -> nn.Module:
    """Train a completion network on the synthetic scenes' ground truth (see the module).

    Args:
        net: a network of :data:`lsn.config.registries.COMPLETION` (:func:`build_completion`).
        steps: the total number of steps (a resumed run trains the remaining ones).
        size: ``(H, W)`` of the training frames.
        seed: the frames and the batches (the initialisation is :func:`build_completion`'s).
        lr: Adam's learning rate, times :data:`LR_DROP` from each step of ``lr_drops`` on
            (none by default: constant).
        out: a folder for the checkpoint ``last.pt``, written every ``checkpoint_every``
            steps and at the end; an existing one (of the same network and options) is
            resumed. None: no checkpoint.
        batch: frames per step. frames: size of the pool of rendered frames.
        max_disparity: no true disparity of a frame reaches it, px.
        density: the share of pixels with an input point (``noise`` None).
        noise: None: ``density`` of the pixels at random, exact; a
            :data:`lsn.data.noise.NOISE_PRESETS` name: that simulated Lidar (e.g.
            ``"scanner"``, a real 64-beam scanner's errors).
        real: a KITTI raw folder: also ``real_batch`` crops of its frames a step (of
            ``size``), their input the real scan less a share ``real_drop`` of its points,
            their target the whole scan (no ground truth read). None: synthetic only.
        reach: the synthetic loss counts only the pixels within ``reach`` px of an input
            point (:func:`within_reach`: where the Lidar reaches, as KITTI's ground truth,
            accumulated scans, does); None: every pixel with a true disparity.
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
    if noise is not None:
        from lsn.data.noise import NOISE_PRESETS

        if noise not in NOISE_PRESETS:
            raise InputError(f"noise: expected None or a Lidar noise preset "
                             f"({', '.join(NOISE_PRESETS.names())}), got {noise!r}")
    if reach is not None and (int(reach) != reach or reach < 0):
        raise InputError(f"reach: expected None or a whole number of px >= 0, got {reach!r}")
    if real is not None and (int(real_batch) != real_batch or real_batch < 1
                             or not 0 <= real_drop < 1):
        raise InputError(f"real_batch, real_drop: expected a whole number >= 1 and a share in "
                         f"[0, 1), got {real_batch!r}, {real_drop!r}")
    names = real_names(real) if real is not None else ()
    options = _options(net, size, seed, lr, batch, frames, max_disparity, density, noise,
                       names, real_batch, real_drop, tuple(lr_drops), reach)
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
                                          float(max_disparity), float(density), noise)
        _, images, scans = real_frames(str(real)) if names else ((), (), ())
        param = next(net.parameters())
        net.train()
        for step in bar(range(start, int(steps)), total=int(steps), desc=options["network"],
                        enabled=progress, initial=start):
            for group in optimizer.param_groups:
                group["lr"] = learning_rate(lr, step, tuple(lr_drops))
            index, mirror = batch_of_step(seed, step, int(frames), int(batch))
            chosen = [x[torch.from_numpy(index)] for x in (left, lidar, gt)]
            flip = torch.from_numpy(mirror)[:, None, None, None]
            image, sparse, truth = (torch.where(flip, x.flip(-1), x).to(param.device, param.dtype)
                                    for x in chosen)
            where = None if reach is None else within_reach(sparse, reach)
            if names:
                crops = real_crops(seed, step, images, scans, size, real_batch, real_drop)
                crops = [x.to(param.device, param.dtype) for x in crops]
                out = net(torch.cat([image, crops[0]]), torch.cat([sparse, crops[1]]))
                loss = (completion_loss(out[:len(image)], truth, where)
                        + completion_loss(out[len(image):], crops[2]))
            else:
                loss = completion_loss(net(image, sparse), truth, where)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            if history is not None:
                history.append(float(loss.detach()))
            done = step + 1
            if path is not None and (done % int(checkpoint_every) == 0 or done == steps):
                save_completion_checkpoint(path, net, optimizer, done, options)
    return net.eval()


def train_baseline(name: str, steps: int, out: str | Path, *, seed: int = 0,
                   size: tuple[int, int] = (128, 256), batch: int = 4, frames: int = 256,
                   progress: bool = False, **options: Any) -> nn.Module:
    """The registered completion network ``name`` at its default spec
    (:func:`build_completion` from ``seed``), trained or resumed by :func:`train_completion`
    for ``steps`` steps in ``out/<name>-<key>``, ``key`` a hash of the spec and the options
    (``size``, ``batch``, ``frames``, ``seed`` and any other of :func:`train_completion`'s
    that is given): another recipe is another folder; more steps of one recipe resume it.
    """
    net = build_completion(name, seed=seed)
    described = {"spec": COMPLETION.get(name).spec().model_dump(mode="json"),
                 "size": list(size), "batch": batch, "frames": frames, "seed": seed}
    described.update(options)
    if options.get("real") is not None:  # the frames, wherever the folder is
        described["real"] = _real_key(real_names(options["real"]))
    key = hashlib.sha256(json.dumps(described, sort_keys=True).encode()).hexdigest()[:12]
    return train_completion(net, steps, size=size, seed=seed, out=Path(out) / f"{name}-{key}",
                            batch=batch, frames=frames, progress=progress, **options)
