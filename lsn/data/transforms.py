"""Training transforms on sample dicts: random crops, photometric augmentation, superpixels,
classical proxy labels.

The paper trains on random 256 x 512 crops (Section 5). :class:`SimulateLidar` makes the
Lidar of a dataset with dense ground truth (the Synthia protocol). A transform takes a sample dict
(:mod:`lsn.data.sample`) and returns a new one; :class:`Compose` chains them. The usual
pipeline computes the superpixels on the full frame first, where they are cached by the
frame's name, and crops them with everything else::

    transform = Compose([Superpixels(cache_dir="cache/slic"), RandomCrop((256, 512)),
                         PhotometricAugment()])

A transform that draws random numbers takes them from its own ``generator`` if it was
given one, else from the generator of the sample being prepared, which the Trainer hands
down per item (:func:`lsn.random_state.item_generator`), else, called on its own, from
torch's default generator: a training run replays its crops from its seed and leaves the
caller's random state alone.
"""

from __future__ import annotations

import hashlib
import io
from collections import OrderedDict
from pathlib import Path
from typing import Callable, Sequence

import kornia.enhance
import numpy as np
import torch
from torch import Tensor

from lsn.errors import InputError, InputKeyError, InputTypeError
from lsn.files import atomic_write_bytes
from lsn.classical import both_views, num_disparities
from lsn.data.calibration import Calibration
from lsn.data.kitti_constants import KITTI_LINES
from lsn.data.noise import lidar_maps, lidar_noise_spec, simulate_lidar
from lsn.data.sample import SEGMENT_KEYS, Sample
from lsn.data.segments import superpixels
from lsn.random_state import generator_for
from lsn.registries import CLASSICAL

Transform = Callable[[Sample], Sample]


class Compose:
    """Apply ``transforms`` in order."""

    def __init__(self, transforms: Sequence[Transform]):
        transforms = list(transforms)
        for i, t in enumerate(transforms):
            if not callable(t):
                raise InputTypeError(f"transforms[{i}]: expected a callable, got {type(t).__name__}")
        self.transforms = transforms

    def __call__(self, sample: Sample) -> Sample:
        for transform in self.transforms:
            sample = transform(sample)
        return sample

    def __repr__(self) -> str:
        return f"Compose({self.transforms!r})"


def _size(sample: Sample) -> tuple[int, int]:
    left = sample.get("left")
    if not isinstance(left, Tensor) or left.dim() != 3:
        raise InputError("sample: expected a 'left' image tensor (3, H, W) to take the size from")
    return int(left.shape[-2]), int(left.shape[-1])


def relabel(segments: Tensor) -> Tensor:
    """Superpixel labels renumbered ``0 .. K - 1`` in the order of their values (int64)."""
    _, inverse = torch.unique(segments, return_inverse=True)
    return inverse.reshape(segments.shape).to(torch.int64)


def crop(sample: Sample, top: int, left: int, size: tuple[int, int]) -> Sample:
    """The window ``[top : top + h, left : left + w]`` of every map of ``sample``.

    Every tensor whose last two dimensions are the frame's ``(H, W)`` (images, Lidar and
    ground-truth maps, masks, superpixels) is cropped the same way; superpixel labels
    (``segments_*``) are renumbered from 0. Other values are kept. Disparities need no change:
    both views lose the same columns.
    """
    height, width = _size(sample)
    h, w = (int(s) for s in size)
    if not (0 <= top and top + h <= height and 0 <= left and left + w <= width and h > 0
            and w > 0):
        raise InputError(f"crop: window {h}x{w} at (top={top}, left={left}) does not fit the "
                         f"{height}x{width} frame {sample.get('name')!r}")
    out = {}
    for key, value in sample.items():
        if isinstance(value, Tensor) and value.dim() >= 2 and tuple(value.shape[-2:]) == (
                height, width):
            value = value[..., top:top + h, left:left + w]
            value = relabel(value) if key in SEGMENT_KEYS else value.contiguous()
        out[key] = value
    return out  # type: ignore[return-value]


