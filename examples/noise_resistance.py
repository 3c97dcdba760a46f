"""Noise resistance: lsn against the depth-completion baselines as the Lidar gets noisier
(the paper's Fig. 5 and Table 5, Section 5.4, "Synthia protocol").

The paper samples 10 % of Synthia's ground-truth pixels at random as the input Lidar, adds
noise, and compares its network with the depth-completion methods SINet (Uhrig et al., 3DV
2017) and S2D (Ma & Karaman, ICRA 2018), which "have a notable performance drop" while "our
method has a consistent performance". Here, at CPU scale (``--scale cpu``, the default):

- scenes: real validation scenes with ground truth (Middlebury, ETH3D, KITTI 2015:
  :func:`lsn.data.validation.validation_scenes`; there is no Synthia here), at their own
  size (``--eval-scale`` shrinks them);
- input: 10 % of the pixels at random (seeded, the same pixels at every level) with their
  true disparity (:mod:`lsn.data.noise`, ``sampling="random"``), then rising noise: Gaussian
  noise of ``sigma`` px on every point and a share of random outliers (uniform disparities
  off the truth), level by level (``--sigmas``, ``--outliers``);
- rows: the input Lidar on its own pixels; its nearest fill (:func:`lsn.pipeline.baselines.nearest_fill`);
  SINet and S2D (:mod:`lsn.completion`), **supervised on the synthetic scenes' ground
  truth** (:func:`lsn.training.completion.train_completion`, ``--steps`` steps, noise-free
  10 % inputs); the lsn network (``lidarstereonet-lite``, the shipped weights: the
  paper's self-supervised losses, then an L1 term on the synthetic scenes' ground truth, the
  same supervision as SINet's and S2D's here) through :func:`lsn.predict`; and :func:`lsn.fuse` (the network with SGBM
  and the confidence merge);
- metrics: the paper's Abs Rel and KITTI bad-pixel ratios (:func:`lsn.metrics.evaluate`:
  off by more than 2, 3, 5 px and 5 %), over every pixel with ground truth, averaged over
  the scenes.

It writes a markdown table (``--table``, printed identically on stdout) and the figure, > 3
px against the noise level with a line per row (``--plot``, a PNG drawn with
:func:`lsn.viz.line_plot`). The paper's Fig. 5 gives no numbers in its text; its Table 5
(Synthia, noise-free) does, and they are printed beside the noise-free columns as the nearest
reference. The last line says whether the paper's ordering held: lsn's > 3 px rises less
from the lowest to the highest noise level than that of each depth-completion baseline (SINet,
S2D, nearest fill).

The baselines' training resumes from ``--out`` (a folder per network and options).
``--scale paper`` (Synthia, the full network) is not implemented, and says why: lsn ships no
network trained on Synthia and a CPU cannot train one, the paper does not state the
baselines' schedule, and its figure has no numbers to compare with.

    python examples/noise_resistance.py                      # CPU scale, about 12 minutes
    python examples/noise_resistance.py --steps 600 --out runs/noise
    python examples/noise_resistance.py --smoke              # seconds: the suite's check
"""

from __future__ import annotations

import argparse
import sys
import time
import zlib
from dataclasses import replace
from pathlib import Path
from typing import Any, Sequence

import cv2
import numpy as np
import torch

import lsn
from lsn.pipeline.baselines import nearest_fill
from lsn.training.completion import train_baseline
from lsn.data.calibration import pinhole_calibration
from lsn.data.noise import GaussianNoise, LidarNoiseSpec, Outliers, simulate_lidar_map
from lsn.files import atomic_write_bytes
from lsn.io import write_image
from lsn.metrics import evaluate
from lsn.pipeline.resize import resize_sparse_disparity
from lsn.viz import line_plot

HERE = Path(__file__).resolve().parent

SCENES = ("middlebury2001/venus", "middlebury2003/cones", "middlebury2005_2006/Baby1",
          "eth3d/terrace_2s", "kitti2012/000070_10")
"""The validation scenes of the CPU scale: indoor, outdoor and driving."""

SIGMAS = (0.0, 1.0, 2.0, 4.0)
OUTLIERS = (0.0, 0.05, 0.10, 0.20)
"""The noise levels: Gaussian sigma (px) and outlier share, level by level."""

