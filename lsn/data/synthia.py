"""SYNTHIA video sequences (SYNTHIA-SEQS): rendered stereo driving with dense depth.

The paper's Table 5 uses Synthia: dense ground truth from the rendered depth, and sparse
inputs made by sampling 10 % of the pixels and adding noise. This loader yields the pairs
and the ground truth; the Lidar maps are empty, to be simulated from the ground truth by a
transform (``lsn.data.noise``).

Layout of one sequence::

    SYNTHIA-SEQS-01-SPRING/RGB/Stereo_Left/Omni_F/000000.png
    SYNTHIA-SEQS-01-SPRING/RGB/Stereo_Right/Omni_F/000000.png
    SYNTHIA-SEQS-01-SPRING/Depth/Stereo_Left/Omni_F/000000.png
    SYNTHIA-SEQS-01-SPRING/Depth/Stereo_Right/Omni_F/000000.png
    SYNTHIA-SEQS-01-SPRING/CameraParams/intrinsics.txt   (focal, cx, cy; optional)

Depth encoding: a 16-bit PNG whose first channel is the depth in centimetres (the three
channels are equal), 0 = no depth. Disparity is ``D = B f / d`` with the virtual rig's
focal length (532.740352 px, from ``intrinsics.txt`` when present) and baseline (0.8 m).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

import numpy as np
import torch

from lsn.data.geometry import depth_to_disparity
from lsn.data.sample import Sample, StereoDataset, make_sample, no_frames_error
from lsn.errors import InputError
from lsn.io import read_image, read_raw_image
from lsn.config.registries import DATASETS

PathLike = str | os.PathLike

SYNTHIA_FOCAL = 532.740352
SYNTHIA_BASELINE = 0.8
#: Depth PNG units per metre (centimetres).
SYNTHIA_DEPTH_SCALE = 100.0
CAMERAS = ("Omni_F", "Omni_B", "Omni_L", "Omni_R")


def read_synthia_depth(path: PathLike, scale: float = SYNTHIA_DEPTH_SCALE) -> np.ndarray:
    """A SYNTHIA depth PNG as float32 ``(H, W)`` metres (first channel / ``scale``), 0 = none."""
    raw = read_raw_image(path)
    if raw.dtype != np.uint16:
        raise InputError(f"{str(path)!r}: expected a 16-bit SYNTHIA depth PNG, got {raw.dtype}")
    first = raw if raw.ndim == 2 else raw[..., 0]
    return (first.astype(np.float32) / np.float32(scale)).astype(np.float32)


def read_synthia_focal(sequence: PathLike) -> float | None:
    """The focal length in ``CameraParams/intrinsics.txt`` (its first number), if present."""
    path = Path(sequence) / "CameraParams" / "intrinsics.txt"
    if not path.is_file():
        return None
    numbers = path.read_text().split()
    if not numbers:
        raise InputError(f"{str(path)!r}: expected the focal length as its first number, got "
                         "an empty file")
    return float(numbers[0])


@dataclass(frozen=True)
class SynthiaFrame:
    """One rendered stereo frame."""

    name: str
    left: Path
    right: Path
    depth_left: Path | None
    depth_right: Path | None
    focal: float


@DATASETS.register_as("synthia")
class Synthia(StereoDataset):
    """SYNTHIA-SEQS sequences: stereo pairs with ground truth for both views.

    Args:
        root: one sequence folder (``SYNTHIA-SEQS-01-SPRING``) or a folder of them.
        sequences: sequence folder names to use (all found by default).
        camera: which of the four stereo rigs: ``Omni_F`` (front), ``Omni_B``, ``Omni_L``,
            ``Omni_R``.
        focal: focal length in px; by default each sequence's ``intrinsics.txt``, else
            ``SYNTHIA_FOCAL``.
        baseline: metres.
        depth_scale: depth PNG units per metre.

    Names are ``<sequence>/<camera>/<frame>``.
    """

    def __init__(self, root: PathLike, *, sequences: Iterable[str] | None = None,
                 camera: str = "Omni_F", focal: float | None = None,
                 baseline: float = SYNTHIA_BASELINE, depth_scale: float = SYNTHIA_DEPTH_SCALE,
                 transform: Callable[[Sample], Sample] | None = None):
        super().__init__(transform)
        if camera not in CAMERAS:
            raise InputError(f"camera: expected one of {CAMERAS}, got {camera!r}")
        if not (baseline > 0 and depth_scale > 0 and (focal is None or focal > 0)):
            raise InputError(f"focal, baseline, depth_scale: expected positive numbers, got "
                             f"{focal}, {baseline}, {depth_scale}")
        self.baseline, self.depth_scale = float(baseline), float(depth_scale)
        root = Path(root)
        found = [root] if (root / "RGB").is_dir() else (
            sorted(p for p in root.iterdir() if (p / "RGB").is_dir()) if root.is_dir() else [])
        wanted = None if sequences is None else set(sequences)
        for sequence in found:
            if wanted is not None and sequence.name not in wanted:
                continue
            seq_focal = focal if focal is not None else (read_synthia_focal(sequence)
                                                         or SYNTHIA_FOCAL)
            rgb, depth = sequence / "RGB", sequence / "Depth"
            lefts = sorted((rgb / "Stereo_Left" / camera).glob("*.png")) \
                if (rgb / "Stereo_Left" / camera).is_dir() else []
            for left in lefts:
                right = rgb / "Stereo_Right" / camera / left.name
                if not right.is_file():
                    continue
                depth_left = depth / "Stereo_Left" / camera / left.name
                depth_right = depth / "Stereo_Right" / camera / left.name
                self.frames.append(SynthiaFrame(
                    f"{sequence.name}/{camera}/{left.stem}", left, right,
                    depth_left if depth_left.is_file() else None,
                    depth_right if depth_right.is_file() else None, float(seq_focal)))
        if not self.frames:
            raise no_frames_error("Synthia", root, f"<sequence>/RGB/Stereo_Left/{camera}/*.png "
                                  f"and RGB/Stereo_Right/{camera}/*.png")

    def load(self, index: int) -> Sample:
        frame = self.frames[index]

        def disparity(path: Path | None):
            if path is None:
                return None
            depth = torch.from_numpy(read_synthia_depth(path, self.depth_scale))
            return depth_to_disparity(depth, frame.focal, self.baseline)

        return make_sample(
            left=read_image(frame.left), right=read_image(frame.right), focal=frame.focal,
            baseline=self.baseline, name=frame.name, gt_left=disparity(frame.depth_left),
            gt_right=disparity(frame.depth_right))
