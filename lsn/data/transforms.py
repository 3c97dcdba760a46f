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
from pathlib import Path
from typing import Callable, Sequence

import kornia.enhance
import numpy as np
import torch
from torch import Tensor

from lsn.errors import InputError, InputKeyError, InputTypeError, size_text
from lsn.classical import both_views, num_disparities
from lsn.data.cache import ArrayCache, digest
from lsn.data.calibration import Calibration
from lsn.data.kitti_constants import KITTI_LINES
from lsn.data.noise import lidar_maps, lidar_noise_spec, simulate_lidar
from lsn.data.geometry import forward_warp_disparity
from lsn.data.sample import DISPARITY_KEYS, PROXY_KEYS, SEGMENT_KEYS, Sample
from lsn.data.segments import superpixels
from lsn.random_state import generator_for
from lsn.config.registries import CLASSICAL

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
        raise InputError(f"crop: window {size_text(h, w)} at (top={top}, left={left}) does not "
                         f"fit the {size_text(height, width)} frame {sample.get('name')!r}")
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
            raise InputError(f"RandomCrop: frame {sample.get('name')!r} is "
                             f"{size_text(height, width)}, smaller than the crop {size_text(h, w)}")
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
    """The same random gamma, gain, brightness shift and colour balance on both views.

    Each is drawn uniformly: gamma in ``1 +- gamma``, gain in ``1 +- gain``, shift in
    ``+- brightness``, and with ``colour > 0`` a gain per channel in ``1 +- colour`` (colour
    jitter). Identical for both views, so the warping loss and the census transform see the
    same correspondences; only the images change (``left``, ``right``). ``generator``: as
    :class:`RandomCrop`'s.
    """

    def __init__(self, gamma: float = 0.1, gain: float = 0.1, brightness: float = 0.05,
                 colour: float = 0.0, generator: torch.Generator | None = None):
        for name, value in (("gamma", gamma), ("gain", gain), ("brightness", brightness),
                            ("colour", colour)):
            if not 0 <= value < 1:
                raise InputError(f"{name}: expected a range in [0, 1), got {value}")
        self.gamma, self.gain, self.brightness = float(gamma), float(gain), float(brightness)
        self.colour = float(colour)
        self.generator = generator

    def __call__(self, sample: Sample) -> Sample:
        generator = generator_for(self.generator)
        u = torch.rand(3, generator=generator, dtype=torch.float64) * 2 - 1
        gamma = 1.0 + self.gamma * float(u[0])
        gain = 1.0 + self.gain * float(u[1])
        shift = self.brightness * float(u[2])
        balance = None
        if self.colour > 0:
            balance = 1.0 + self.colour * (torch.rand(3, 1, 1, generator=generator) * 2 - 1)
        out = dict(sample)
        for key in ("left", "right"):
            image = photometric(sample[key], gamma, gain, shift)
            out[key] = image if balance is None else (image * balance).clamp(0.0, 1.0)
        return out  # type: ignore[return-value]

    def __repr__(self) -> str:
        return (f"PhotometricAugment(gamma={self.gamma}, gain={self.gain}, "
                f"brightness={self.brightness}, colour={self.colour})")


def flip_views(sample: Sample) -> Sample:
    """The pair mirrored left to right with its views swapped: a new rectified pair.

    The new left image is the mirrored right one and the new right image the mirrored left
    one; so is every per-view map (``X_left`` <-> ``X_right``, each mirrored). A point at
    column ``u`` of the old left view with disparity ``D`` is at ``u - D`` in the old right
    view; mirrored (``u -> W - 1 - u``) it is at ``W - 1 - u + D`` in the new left view and
    ``W - 1 - u`` in the new right one: disparities keep their (positive) values, and
    ``focal``, ``baseline`` and ``doffs`` stay as they are. A view map with no counterpart (``gt_left``
    of a dataset without ``gt_right``) is forward-warped to the other view first
    (:func:`lsn.data.geometry.forward_warp_disparity`, holes 0) if it is a disparity;
    any other one is an error, naming it.
    """
    out = {}
    for key, value in sample.items():
        if key in ("left", "right"):
            out["right" if key == "left" else "left"] = sample[key].flip(-1)
            continue
        side = "left" if key.endswith("_left") else "right" if key.endswith("_right") else None
        if side is None or not isinstance(value, Tensor):
            out[key] = value
            continue
        other = "right" if side == "left" else "left"
        twin = key[: -len(side)] + other
        if twin not in sample:
            if key not in DISPARITY_KEYS:
                raise InputKeyError(f"sample: {key!r} has no {twin!r}: a flip cannot make the "
                                    "other view's map")
            out[key] = forward_warp_disparity(
                value, "left_to_right" if side == "left" else "right_to_left").flip(-1)
        out[twin] = value.flip(-1)
    return out  # type: ignore[return-value]


