"""``lsn.fuse``: one stereo pair and its Lidar in, a dense disparity out.

    disparity = lsn.fuse(left, right, lidar_left)

It starts from the shipped lite weights (pretrained self-supervised on synthetic scenes,
``lsn/specs/pretrain-lite.json``) and first adapts them to this very input by the paper's
self-supervised training (the feedback loop and Eq. 2's losses; no ground truth anywhere),
then predicts. The adaptation runs at ``scale`` times the input size (what keeps a full
KITTI frame within minutes on a CPU), the prediction at ``predict_scale`` (the input's
full size by default: the network is fully convolutional, and the finer cost volume matters
more for the result than the adaptation's resolution). The disparity comes back at the
input's size, in the input's pixels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import Dataset

from lsn.build import build_filter
from lsn.feedback import clean_lidar
from lsn.inference import (DEFAULT_CHECKPOINT, LITE_PRESET, load_model, predict, prepare_pair,
                           right_lidar_from_left, upsample_disparity)
from lsn.losses.plane import superpixels

if TYPE_CHECKING:
    from lsn.train import Trainer

ADAPT_STEPS = 8
"""Default adaptation steps of :func:`fuse` (see ``docs/performance.md`` for the timing)."""

SCALE = 0.75
"""Default working scale of :func:`fuse`'s adaptation."""

LR = 1e-4
"""Default learning rate of :func:`fuse`'s adaptation: fine-tuning trained weights on one
pair for a few steps, a tenth of the paper's training rate (1e-3 made the shipped weights
worse on the demo pair, see docs/weights.md)."""


class _Pair(Dataset):
    """A one-item dataset: the sample dict of the pair being adapted to."""

    def __init__(self, sample: dict[str, Tensor]):
        self.sample = sample

    def __len__(self) -> int:
        return 1

    def __getitem__(self, index: int) -> dict[str, Tensor]:
        return self.sample


@dataclass
class Fusion:
    """What :func:`fuse_pair` returns.

    Attributes:
        disparity: (H, W) float32 dense left disparity, input pixels.
        lidar_left: (h, w) the Lidar at the prediction's scale, px of that scale (0 = no
            point); None without Lidar.
        kept_left: (h, w) bool, the Lidar points a Verify pass of the adapted network kept;
            None without Lidar.
        records: the adaptation's per-step log records (loss terms, kept/removed counts).
    """

    disparity: np.ndarray
    lidar_left: np.ndarray | None
    kept_left: np.ndarray | None
    records: list[dict[str, Any]]


def fuse(left: Any, right: Any, lidar_left: Any = None, lidar_right: Any = None, *,
         model: Any = LITE_PRESET, checkpoint: Any = "default", adapt_steps: int = ADAPT_STEPS,
         scale: float = SCALE, predict_scale: float = 1.0, lr: float = LR,
         device: str | torch.device | None = None, progress: bool = True,
         seed: int = 0) -> np.ndarray:
    """Dense disparity of one rectified stereo pair fused with its Lidar.

    Args:
        left, right: the rectified pair, numpy ``(H, W, 3)`` (uint8, or float in [0, 1])
            or tensors ``(3, H, W)`` / ``(1, 3, H, W)`` in [0, 1].
        lidar_left: the Lidar projected into the left view, ``(H, W)`` disparity in
            pixels, 0 where there is no point (``lsn.data.lidar_to_disparity`` makes one
            from points and a calibration); None: pure stereo.
        lidar_right: the same in the right view; None: derived from the left map by
            z-buffered forward warping.
        model: a model preset, spec or spec file (the lite preset by default).
        checkpoint: ``"default"`` (the shipped lite weights, when ``model`` is the lite
            preset; random weights otherwise or when they are absent), a checkpoint path,
            or None (random weights).
        adapt_steps: self-supervised optimisation steps on this input before predicting
            (0: predict with the weights as they are).
        scale: working scale of the adaptation (0.5: half the input's width and height).
        predict_scale: working scale of the prediction (1: the input's size).
        lr: Adam's learning rate for the adaptation (1e-3, the paper's, from random weights).
        device: torch device; None: cuda when available, else cpu.
        progress: show a progress bar while adapting.
        seed: seeds the adaptation (same inputs and seed, same result on one machine).

    Returns:
        ``(H, W)`` float32 disparity of the left view, in pixels of the input.

    Example:
        >>> import numpy as np, lsn
        >>> left = right = np.zeros((32, 64, 3), np.uint8)
        >>> lsn.fuse(left, right, adapt_steps=0, progress=False).shape
        (32, 64)
    """
    return fuse_pair(left, right, lidar_left, lidar_right, model=model, checkpoint=checkpoint,
                     adapt_steps=adapt_steps, scale=scale, predict_scale=predict_scale,
                     lr=lr, device=device,
                     progress=progress, seed=seed).disparity


def _checkpoint(model: Any, checkpoint: Any) -> Any:
    """``"default"`` falls back to random weights where no shipped weights apply."""
    if checkpoint == "default" and (model != LITE_PRESET or not DEFAULT_CHECKPOINT.is_file()):
        return None
    return checkpoint