DENSITY = 0.1
"""The share of pixels sampled as the input Lidar (the Synthia protocol's 10 %)."""

STEPS = 300
"""The baselines' training steps at CPU scale (batch 4, 128 x 256). Measured on the shared
2-core machine with another job running, one thread: SINet 0.9 s a step (4.5 min), S2D 0.5 s
(2.4 min), rendering the 256 frames 0.6 min, judging 5 scenes at 4 levels 4 min (about 12 s
a scene and level, mostly lsn.fuse and lsn.predict): 11-12 minutes in all."""

METRICS = ("abs_rel", "kitti_bad2", "kitti_bad3", "kitti_bad5")
LABELS = {"abs_rel": "Abs Rel", "kitti_bad2": "> 2 px", "kitti_bad3": "> 3 px",
          "kitti_bad5": "> 5 px"}

INPUT, NEAREST, SINET, S2D, NETWORK, FUSE = (
    "input Lidar (its own pixels)", "nearest fill", "SINet", "S2D", "lsn network", "lsn.fuse")
ROWS = (INPUT, NEAREST, SINET, S2D, NETWORK, FUSE)
BASELINES = (SINET, S2D, NEAREST)
"""The depth-completion baselines the ordering compares lsn with."""

SUPERVISION = {INPUT: "-", NEAREST: "none",
               SINET: "supervised: synthetic scenes' ground truth",
               S2D: "supervised: synthetic scenes' ground truth",
               NETWORK: "shipped lite weights: self-supervised losses + L1 on synthetic "
                        "scenes' ground truth",
               FUSE: "shipped lite weights (the same) + SGBM"}

PAPER = {  # Table 5 (Synthia, 10 % samples): Abs Rel, > 2 px, > 3 px, > 5 px, as printed
    "SPS-ST": ("0.0475", "0.0980", "0.0879", "0.0713"),
    "S2D": ("0.0864", "0.5287", "0.4414", "0.270"),
    "SINet": ("0.0290", "0.0642", "0.0472", "0.0283"),
    "Our method": ("0.0334", "0.0446", "0.0373", "0.0299"),
}
PAPER_ROW = {SINET: "SINet", S2D: "S2D", NETWORK: "Our method"}
"""Our row -> the paper's row printed beside it."""


# -- the input ------------------------------------------------------------------------------
def level_label(sigma: float, outliers: float) -> str:
    return f"{sigma:g} px, {outliers:.0%}"


def noisy_lidar(scene: Any, sigma: float, outliers: float, seed: int) -> np.ndarray:
    """The scene's input Lidar at one noise level: :data:`DENSITY` of the pixels at random
    (the same pixels at every level: the pattern is the generator's first draw), their true
    disparity with Gaussian noise of ``sigma`` px and a share ``outliers`` of random
    outliers; (H, W) float32 px, 0 = no point."""
    height, width = scene.gt.shape
    camera = pinhole_calibration(scene.focal, scene.baseline, ((width - 1) / 2, (height - 1) / 2),
                                 doffs=scene.doffs)
    spec = LidarNoiseSpec(sampling="random", density=DENSITY,
                          gaussian=GaussianNoise(sigma=sigma), outliers=Outliers(fraction=outliers))
    rng = np.random.default_rng(np.random.SeedSequence(
        [int(seed), zlib.crc32(("noise_resistance/" + scene.name).encode())]))
    lidar, _ = simulate_lidar_map(scene.gt, camera, spec, rng)
    return lidar


def shrink(scene: Any, scale: float) -> Any:
    """The scene at ``scale`` times its size: images by area averaging, the ground truth's
    points moved (:func:`lsn.pipeline.resize.resize_sparse_disparity`, values times the ratio)."""
    if scale == 1:
        return scene
    height, width = scene.gt.shape
    h, w = max(round(height * scale), 16), max(round(width * scale), 32)
    image = [cv2.resize(x, (w, h), interpolation=cv2.INTER_AREA) for x in (scene.left, scene.right)]
    gt = resize_sparse_disparity(torch.from_numpy(scene.gt)[None], (h, w))[0].numpy()
    return replace(scene, left=image[0], right=image[1], gt=gt.astype(np.float32),
                   lidar_left=np.zeros_like(gt, dtype=np.float32), lidar_wrong=None,
                   focal=scene.focal * w / width, doffs=scene.doffs * w / width)


