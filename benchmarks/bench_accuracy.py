"""Accuracy on real scenes: lsn against the classical pipeline (issue 11).

For every scene of the real validation set (:func:`lsn.data.validation.validation_scenes`:
Middlebury 2001-2006, ETH3D and KITTI 2012/2015 with a Lidar simulated from their ground
truth at 64 and 16 lines, and two KITTI object frames with their real scans, whole beams
held out and judged) it prints bad-2, bad-3 and EPE over every judged pixel, and the
seconds each row took, for:

- ``nearest fill``: the Lidar alone, densified by nearest-neighbour interpolation;
- ``SGBM``: OpenCV's SGBM (REFERENCE.md's settings, OpenCV's own left-right check), its
  holes filled from the background side;
- ``SGBM, left-right checked``: the same with lsn's stricter check of both views
  (:mod:`lsn.classical.sgbm`), holes filled likewise: what lsn's stereo-only path builds on;
- ``SGBM + Lidar fill``: SGBM where valid, the nearest Lidar point elsewhere;
- ``census SGM``: census + semi-global matching (:mod:`lsn.classical.census_sgm`, no
  Lidar), holes filled from the background side;
- ``census SGM guided + Lidar fill`` and ``census SGM guided, holes filled``: the same with
  its cost guided by the Lidar (Poggi et al., CVPR 2019), the nearest Lidar point in its
  holes, or the background fill (the stronger of the two on the validation scenes: the
  strongest classical fusion);
- ``VPP + SGBM + Lidar fill``, ``VPP + guided census SGM + Lidar fill`` and ``VPP + guided
  census SGM, holes filled``: those matchers on the pair painted with virtual patterns at
  the Lidar's points (Bartolomei et al., ICCV 2023, ``benchmarks/vpp.py``: a peer's method,
  patent pending, not in lsn);
- ``lsn stereo-only``: :func:`lsn.fuse` without the Lidar;
- ``lsn network``: the fusion network alone (the shipped weights, the range from the
  data, no adaptation, no merge);
- ``lsn.fuse``: :func:`lsn.fuse` at its defaults;
- ``lsn.fuse + N steps``: with ``--adapt N`` (optional: slow);

and, on the Lidar's own pixels (``@lidar`` columns): the raw input Lidar against
``lsn.fuse``. The mean over the scenes ends the table, with the ratios of the issue's
targets.

    python benchmarks/bench_accuracy.py --out docs/accuracy.md
    python benchmarks/bench_accuracy.py --scenes cones venus --adapt 8
    python benchmarks/bench_accuracy.py --synthetic 2 --size 64 128   # no shared data needed
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

import lsn
import vpp  # beside this script: the peer's virtual patterns
from lsn.pipeline.baselines import fill_holes, nearest_fill, sgbm_lidar_fill
from lsn.classical.census_sgm import census_sgm
from lsn.classical.sgbm import sgbm
from lsn.pipeline.disparity_range import choose_range
from lsn.io import to_uint8

COLUMNS = ("bad2", "bad3", "epe", "seconds")
LIDAR_COLUMNS = ("lidar bad3 @lidar", "fuse bad3 @lidar")
CLASSICAL_ROWS = ("nearest fill", "SGBM", "SGBM, left-right checked", "SGBM + Lidar fill",
                  "census SGM", "census SGM guided + Lidar fill", "census SGM guided, holes filled",
                  "VPP + SGBM + Lidar fill", "VPP + guided census SGM + Lidar fill",
                  "VPP + guided census SGM, holes filled")
"""Every row without a network: the "best classical row" is the best of these."""


def scores(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None) -> dict[str, float]:
    """bad-2, bad-3 (share of judged pixels off by more than 2 / 3 px) and EPE (px) of
    ``pred`` over the pixels where ``gt > 0`` (and ``mask``)."""
    judged = gt > 0 if mask is None else (gt > 0) & mask
    if not judged.any():
        return {"bad2": float("nan"), "bad3": float("nan"), "epe": float("nan")}
    error = np.abs(pred[judged] - gt[judged])
    return {"bad2": float((error > 2).mean()), "bad3": float((error > 3).mean()),
            "epe": float(error.mean())}


def _timed(fn: Callable[[], np.ndarray]) -> tuple[np.ndarray, float]:
    start = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - start


def run_scene(scene: Any, adapt: int, progress: bool = False) -> dict[str, dict[str, float]]:
    """Every row for one scene: row -> ``COLUMNS`` (plus the ``@lidar`` figures)."""
    left, right, lidar, gt = scene.left, scene.right, scene.lidar_left, scene.gt
    has_lidar = bool((lidar > 0).any())
    rows: dict[str, dict[str, float]] = {}

    def add(name: str, fn: Callable[[], np.ndarray]) -> np.ndarray:
        pred, seconds = _timed(fn)
        rows[name] = {**scores(pred, gt), "seconds": seconds}
        return pred

    def classical(lr_check: bool = False, census: bool = False, guided: bool = False,
                  patterns: bool = False) -> Any:  # run by each row that needs it: a row's
        d = choose_range(16, gt.shape, lidar=lidar if has_lidar else None, left=left,  # seconds
                         right=right).max_disparity                       # are its whole cost
        pair = vpp.virtual_patterns(left, right, lidar) if patterns else (left, right)
        if census:
            return census_sgm(*pair, max_disparity=d, lidar_left=lidar if guided else None)
        return sgbm(*pair, max_disparity=d, lr_check=lr_check)

    add("nearest fill", lambda: nearest_fill(lidar))
    add("SGBM", lambda: fill_holes(classical().disparity))
    add("SGBM, left-right checked", lambda: fill_holes(classical(lr_check=True).disparity))
    add("SGBM + Lidar fill", lambda: sgbm_lidar_fill(classical(), lidar))
    add("census SGM", lambda: fill_holes(classical(census=True).disparity))
    add("census SGM guided + Lidar fill",
        lambda: sgbm_lidar_fill(classical(census=True, guided=True), lidar))
    add("census SGM guided, holes filled",
        lambda: fill_holes(classical(census=True, guided=True).disparity))
    add("VPP + SGBM + Lidar fill",
        lambda: sgbm_lidar_fill(classical(lr_check=True, patterns=True), lidar))
    add("VPP + guided census SGM + Lidar fill",
        lambda: sgbm_lidar_fill(classical(census=True, guided=True, patterns=True), lidar))
    add("VPP + guided census SGM, holes filled",
        lambda: fill_holes(classical(census=True, guided=True, patterns=True).disparity))
    add("lsn stereo-only", lambda: lsn.fuse(left, right, None, progress=False))
    add("lsn network", lambda: lsn.fuse(left, right, lidar, classical=None, return_details=True,
                                       progress=False).network)
    fused = add("lsn.fuse", lambda: lsn.fuse(left, right, lidar, progress=False))
    if adapt:
        add(f"lsn.fuse + {adapt} steps", lambda: lsn.fuse(left, right, lidar,
                                                          adapt_steps=adapt,
                                                          progress=progress))
    if has_lidar:
        on_lidar = lidar > 0
        rows["lsn.fuse"]["lidar bad3 @lidar"] = scores(lidar, gt, on_lidar)["bad3"]
        rows["lsn.fuse"]["fuse bad3 @lidar"] = scores(fused, gt, on_lidar)["bad3"]
    return rows


def _mean(values: list[float]) -> float:
    finite = [v for v in values if np.isfinite(v)]
    return float(np.mean(finite)) if finite else float("nan")


def _cell(value: float, form: str) -> str:
    """A table cell; ``n/a`` where nothing was judged (held-out beams share no pixel with
    the input Lidar)."""
    return form.format(value) if np.isfinite(value) else "n/a"


def table(results: dict[str, dict[str, dict[str, float]]]) -> str:
    """The markdown table: a line per scene and row, then the means and the targets."""
    names = list(next(iter(results.values())))
    lines = ["| scene | row | " + " | ".join(COLUMNS) + " | " + " | ".join(LIDAR_COLUMNS)
             + " |", "|" + " --- |" * (2 + len(COLUMNS) + len(LIDAR_COLUMNS))]

    def line(scene: str, row: str, values: dict[str, float]) -> str:
        cells = [_cell(values[c], "{:.2f}" if c == "seconds" else "{:.4f}") for c in COLUMNS]
        cells += [_cell(values[c], "{:.4f}") if c in values else "" for c in LIDAR_COLUMNS]
        return f"| {scene} | {row} | " + " | ".join(cells) + " |"

    for scene, rows in results.items():
        for row, values in rows.items():
            lines.append(line(scene, row, values))
    means = {row: {c: _mean([r[row][c] for r in results.values() if c in r[row]])
                   for c in COLUMNS + LIDAR_COLUMNS
                   if any(c in r[row] for r in results.values())} for row in names}
    for row in names:
        lines.append(line(f"**mean of {len(results)}**", row, means[row]))
    best = min(CLASSICAL_ROWS, key=lambda r: means[r]["bad3"])
    fuse, stereo = means["lsn.fuse"], means["lsn stereo-only"]
    lines += ["", f"- lsn.fuse / best classical row ({best}), mean bad-3: "
              f"{fuse['bad3'] / means[best]['bad3']:.2f}x (target <= 0.7x, goal 0.5x)",
              f"- lsn stereo-only / SGBM (holes filled), mean bad-3: "
              f"{stereo['bad3'] / means['SGBM']['bad3']:.2f}x (target <= 1x); / the "
              f"left-right checked SGBM: "
              f"{stereo['bad3'] / means['SGBM, left-right checked']['bad3']:.2f}x; / census "
              f"SGM: {stereo['bad3'] / means['census SGM']['bad3']:.2f}x (target <= 1x)",
              f"- census SGM / the left-right checked SGBM, mean bad-3: "
              f"{means['census SGM']['bad3'] / means['SGBM, left-right checked']['bad3']:.2f}x "
              "(target <= 1x)"]
    if "fuse bad3 @lidar" in fuse:
        lines.append(f"- at the Lidar's pixels, lsn.fuse / raw Lidar, mean bad-3: "
                     f"{fuse['fuse bad3 @lidar'] / fuse['lidar bad3 @lidar']:.2f}x "
                     "(target <= 0.5x)")
    lines.append(f"- lsn.fuse seconds per scene: mean {fuse['seconds']:.1f}, max "
                 f"{max(r['lsn.fuse']['seconds'] for r in results.values()):.1f}")
    return "\n".join(lines)


def synthetic_scenes(count: int, size: tuple[int, int]) -> list[Any]:
    """``count`` scenes from the synthetic generator, in the validation scenes' form (for a
    run without the shared data)."""
    from lsn.data.synthetic import SyntheticScenes
    from lsn.data.validation import ValidationScene

    frames = SyntheticScenes(length=count, size=size, max_disparity=size[1] / 4, seed=99,
                             noise="realistic")
    scenes = []
    for i in range(count):
        s = frames[i]
        image = [to_uint8(s[k], k) for k in ("left", "right")]
        scenes.append(ValidationScene(
            name=f"synthetic/{i}", left=image[0], right=image[1],
            lidar_left=s["lidar_left"][0].numpy(), gt=s["gt_left"][0].numpy(),
            focal=float(s["focal"]), baseline=float(s["baseline"]), doffs=0.0, lines=64,
            lidar_wrong=s["outliers_left"][0].numpy()))
    return scenes


def main(argv: list[str] | None = None) -> str:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", nargs="+", default=None,
                        help="only scenes whose name contains one of these")
    parser.add_argument("--adapt", type=int, default=0,
                        help="also run lsn.fuse with this many adaptation steps")
    parser.add_argument("--synthetic", type=int, default=0,
                        help="instead of the real scenes: this many synthetic ones")
    parser.add_argument("--size", type=int, nargs=2, default=(96, 192),
                        help="size of the synthetic scenes")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", default=None, help="also write the table to this file")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    if args.synthetic:
        scenes = synthetic_scenes(args.synthetic, tuple(args.size))
    else:
        from lsn.data.validation import validation_scenes

        scenes = validation_scenes()
    if args.scenes:
        scenes = [s for s in scenes if any(k in s.name for k in args.scenes)]
    results = {}
    for scene in scenes:
        results[scene.name] = run_scene(scene, args.adapt)
        row = results[scene.name]
        print(f"{scene.name}: " + ", ".join(f"{k} {v['bad3']:.4f}" for k, v in row.items()),
              file=sys.stderr, flush=True)
    text = table(results)
    command = "python benchmarks/bench_accuracy.py " + " ".join(
        sys.argv[1:] if argv is None else argv)
    print(text)
    if args.out:
        from lsn.files import atomic_write_bytes

        atomic_write_bytes(Path(args.out), (f"Made by `{command}`\n\n" + text + "\n").encode())
    return text


if __name__ == "__main__":
    main()