class RandomCrop:
    """A random window of ``size`` = (h, w), the same for both views and every map.

    Args:
        size: (h, w) of the crop; the paper's 256 x 512 by default.
        generator: torch generator for the position; None: the sample's
            (:func:`lsn.random_state.generator_for`).

    Raises:
        ValueError: on a frame smaller than ``size``, naming it.
    """

    def __init__(self, size: tuple[int, int] = (256, 512),
                 generator: torch.Generator | None = None):
        h, w = (int(s) for s in size)
        if h < 1 or w < 1:
            raise InputError(f"size: expected a positive (h, w), got {tuple(size)}")
        self.size = (h, w)
        self.generator = generator

    def __call__(self, sample: Sample) -> Sample:
        height, width = _size(sample)
        h, w = self.size
        if height < h or width < w:
            raise InputError(f"RandomCrop: frame {sample.get('name')!r} is {height}x{width}, "
                             f"smaller than the crop {h}x{w}")
        generator = generator_for(self.generator)
        top = int(torch.randint(height - h + 1, (1,), generator=generator))
        left = int(torch.randint(width - w + 1, (1,), generator=generator))
        return crop(sample, top, left, self.size)

    def __repr__(self) -> str:
        return f"RandomCrop(size={self.size})"


def photometric(image: Tensor, gamma: float = 1.0, gain: float = 1.0, shift: float = 0.0
                ) -> Tensor:
    """``clip(gain * image^gamma + shift)``, in [0, 1] (kornia's ``adjust_gamma``, ``adjust_brightness``).

    A monotone map of each value: applied to both views it keeps census codes (up to
    clipping) and the photometric match of corresponding pixels.
    """
    out = kornia.enhance.adjust_gamma(image, gamma, gain)
    return kornia.enhance.adjust_brightness(out, shift) if shift != 0 else out


class PhotometricAugment:
    """The same random gamma, gain and brightness shift on both views.

    Each is drawn uniformly: gamma in ``1 +- gamma``, gain in ``1 +- gain``, shift in
    ``+- brightness``. Identical for both views, so the warping loss and the census
    transform see the same correspondences; only the images change (``left``, ``right``).
    ``generator``: as :class:`RandomCrop`'s.
    """

    def __init__(self, gamma: float = 0.1, gain: float = 0.1, brightness: float = 0.05,
                 generator: torch.Generator | None = None):
        for name, value in (("gamma", gamma), ("gain", gain), ("brightness", brightness)):
            if not 0 <= value < 1:
                raise InputError(f"{name}: expected a range in [0, 1), got {value}")
        self.gamma, self.gain, self.brightness = float(gamma), float(gain), float(brightness)
        self.generator = generator

    def __call__(self, sample: Sample) -> Sample:
        u = torch.rand(3, generator=generator_for(self.generator), dtype=torch.float64) * 2 - 1
        gamma = 1.0 + self.gamma * float(u[0])
        gain = 1.0 + self.gain * float(u[1])
        shift = self.brightness * float(u[2])
        out = dict(sample)
        for key in ("left", "right"):
            out[key] = photometric(sample[key], gamma, gain, shift)
        return out  # type: ignore[return-value]

    def __repr__(self) -> str:
        return (f"PhotometricAugment(gamma={self.gamma}, gain={self.gain}, "
                f"brightness={self.brightness})")