def fuse_pair(left: Any, right: Any, lidar_left: Any = None, lidar_right: Any = None, *,
              model: Any = LITE_PRESET, checkpoint: Any = "default",
              adapt_steps: int = ADAPT_STEPS, scale: float = SCALE,
              predict_scale: float = 1.0, lr: float = LR,
              device: str | torch.device | None = None, progress: bool = True,
              seed: int = 0) -> Fusion:
    """:func:`fuse`, returning also the cleaned Lidar and the adaptation's log.

    Random initialisation and adaptation are seeded by ``seed`` inside a forked random
    state: the caller's torch random state is left as it was.
    """
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return _fuse_pair(left, right, lidar_left, lidar_right, model=model,
                          checkpoint=checkpoint, adapt_steps=adapt_steps, scale=scale,
                          predict_scale=predict_scale, lr=lr,
                          device=device, progress=progress, seed=seed)


def _fuse_pair(left: Any, right: Any, lidar_left: Any, lidar_right: Any, *, model: Any,
               checkpoint: Any, adapt_steps: int, scale: float, predict_scale: float,
               lr: float,
               device: str | torch.device | None, progress: bool, seed: int) -> Fusion:
    if int(adapt_steps) != adapt_steps or adapt_steps < 0:
        raise ValueError(f"adapt_steps: expected a whole number >= 0, got {adapt_steps!r}")
    for name, value in (("scale", scale), ("predict_scale", predict_scale)):
        if not 0 < value <= 1:
            raise ValueError(f"{name}: expected 0 < {name} <= 1, got {value!r}")
    net = load_model(model, _checkpoint(model, checkpoint), device)
    records: list[dict[str, Any]] = []
    if adapt_steps > 0:
        trainer = adaptation(net, left, right, lidar_left, lidar_right, steps=adapt_steps,
                             scale=scale, lr=lr, progress=progress, seed=seed)
        records = trainer.fit()
        net = trainer.net.eval()
    dev = next(net.parameters()).device
    images, lidars, size = _inputs(left, right, lidar_left, lidar_right, predict_scale)
    disparity = upsample_disparity(predict(net, images[0], images[1], lidars[0], lidars[1]), size)
    kept = None
    if lidars[0] is not None:
        lidar_l, lidar_r = (x.to(dev) for x in lidars)
        filtered = clean_lidar(net, build_filter(net.spec.filter).to(dev), images[0].to(dev),
                               images[1].to(dev), lidar_l, lidar_r)
        kept = filtered.mask_left[0, 0].cpu().numpy()
    return Fusion(disparity=disparity[0, 0].cpu().numpy().astype(np.float32),
                  lidar_left=None if lidars[0] is None else lidars[0][0, 0].cpu().numpy(),
                  kept_left=kept, records=records)


def adaptation(net: torch.nn.Module, left: Any, right: Any, lidar_left: Any = None,
               lidar_right: Any = None, *, steps: int, scale: float = SCALE, lr: float = LR,
               progress: bool = True, seed: int = 0) -> Trainer:
    """The :class:`~lsn.train.Trainer` that adapts ``net`` to one pair (what :func:`fuse`
    runs for ``adapt_steps`` steps): the pair at ``scale`` with its SLIC superpixels as a
    one-item dataset, the feedback loop and the model's loss, Adam at ``lr``, no ground
    truth, no checkpoint files. ``trainer.fit(n)`` trains up to step ``n``; ``trainer.net``
    is the adapted network (a copy: ``net`` itself is left as it was).

    Args: as :func:`fuse`; ``net`` a loaded model (:func:`lsn.inference.load_model`).
    """
    from lsn.train import Trainer, TrainOptions

    images, lidars, _ = _inputs(left, right, lidar_left, lidar_right, scale)
    sample = {"left": images[0][0], "right": images[1][0]}
    for side, image, lidar in (("left", images[0], lidars[0]), ("right", images[1], lidars[1])):
        if lidar is not None:
            sample[f"lidar_{side}"] = lidar[0]
        sample[f"segments_{side}"] = superpixels(image)[0]
    return Trainer(net.spec, _Pair(sample), options=TrainOptions(
        steps=int(steps), lr=lr, seed=seed, checkpoint_every=int(steps)),
        device=next(net.parameters()).device, init=net.state_dict(), progress=progress)


def _inputs(left: Any, right: Any, lidar_left: Any, lidar_right: Any,
            scale: float) -> tuple[list[Tensor], list[Tensor | None], tuple[int, int]]:
    """:func:`lsn.inference.prepare_pair` with the right Lidar derived when missing, and no
    Lidar at all for an empty scan."""
    images, lidars, size = prepare_pair(left, right, lidar_left, lidar_right, scale)
    if lidars[0] is not None and not bool((lidars[0] > 0).any()):
        lidars = [None, None]  # an empty scan: pure stereo, with a real empty mask
    if lidars[0] is not None and lidars[1] is None:
        lidars[1] = right_lidar_from_left(lidars[0])
    return images, lidars, size