# -- the rows -------------------------------------------------------------------------------
def completion_row(net: torch.nn.Module, scene: Any, lidar: np.ndarray) -> np.ndarray:
    """A completion network's dense disparity of the scene, px (clamped to > 0: every
    pixel is a prediction)."""
    image = torch.from_numpy(scene.left).permute(2, 0, 1)[None].float() / 255.0
    with torch.no_grad():
        out = net(image, torch.from_numpy(lidar)[None, None])
    return out[0, 0].clamp_min(1e-3).numpy()


def predictions(scene: Any, lidar: np.ndarray, nets: dict[str, torch.nn.Module]
                ) -> dict[str, np.ndarray]:
    """Every row's disparity of one scene at one noise level."""
    out = {INPUT: lidar, NEAREST: nearest_fill(lidar)}
    for name in (SINET, S2D):
        out[name] = completion_row(nets[name], scene, lidar)
    out[NETWORK] = lsn.predict(nets[NETWORK], scene.left, scene.right, lidar)[0, 0].numpy()
    out[FUSE] = lsn.fuse(scene.left, scene.right, lidar, model=nets[NETWORK], progress=False)
    return out


def judge(scenes: Sequence[Any], levels: Sequence[tuple[float, float]],
          nets: dict[str, torch.nn.Module], seed: int) -> dict[str, list[dict[str, float]]]:
    """row -> one ``{metric: mean over the scenes}`` per level."""
    results: dict[str, list[dict[str, float]]] = {row: [] for row in ROWS}
    for sigma, outliers in levels:
        per_scene: dict[str, list[dict[str, float]]] = {row: [] for row in ROWS}
        for scene in scenes:
            start = time.perf_counter()
            lidar = noisy_lidar(scene, sigma, outliers, seed)
            for row, pred in predictions(scene, lidar, nets).items():
                per_scene[row].append(evaluate(pred, scene.gt, focal=scene.focal,
                                               baseline=scene.baseline, doffs=scene.doffs))
            print(f"{level_label(sigma, outliers)} {scene.name}: "
                  + ", ".join(f"{r} {per_scene[r][-1]['kitti_bad3']:.4f}" for r in ROWS)
                  + f" ({time.perf_counter() - start:.1f} s)", file=sys.stderr, flush=True)
        for row in ROWS:
            results[row].append({m: float(np.nanmean([s[m] for s in per_scene[row]]))
                                 for m in METRICS})
    return results


# -- the baselines' training ----------------------------------------------------------------
def trained_baselines(steps: int, out: Path, *, size: tuple[int, int], batch: int, frames: int,
                      seed: int, progress: bool) -> tuple[dict[str, torch.nn.Module], float]:
    """SINet and S2D trained (or resumed) on the synthetic scenes' ground truth
    (:func:`lsn.training.completion.train_baseline`, the Synthia protocol's noise-free 10 %
    inputs), and the seconds it took."""
    start = time.perf_counter()
    nets = {row: train_baseline(name, steps, out, size=size, batch=batch, frames=frames,
                                seed=seed, progress=progress)
            for row, name in ((SINET, "sinet"), (S2D, "s2d"))}
    return nets, time.perf_counter() - start


# -- reporting -------------------------------------------------------------------------------
def table(results: dict[str, list[dict[str, float]]], levels: Sequence[tuple[float, float]],
          caption: str) -> str:
    """The markdown table: a line per row (and the paper's SPS-ST), > 3 px and Abs Rel at
    every level, our other noise-free figures, and the paper's noise-free Synthia figures."""
    labels = [level_label(*level) for level in levels]
    head = (["method", "supervision"] + [f"> 3 px @ {x}" for x in labels]
            + [f"Abs Rel @ {x}" for x in labels]
            + [f"> 2 px @ {labels[0]}", f"> 5 px @ {labels[0]}"]
            + [f"paper {LABELS[m]}" for m in METRICS])
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for row in ROWS:
        ours = [f"{v['kitti_bad3']:.4f}" for v in results[row]]
        ours += [f"{v['abs_rel']:.4f}" for v in results[row]]
        ours += [f"{results[row][0][m]:.4f}" for m in ("kitti_bad2", "kitti_bad5")]
        paper = list(PAPER[PAPER_ROW[row]]) if row in PAPER_ROW else ["-"] * 4
        lines.append("| " + " | ".join([row, SUPERVISION[row]] + ours + paper) + " |")
    lines.append("| " + " | ".join(["SPS-ST (paper only)", "-"] + ["-"] * (2 * len(levels) + 2)
                                   + list(PAPER["SPS-ST"])) + " |")
    return "\n".join(lines) + "\n\n" + caption