class Superpixels:
    """SLIC superpixels of both views (``segments_left``, ``segments_right``), computed once.

    ``skimage.segmentation.slic(image, n_segments, compactness, start_label=0,
    channel_axis=-1)`` through :func:`lsn.data.segments.superpixels`. Results are cached in
    memory (the ``max_cached`` most recent views) and, with ``cache_dir``, on disk (written
    atomically, shared by DataLoader workers and runs). The key is the sample's name, the
    view, the SLIC settings and a hash of the image itself, so a changed image is never
    served stale labels. Put this transform before crops and photometric changes: it then
    runs once per frame, and :class:`RandomCrop` crops and renumbers the labels.

    Attributes:
        hits, misses: cache statistics (memory and disk hits; computed views).
    """

    def __init__(self, n_segments: int = 1000, compactness: float = 10.0,
                 cache_dir: str | Path | None = None, max_cached: int = 1024):
        if int(n_segments) < 1:
            raise InputError(f"n_segments: expected a positive number, got {n_segments}")
        if not compactness > 0:
            raise InputError(f"compactness: expected a positive number, got {compactness}")
        if int(max_cached) < 0:
            raise InputError(f"max_cached: expected a number >= 0, got {max_cached}")
        self.n_segments, self.compactness = int(n_segments), float(compactness)
        self.cache_dir = Path(cache_dir) if cache_dir is not None else None
        self.max_cached = int(max_cached)
        self._memory: OrderedDict[str, np.ndarray] = OrderedDict()
        self.hits = 0
        self.misses = 0

    def key(self, image: Tensor, name: str, side: str) -> str:
        """Cache key of a view: a digest of the name, view, settings and image bytes."""
        digest = hashlib.blake2b(digest_size=16)
        digest.update(f"{name}\0{side}\0{self.n_segments}\0{self.compactness!r}\0"
                      f"{tuple(image.shape)}\0{image.dtype}\0".encode())
        digest.update(image.detach().cpu().contiguous().numpy().tobytes())
        return digest.hexdigest()

    def segments(self, image: Tensor, name: str, side: str = "left") -> Tensor:
        """(H, W) int64 SLIC labels of one (3, H, W) image, from the cache when there."""
        key = self.key(image, name, side)
        labels = self._memory.get(key)
        path = self.cache_dir / f"{key}.npy" if self.cache_dir is not None else None
        if labels is None and path is not None and path.is_file():
            try:
                labels = np.load(path)
            except (OSError, ValueError):
                labels = None  # a corrupt file is computed again and replaced
            if labels is not None and labels.shape != tuple(image.shape[-2:]):
                labels = None
        if labels is None:
            self.misses += 1
            labels = superpixels(image[None], self.n_segments, self.compactness)[0].numpy()
            labels = labels.astype(np.int32)
            if path is not None:
                buffer = io.BytesIO()
                np.save(buffer, labels)
                atomic_write_bytes(path, buffer.getvalue())
        else:
            self.hits += 1
        if self.max_cached:
            self._memory[key] = labels
            self._memory.move_to_end(key)
            while len(self._memory) > self.max_cached:
                self._memory.popitem(last=False)
        return torch.from_numpy(labels.astype(np.int64))

    def __call__(self, sample: Sample) -> Sample:
        out = dict(sample)
        name = str(sample.get("name", ""))
        for side in ("left", "right"):
            out[f"segments_{side}"] = self.segments(sample[side], name, side)
        return out  # type: ignore[return-value]

    def __repr__(self) -> str:
        return (f"Superpixels(n_segments={self.n_segments}, compactness={self.compactness}, "
                f"cache_dir={str(self.cache_dir) if self.cache_dir else None!r})")


class ClassicalProxy:
    """Proxy labels of a classical matcher for both views (Tonioni et al., ICCV 2017).

    Runs ``matcher`` (by default OpenCV SGBM with its left-right check,
    :class:`lsn.classical.SGBM`) on the sample's pair (a matcher that takes a Lidar, as
    census-sgm, is guided by the sample's ``lidar_left`` when it has one) and adds, as
    (1, H, W) float32:

    - ``proxy_left``, ``proxy_right``: the disparity of each view, px, 0 where invalid;
    - ``proxy_confidence_left``, ``proxy_confidence_right``: its confidence in [0, 1], 0
      where invalid.

    The right view is matched as the left view of the mirrored pair
    (:func:`lsn.classical.both_views`). Images are converted from (3, H, W) floats in [0, 1]
    to uint8. The optional ``proxy`` loss term reads the four maps. Put this transform
    before crops, like :class:`Superpixels`: the matcher then sees the whole frame and its
    full search range.

    Args:
        max_disparity: the largest disparity searched, px (rounded up to a multiple of 16);
            must be narrower than the frame.
        matcher: a classical matcher's spec (a name, dict or spec of ``lsn.CLASSICAL``) or a
            matcher object: ``matcher(left, right, max_disparity) -> ClassicalDisparity``.
    """

    def __init__(self, max_disparity: float = 192.0, matcher: object = "sgbm"):
        num_disparities(max_disparity)  # a clear error now rather than at the first sample
        self.max_disparity = float(max_disparity)
        self.matcher = matcher if callable(matcher) else CLASSICAL.build(matcher)

    def views(self, left: Tensor, right: Tensor, lidar_left: Tensor | None = None
              ) -> dict[str, Tensor]:
        """The four proxy maps of one (3, H, W) pair (guided by its (1, H, W) Lidar where the
        matcher takes one), by sample key."""
        images = [np.ascontiguousarray(x.detach().cpu().permute(1, 2, 0).numpy())
                  for x in (left, right)]
        lidar = None if lidar_left is None else lidar_left.detach().cpu()[0].numpy()
        out = {}
        views = both_views(self.matcher, *images, self.max_disparity, lidar)
        for side, view in zip(("left", "right"), views):
            out[f"proxy_{side}"] = torch.from_numpy(view.disparity.astype(np.float32))[None]
            out[f"proxy_confidence_{side}"] = torch.from_numpy(
                view.confidence.astype(np.float32))[None]
        return out

    def __call__(self, sample: Sample) -> Sample:
        out = dict(sample)
        out.update(self.views(sample["left"], sample["right"], sample.get("lidar_left")))
        return out  # type: ignore[return-value]

    def __repr__(self) -> str:
        return f"ClassicalProxy(max_disparity={self.max_disparity:g}, matcher={self.matcher!r})"