class RandomFlip:
    """:func:`flip_views` with probability ``p`` (0.5): the views swapped and mirrored.

    Pairs whose scenes lean one way (traffic on one side of the road, a camera mounted off
    centre) then come in both orientations. ``generator``: as :class:`RandomCrop`'s.
    """

    def __init__(self, p: float = 0.5, generator: torch.Generator | None = None):
        if not 0 <= p <= 1:
            raise InputError(f"p: expected a probability in [0, 1], got {p}")
        self.p = float(p)
        self.generator = generator

    def __call__(self, sample: Sample) -> Sample:
        draw = float(torch.rand(1, generator=generator_for(self.generator), dtype=torch.float64))
        return flip_views(sample) if draw < self.p else sample

    def __repr__(self) -> str:
        return f"RandomFlip(p={self.p})"


class Superpixels:
    """SLIC superpixels of both views (``segments_left``, ``segments_right``), computed once.

    ``skimage.segmentation.slic(image, n_segments, compactness, start_label=0,
    channel_axis=-1)`` through :func:`lsn.data.segments.superpixels`. Results are cached
    (:class:`lsn.data.cache.ArrayCache`: the ``max_cached`` most recent views in memory and,
    with ``cache_dir``, all of them on disk, shared by DataLoader workers and runs). The key
    is the sample's name, the view, the SLIC settings and the image itself, so a changed
    image is never served stale labels. Put this transform before crops and photometric
    changes: it then runs once per frame, and :class:`RandomCrop` crops and renumbers the
    labels.
    """

    def __init__(self, n_segments: int = 1000, compactness: float = 10.0,
                 cache_dir: str | Path | None = None, max_cached: int = 1024):
        if int(n_segments) < 1:
            raise InputError(f"n_segments: expected a positive number, got {n_segments}")
        if not compactness > 0:
            raise InputError(f"compactness: expected a positive number, got {compactness}")
        self.n_segments, self.compactness = int(n_segments), float(compactness)
        self.cache = ArrayCache(cache_dir, max_cached)

    def segments(self, image: Tensor, name: str, side: str = "left") -> Tensor:
        """(H, W) int64 SLIC labels of one (3, H, W) image, from the cache when there."""
        key = digest("slic", name, side, self.n_segments, self.compactness, image)
        arrays = self.cache.get(
            key, lambda: {"labels": superpixels(image[None], self.n_segments,
                                                self.compactness)[0].numpy().astype(np.int32)},
            expect=lambda a: a.get("labels", np.empty(0)).shape == tuple(image.shape[-2:]))
        return torch.from_numpy(arrays["labels"].astype(np.int64))

    def __call__(self, sample: Sample) -> Sample:
        out = dict(sample)
        name = str(sample.get("name", ""))
        for side in ("left", "right"):
            out[f"segments_{side}"] = self.segments(sample[side], name, side)
        return out  # type: ignore[return-value]

    def __repr__(self) -> str:
        return (f"Superpixels(n_segments={self.n_segments}, compactness={self.compactness}, "
                f"cache_dir={str(self.cache.folder) if self.cache.folder else None!r})")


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
    full search range, once per frame: the maps are cached as the superpixels are, keyed by
    the frame (name, pixels, Lidar), the matcher's spec and ``max_disparity``.

    Args:
        max_disparity: the largest disparity searched, px (rounded up to a multiple of 16);
            must be narrower than the frame.
        matcher: a classical matcher's spec (a name, dict or spec of ``lsn.CLASSICAL``) or a
            matcher object: ``matcher(left, right, max_disparity) -> ClassicalDisparity``
            (cached by its ``repr``).
        cache_dir: where the maps are cached on disk; None: in memory only.
        max_cached: frames kept in memory.
    """

    def __init__(self, max_disparity: float = 192.0, matcher: object = "sgbm",
                 cache_dir: str | Path | None = None, max_cached: int = 256):
        num_disparities(max_disparity)  # a clear error now rather than at the first sample
        self.max_disparity = float(max_disparity)
        self.matcher = matcher if callable(matcher) else CLASSICAL.build(matcher)
        self.cache = ArrayCache(cache_dir, max_cached)

    def _compute(self, left: Tensor, right: Tensor, lidar_left: Tensor | None
                 ) -> dict[str, np.ndarray]:
        images = [np.ascontiguousarray(x.detach().cpu().permute(1, 2, 0).numpy())
                  for x in (left, right)]
        lidar = None if lidar_left is None else lidar_left.detach().cpu()[0].numpy()
        out = {}
        views = both_views(self.matcher, *images, self.max_disparity, lidar)
        for side, view in zip(("left", "right"), views):
            out[f"proxy_{side}"] = view.disparity.astype(np.float32)[None]
            out[f"proxy_confidence_{side}"] = view.confidence.astype(np.float32)[None]
        return out

    def views(self, left: Tensor, right: Tensor, lidar_left: Tensor | None = None,
              name: str = "") -> dict[str, Tensor]:
        """The four proxy maps of one (3, H, W) pair (guided by its (1, H, W) Lidar where the
        matcher takes one), by sample key, from the cache when there."""
        key = digest("proxy", name, repr(self.matcher), self.max_disparity, left, right,
                     lidar_left)
        shape = (1, *left.shape[-2:])
        arrays = self.cache.get(
            key, lambda: self._compute(left, right, lidar_left),
            expect=lambda a: all(a.get(k, np.empty(0)).shape == shape for k in PROXY_KEYS))
        return {k: torch.from_numpy(arrays[k]) for k in PROXY_KEYS}

    def __call__(self, sample: Sample) -> Sample:
        out = dict(sample)
        out.update(self.views(sample["left"], sample["right"], sample.get("lidar_left"),
                              str(sample.get("name", ""))))
        return out  # type: ignore[return-value]

    def __repr__(self) -> str:
        return (f"ClassicalProxy(max_disparity={self.max_disparity:g}, matcher={self.matcher!r}, "
                f"cache_dir={str(self.cache.folder) if self.cache.folder else None!r})")


class DropLidar:
    """The sample with an empty Lidar: ``lidar_left``, ``lidar_right`` all 0 (no point) and the
    outlier masks dropped; stereo alone, e.g. for a start that has never seen a Lidar (issue
    32's neutral start of the feedback-loop ablation)."""

    def __call__(self, sample: Sample) -> Sample:
        out = {k: v for k, v in sample.items() if k not in ("outliers_left", "outliers_right")}
        for key in ("lidar_left", "lidar_right"):
            out[key] = torch.zeros_like(sample[key])
        return out

    def __repr__(self) -> str:
        return "DropLidar()"


class SimulateLidar:
    """Lidar maps simulated from the sample's ground truth (:func:`lsn.data.noise.simulate_lidar`).

    Sets ``lidar_left``, ``lidar_right`` and ``outliers_left`` (and ``outliers_right`` when
    the sample has ``gt_right``) from ``gt_left``, for datasets with dense ground truth and
    no Lidar: Synthia's protocol is ``SimulateLidar("synthia")``. The camera is the sample's
    ``focal``, ``baseline`` and ``doffs`` with the principal point at the image centre.
    Optional sample keys ``reflective_left`` ((H, W) bool) and ``instances_left`` ((H, W)
    int) feed the reflective and rolling-shutter noise.

    The noise of a frame depends on ``seed`` and the frame's name only: every epoch sees the
    same Lidar, as a dataset of recorded scans would. The dataset is one sequence: a
    misalignment per sequence (the ``scanner`` preset's) is drawn from ``seed`` alone, the same
    for every frame.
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
                               instances=extra["instances_left"],
                               rig=np.random.default_rng([self.seed]))
        gt_right = sample["gt_right"].numpy()[0] if "gt_right" in sample else None
        out = dict(sample)
        out.update(lidar_maps(lidar.points, gt_left, gt_right, self.noise.tolerance))
        return out  # type: ignore[return-value]

    def __repr__(self) -> str:
        return f"SimulateLidar(noise={self.noise.model_dump()!r}, seed={self.seed})"
