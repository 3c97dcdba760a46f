"""Does lsn's confidence rank its errors? Sparsification curves on the real validation scenes.

For every scene of the validation set (:func:`lsn.data.validation.validation_scenes`) it runs
:func:`lsn.fuse` at its defaults with ``return_details=True`` and, for each confidence below,
removes the least confident judged pixels first (0, 5, ..., 95 %) and follows the bad-3 of
the rest (:func:`lsn.metrics.sparsification`):

- ``network spread``: the network's own c_net = exp(-sigma / SPREAD_SCALE) alone;
- ``+ Lidar``: blended with the agreement of the Lidar points the Verify pass kept;
- ``+ classical``: blended with the agreement of the pixels the classical matcher (the
  guided census SGM) kept;
- ``lsn.fuse`` (both: what ``FuseResult.confidence`` is);
- ``oracle``: the pixels ordered by their true error (the best any confidence can do);
- ``random``: flat at the scene's bad-3.

It prints, per scene and as the mean over scenes, each curve's area (AUC, lower is better)
and its ratio to the oracle's, and writes the mean curves as a PNG.

    python benchmarks/bench_confidence.py --out docs/confidence.md --plot docs/images/sparsification.png
    python benchmarks/bench_confidence.py --scenes venus cones --cache /tmp/conf   # reuse runs
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

import lsn
from lsn.pipeline.confidence import CLASSICAL_WEIGHT, LIDAR_WEIGHT, blend
from lsn.files import atomic_write_bytes
from lsn.metrics import SPARSIFICATION_STEPS, sparsification

VARIANTS = ("network spread", "+ Lidar", "+ classical", "lsn.fuse", "oracle", "random")


def fused_maps(scene, cache: Path | None) -> dict[str, np.ndarray]:
    """What the curves need of one scene's :func:`lsn.fuse` run (cached as .npz in ``cache``):
    the disparity, c_net, the kept Lidar, the classical matcher's kept pixels, the ground truth, seconds."""
    path = None if cache is None else cache / (scene.name.replace("/", "_") + ".npz")
    if path is not None and path.is_file():
        with np.load(path) as saved:
            return dict(saved)
    start = time.perf_counter()
    r = lsn.fuse(scene.left, scene.right, scene.lidar_left, return_details=True,
                 progress=False)
    seconds = time.perf_counter() - start
    empty = np.zeros_like(r.disparity)
    maps = {"disparity": r.disparity, "confidence": r.confidence,
            "network_confidence": r.network_confidence,
            "lidar_kept": empty if r.lidar_left is None
            else np.where(r.kept_left, r.lidar_left, 0.0).astype(np.float32),
            "classical": empty if r.classical is None
            else np.where(r.classical.valid, r.classical.disparity, 0.0).astype(np.float32),
            "gt": scene.gt.astype(np.float32), "seconds": np.float64(seconds)}
    if path is not None:
        cache.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, **maps)
    return maps


def curves(maps: dict[str, np.ndarray]) -> dict[str, tuple[np.ndarray, float]]:
    """Each variant's (curve, AUC) on the judged pixels of one scene."""
    judged = maps["gt"] > 0
    d = maps["disparity"]
    error = np.abs(d - maps["gt"])[judged]
    own = maps["network_confidence"]
    lidar = (maps["lidar_kept"], LIDAR_WEIGHT)
    classical = (maps["classical"], CLASSICAL_WEIGHT)
    confidences = {"network spread": own, "+ Lidar": blend(own, d, lidar),
                   "+ classical": blend(own, d, classical), "lsn.fuse": maps["confidence"]}
    out = {name: sparsification(error, c[judged]) for name, c in confidences.items()}
    out["oracle"] = sparsification(error, -error)
    flat = np.full(SPARSIFICATION_STEPS, float((error > 3).mean()))
    out["random"] = (flat, float(flat.mean()))
    return out


def table(results: dict[str, dict[str, tuple[np.ndarray, float]]],
          seconds: dict[str, float]) -> str:
    """The markdown table: AUC per scene and variant, then the mean and the ratios."""
    head = "| scene | bad-3 | " + " | ".join(VARIANTS) + " | s |"
    lines = [head, "|" + " --- |" * (len(VARIANTS) + 3)]
    for scene, r in results.items():
        lines.append(f"| {scene} | {r['random'][1]:.4f} | "
                     + " | ".join(f"{r[v][1]:.4f}" for v in VARIANTS)
                     + f" | {seconds[scene]:.1f} |")
    mean = {v: float(np.mean([r[v][1] for r in results.values()])) for v in VARIANTS}
    lines.append(f"| **mean of {len(results)}** | {mean['random']:.4f} | "
                 + " | ".join(f"**{mean[v]:.4f}**" for v in VARIANTS) + " | |")
    lines.append("| AUC / oracle's | | " + " | ".join(
        f"{mean[v] / mean['oracle']:.2f}x" for v in VARIANTS) + " | |")
    return "\n".join(lines) + "\n"


def plot(results: dict[str, dict[str, tuple[np.ndarray, float]]], path: Path) -> None:
    """The mean curves of every variant as a PNG."""
    from lsn.io import write_image
    from lsn.viz import line_plot

    series = {v: np.mean([r[v][0] for r in results.values()], axis=0).tolist()
              for v in VARIANTS}
    labels = [f"{100 * k // SPARSIFICATION_STEPS}%" for k in range(SPARSIFICATION_STEPS)]
    write_image(path, line_plot(series, labels, title=f"Sparsification, mean of "
                                f"{len(results)} validation scenes",
                                x_title="least confident pixels removed",
                                y_title="bad-3 of the rest"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", default=None, help="shared data folder (default: lsn's)")
    parser.add_argument("--scenes", nargs="*", default=None,
                        help="substrings of the scene names to run (default: all)")
    parser.add_argument("--cache", type=Path, default=None,
                        help="keep each scene's lsn.fuse maps here and reuse them")
    parser.add_argument("--out", type=Path, default=None, help="also write the table here")
    parser.add_argument("--plot", type=Path, default=None, help="write the mean curves here")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    from lsn.data.validation import scene_names, validation_scenes

    names = [n for n in scene_names()
             if not args.scenes or any(s in n for s in args.scenes)]
    results, seconds = {}, {}
    for scene in validation_scenes(args.root, names=names):
        maps = fused_maps(scene, args.cache)
        results[scene.name] = curves(maps)
        seconds[scene.name] = float(maps["seconds"])
        print(f"{scene.name}: " + ", ".join(f"{v} {results[scene.name][v][1]:.4f}"
                                            for v in VARIANTS), file=sys.stderr, flush=True)
    text = table(results, seconds)
    sys.stdout.write(text)
    if args.out is not None:
        atomic_write_bytes(args.out, text.encode())
    if args.plot is not None:
        plot(results, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