class SimulateLidar:
    """Lidar maps simulated from the sample's ground truth (:func:`lsn.data.noise.simulate_lidar`).

    Sets ``lidar_left``, ``lidar_right`` and ``outliers_left`` (and ``outliers_right`` when
    the sample has ``gt_right``) from ``gt_left``, for datasets with dense ground truth and
    no Lidar: Synthia's protocol is ``SimulateLidar("synthia")``. The camera is the sample's
    ``focal``, ``baseline`` and ``doffs`` with the principal point at the image centre.
    Optional sample keys ``reflective_left`` ((H, W) bool) and ``instances_left`` ((H, W)
    int) feed the reflective and rolling-shutter noise.

    The noise of a frame depends on ``seed`` and the frame's name only: every epoch sees the
    same Lidar, as a dataset of recorded scans would.
    """

    def __init__(self, noise: object = "synthia", seed: int = 0, lines: int = KITTI_LINES,
                 horizontal_step: int = 1):
        self.noise = lidar_noise_spec(noise)
        self.seed, self.lines, self.horizontal_step = int(seed), int(lines), int(horizontal_step)

    def __call__(self, sample: Sample) -> Sample:
        if "gt_left" not in sample:
            raise InputKeyError(f"SimulateLidar: sample {sample.get('name')!r} has no gt_left to "
                           "simulate a Lidar from")
        height, width = _size(sample)
        focal, baseline = float(sample["focal"]), float(sample["baseline"])
        cx, cy = (width - 1) / 2, (height - 1) / 2
        doffs = float(sample.get("doffs", 0.0))
        calibration = Calibration(
            P_left=[[focal, 0.0, cx, 0.0], [0.0, focal, cy, 0.0], [0.0, 0.0, 1.0, 0.0]],
            P_right=[[focal, 0.0, cx + doffs, -focal * baseline], [0.0, focal, cy, 0.0],
                     [0.0, 0.0, 1.0, 0.0]])
        name = str(sample.get("name", ""))
        digest = int.from_bytes(hashlib.blake2b(name.encode(), digest_size=8).digest(), "little")
        rng = np.random.default_rng([self.seed, digest])
        extra = {k: sample[k].numpy() if isinstance(sample.get(k), Tensor) else sample.get(k)
                 for k in ("reflective_left", "instances_left")}
        gt_left = sample["gt_left"].numpy()[0]
        lidar = simulate_lidar(gt_left, calibration, self.noise, rng, lines=self.lines,
                               horizontal_step=self.horizontal_step,
                               reflective=extra["reflective_left"],
                               instances=extra["instances_left"])
        gt_right = sample["gt_right"].numpy()[0] if "gt_right" in sample else None
        out = dict(sample)
        out.update(lidar_maps(lidar.points, gt_left, gt_right, self.noise.tolerance))
        return out  # type: ignore[return-value]

    def __repr__(self) -> str:
        return f"SimulateLidar(noise={self.noise.model_dump()!r}, seed={self.seed})"