def ordering(results: dict[str, list[dict[str, float]]], metric: str = "kitti_bad3") -> str:
    """One line: whether lsn's ``metric`` rises less from the lowest to the highest noise
    level than each depth-completion baseline's (the paper's "consistent performance while
    the others have a notable performance drop"), with every row's two values."""
    rise = {row: values[-1][metric] - values[0][metric] for row, values in results.items()}
    failing = [b for b in BASELINES if not rise[NETWORK] < rise[b]]
    fuse = all(rise[FUSE] < rise[b] for b in BASELINES)

    def span(row: str) -> str:
        return (f"{row} {results[row][0][metric]:.4f} -> {results[row][-1][metric]:.4f} "
                f"({rise[row]:+.4f})")

    verdict = ("held" if not failing
               else f"did not hold ({', '.join(failing)} rose no more than lsn)")
    return (f"The paper's ordering (lsn's {LABELS[metric]} rises less from the lowest to the "
            f"highest noise level than each depth-completion baseline's: "
            f"{', '.join(BASELINES)}) {verdict} at this scale ({LABELS[metric]}, lowest -> "
            f"highest level: {', '.join(span(r) for r in (NETWORK,) + BASELINES)}; "
            f"{span(FUSE)}, {'also' if fuse else 'not'} below every baseline's rise).")


def plot(results: dict[str, list[dict[str, float]]], levels: Sequence[tuple[float, float]],
         path: Path) -> None:
    picture = line_plot({row: [v["kitti_bad3"] for v in results[row]] for row in ROWS},
                        [level_label(*level) for level in levels],
                        title="Noise resistance: > 3 px as the input Lidar gets noisier",
                        x_title="Gaussian noise sigma, outlier share (10% random input)",
                        y_title="> 3 px (share of pixels)")
    write_image(path, picture)


# -- the command line ------------------------------------------------------------------------
def parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scale", choices=("cpu", "paper"), default="cpu")
    parser.add_argument("--root", default=None,
                        help="CPU scale: the shared data folder (default: found); paper scale: "
                        "a Synthia folder")
    parser.add_argument("--smoke", action="store_true",
                        help="2 training steps of each baseline, 1 small scene, 2 noise levels")
    parser.add_argument("--steps", type=int, default=None,
                        help=f"training steps of each baseline (default {STEPS}; smoke: 2)")
    parser.add_argument("--scenes", nargs="+", default=None,
                        help=f"validation scenes (default: {' '.join(SCENES)})")
    parser.add_argument("--eval-scale", type=float, default=None,
                        help="judge the scenes at this times their size (default 1; smoke 0.25)")
    parser.add_argument("--sigmas", type=float, nargs="+", default=None,
                        help=f"Gaussian noise per level, px (default {SIGMAS})")
    parser.add_argument("--outliers", type=float, nargs="+", default=None,
                        help=f"outlier share per level (default {OUTLIERS})")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads (default 1: on a shared 2-core machine two threads "
                        "ran 2-7x slower than one)")
    parser.add_argument("--out", default=str(HERE.parent / "runs" / "noise_resistance"),
                        help="the baselines' training checkpoints, resumed (default: "
                        "runs/noise_resistance)")
    parser.add_argument("--table", default=str(HERE / "results" / "noise_resistance.md"))
    parser.add_argument("--plot", default=str(HERE / "results" / "noise_resistance.png"))
    args = parser.parse_args(argv)
    if args.scale == "paper":
        parser.error(
            "--scale paper is not implemented: the paper's protocol needs the full "
            "lidarstereonet trained without labels on Synthia (lsn ships no such weights and "
            "a CPU cannot train it), and SINet and S2D trained on Synthia's ground truth for a "
            "schedule the paper does not state; the noise figure itself gives no numbers to "
            "compare with. Run --scale cpu (the same protocol on the real validation scenes)"
            + (f"; --root {args.root} is not read" if args.root else ""))
    if args.smoke:
        args.steps = 2 if args.steps is None else args.steps
        args.scenes = args.scenes or [SCENES[0]]
        args.eval_scale = 0.25 if args.eval_scale is None else args.eval_scale
        args.sigmas = args.sigmas or [SIGMAS[0], SIGMAS[-1]]
        args.outliers = args.outliers or [OUTLIERS[0], OUTLIERS[-1]]
    args.steps = STEPS if args.steps is None else args.steps
    args.scenes = args.scenes or list(SCENES)
    args.eval_scale = 1.0 if args.eval_scale is None else args.eval_scale
    args.sigmas = args.sigmas or list(SIGMAS)
    args.outliers = args.outliers or list(OUTLIERS)
    if len(args.sigmas) != len(args.outliers) or len(args.sigmas) < 2:
        parser.error(f"--sigmas and --outliers: expected two or more levels, as many of each; "
                     f"got {len(args.sigmas)} and {len(args.outliers)}")
    if not 0 < args.eval_scale <= 1:
        parser.error(f"--eval-scale: expected a number in (0, 1], got {args.eval_scale}")
    if args.steps < 0:
        parser.error(f"--steps: expected a number >= 0, got {args.steps}")
    return args


def main(argv: list[str] | None = None) -> str:
    args = parse(argv)
    torch.set_num_threads(args.threads)
    start = time.perf_counter()
    from lsn.data.validation import validation_scenes

    scenes = [shrink(s, args.eval_scale)
              for s in validation_scenes(args.root, names=args.scenes, lines=(64,),
                                         seed=args.seed)]
    size, batch, frames = ((64, 128), 2, 4) if args.smoke else ((128, 256), 4, 256)
    nets, trained = trained_baselines(args.steps, Path(args.out), size=size, batch=batch,
                                      frames=frames, seed=args.seed, progress=not args.smoke)
    nets[NETWORK] = lsn.create_model("lidarstereonet-lite", pretrained=True)
    levels = list(zip(args.sigmas, args.outliers))
    results = judge(scenes, levels, nets, args.seed)
    command = "python examples/noise_resistance.py" + "".join(
        f" {a}" for a in (sys.argv[1:] if argv is None else argv))
    caption = (
        f"Made by `{command}`: CPU scale, {len(scenes)} real validation scene(s) "
        f"({', '.join(s.name.split('@')[0] for s in scenes)}) at {args.eval_scale:g}x size; "
        f"input Lidar {DENSITY:.0%} of the pixels at random (seed {args.seed}), then Gaussian "
        f"noise (sigma px) and random outliers (share of the points) per level; metrics over "
        f"every pixel with ground truth, mean over the scenes (the input Lidar row: its own "
        f"pixels only). SINet and S2D are supervised methods, supervised on the synthetic "
        f"scenes' ground truth (trained here: {args.steps} steps, batch {batch}, "
        f"{size[0]}x{size[1]}, a pool of {frames} frames, noise-free {DENSITY:.0%} inputs; "
        f"{trained:.0f} s); so is lsn's network in part (the shipped lidarstereonet-lite "
        f"weights: 400 steps of the paper's self-supervised losses, then 1,400 that add an L1 "
        f"term on the synthetic scenes' ground truth, docs/weights.md; no adaptation). The paper's columns are its Table 5 (Synthia, noise-free), the nearest "
        f"reference to the {level_label(*levels[0])} columns; its noise figure (Fig. 5) gives "
        f"no numbers in the text. Whole run: {time.perf_counter() - start:.0f} s.\n\n"
        + ordering(results))
    text = table(results, levels, caption)
    atomic_write_bytes(Path(args.table), (text + "\n").encode())
    plot(results, levels, Path(args.plot))
    print(text)
    return text


if __name__ == "__main__":
    main()
