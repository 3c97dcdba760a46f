"""The demo: a real stereo pair, a simulated noisy Lidar, and what fusion gains over either alone.

The pair is Middlebury 2014's motorcycle as scikit-image ships it
(``skimage.data.stereo_motorcycle()``: 500 x 741, ground-truth disparity 7-60 px). A
64-line Lidar is simulated from the ground truth (:func:`lsn.data.noise.simulate_lidar`, the
``realistic`` noise preset) with what goes wrong in a real one: it looks from its own
position (KITTI's Velodyne offset, so it sees past foreground edges), a slightly wrong
extrinsic calibration, Gaussian noise and random outliers. Then these results are compared
with the ground truth, at full resolution, on every pixel with ground truth:

- the input Lidar itself (its density and the error of its points);
- the Lidar alone densified by nearest-neighbour interpolation (no image);
- OpenCV's SGBM with its holes filled from the background side, the same with lsn's stricter
  left-right check, and SGBM with its holes filled from the Lidar; census + SGM
  (:mod:`lsn.classical.census_sgm`) alone, and guided by the Lidar with its holes filled from
  the Lidar or from the background side, the strongest classical fusion (the classical
  pipelines a fusion has to beat);
- stereo alone: :func:`lsn.fuse` without the Lidar;
- the fusion network alone, and :func:`lsn.fuse` (the network merged with the guided census
  SGM);
- :func:`lsn.fuse` on the Lidar's own pixels only, to compare with the input Lidar's row.

The shipped weights never saw this pair; the ground truth is used only to score. (The
weights were trained on synthetic scenes, partly with the generator's ground truth:
``docs/weights.md``.)
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lsn.pipeline.baselines import fill_holes, nearest_fill, sgbm_lidar_fill
from lsn.classical.census_sgm import census_sgm
from lsn.classical.sgbm import sgbm
from lsn.data.calibration import Calibration, pinhole_calibration
from lsn.data.kitti_constants import KITTI_LINES
from lsn.data.noise import simulate_lidar_map
from lsn.pipeline.disparity_range import choose_range
from lsn.files import atomic_write_bytes
from lsn.pipeline.fusion import ADAPT_SCALE, ADAPT_STEPS, MODEL, fuse
from lsn.io import write_disparity_png, write_image
from lsn.metrics import evaluate
from lsn.pretrained import SHIPPED
from lsn.viz import (add_disparity_bar, add_error_bar, add_title, colorize_disparity,
                     colorize_error, overlay_lidar, save_inspection)

# Calibration of the down-sampled pair, from scikit-image's documentation of
# ``stereo_motorcycle`` (Middlebury 2014, divided by 4).
MOTORCYCLE_FOCAL = 994.978
"""Focal length, px."""
MOTORCYCLE_PRINCIPAL_POINT = (311.193, 254.877)
"""(cx, cy) of the left camera, px."""
MOTORCYCLE_DOFFS = 31.086
"""cx_right - cx_left, px: depth is ``B f / (D + doffs)``."""
MOTORCYCLE_BASELINE = 0.193001
"""Baseline, m."""

METRICS = ("density", "bad2", "bad3", "bad5", "kitti_bad3", "epe", "abs_rel", "rmse", "delta1")
"""The columns of the demo's table (see :mod:`lsn.metrics`)."""

PICTURES = {"lidar": "input Lidar", "interpolation": "Lidar interpolation",
            "sgbm_lidar_fill": "SGBM + Lidar fill", "stereo": "stereo only (lsn)",
            "fusion": "fusion (lsn.fuse)"}
"""``disparity_<name>.png`` (and ``error_<name>.png`` but for the Lidar): name -> table row."""


def motorcycle_calibration() -> Calibration:
    """The rectified cameras of the down-sampled motorcycle pair."""
    return pinhole_calibration(MOTORCYCLE_FOCAL, MOTORCYCLE_BASELINE,
                               MOTORCYCLE_PRINCIPAL_POINT, doffs=MOTORCYCLE_DOFFS)


def motorcycle() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(left, right, gt)``: uint8 (500, 741, 3) images and (500, 741) float32 disparity,
    px, 0 where unknown."""
    from skimage.data import stereo_motorcycle

    left, right, gt = stereo_motorcycle()
    gt = np.where(np.isfinite(gt), gt, 0.0).astype(np.float32)
    return left, right, gt


def demo_lidar(gt: np.ndarray, calibration: Calibration, seed: int = 0,
               lines: int = KITTI_LINES) -> tuple[np.ndarray, np.ndarray]:
    """A simulated noisy Lidar of the pair (the ``realistic`` noise preset):
    ``(lidar_left, wrong)``, (H, W) disparity in px (0 = no point) and the bool map of its
    points off the truth by more than 1 px."""
    return simulate_lidar_map(gt, calibration, "realistic", np.random.default_rng(seed),
                              lines=lines)


@dataclass
class DemoResult:
    """The demo's table and where it wrote its pictures.

    Attributes:
        rows: method name -> metrics (:data:`METRICS`) against the ground truth.
        out_dir: the output folder.
        seconds: wall time of each stage.
        notes: what was run (steps, scale, weights).
    """

    rows: dict[str, dict[str, float]]
    out_dir: Path
    seconds: dict[str, float] = field(default_factory=dict)
    notes: dict[str, Any] = field(default_factory=dict)

    def table(self) -> str:
        """The rows as a fixed-width text table."""
        width = max(len(name) for name in self.rows) + 2
        head = f"{'':<{width}}" + "".join(f"{m:>11}" for m in METRICS)
        lines = [head, "-" * len(head)]
        for name, row in self.rows.items():
            lines.append(f"{name:<{width}}" + "".join(f"{row[m]:>11.4f}" for m in METRICS))
        return "\n".join(lines)


def _metrics(pred: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    values = evaluate(pred, gt, focal=MOTORCYCLE_FOCAL, baseline=MOTORCYCLE_BASELINE,
                      doffs=MOTORCYCLE_DOFFS)
    return {m: float(values[m]) for m in METRICS}


def run_demo(out_dir: str | Path = "lsn-demo", *, steps: int = ADAPT_STEPS,
             adapt_scale: float = ADAPT_SCALE, size: float = 1.0, seed: int = 0, device: Any = None,
             progress: bool = True, pretrained: bool | str = True) -> DemoResult:
    """Run the demo and write its pictures and ``metrics.json`` to ``out_dir``.

    Args:
        out_dir: output folder (created).
        steps: adaptation steps of the fusion and of the stereo-only network.
        adapt_scale: working scale of the adaptation (see :func:`lsn.fuse`); the
            prediction runs at the pair's size.
        size: the pair is first resized by this factor (1 = the full 500 x 741; tests use
            less); the metrics are at that size.
        seed: seeds the Lidar simulation and the adaptation.
        device, progress, pretrained: as for :func:`lsn.fuse`.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seconds: dict[str, float] = {}
    start = time.perf_counter()
    left, right, gt = motorcycle()
    calibration = motorcycle_calibration()
    lidar, wrong = demo_lidar(gt, calibration, seed)
    if size != 1.0:
        left, right, gt, lidar, wrong = _resize(size, left, right, gt, lidar, wrong)
    seconds["lidar simulation"] = time.perf_counter() - start

    rows: dict[str, dict[str, float]] = {}
    rows["input Lidar"] = _metrics(lidar, gt)
    start = time.perf_counter()
    interpolated = nearest_fill(lidar)
    rows["Lidar interpolation"] = _metrics(interpolated, gt)
    seconds["interpolation"] = time.perf_counter() - start
    start = time.perf_counter()
    search = choose_range(16, gt.shape, lidar=lidar).max_disparity
    classical = sgbm(left, right, max_disparity=search, lr_check=False)
    rows["SGBM"] = _metrics(fill_holes(classical.disparity), gt)
    seconds["SGBM"] = time.perf_counter() - start
    checked = sgbm(left, right, max_disparity=search)
    rows["SGBM, left-right checked"] = _metrics(fill_holes(checked.disparity), gt)
    lidar_fill = sgbm_lidar_fill(classical, lidar)
    rows["SGBM + Lidar fill"] = _metrics(lidar_fill, gt)
    start = time.perf_counter()
    rows["census SGM"] = _metrics(fill_holes(census_sgm(left, right, search).disparity), gt)
    seconds["census SGM"] = time.perf_counter() - start
    guided = census_sgm(left, right, search, lidar_left=lidar)
    rows["census SGM guided + Lidar fill"] = _metrics(sgbm_lidar_fill(guided, lidar), gt)
    rows["census SGM guided, holes filled"] = _metrics(fill_holes(guided.disparity), gt)

    common = dict(adapt_steps=steps, adapt_scale=adapt_scale, device=device, progress=progress,
                  seed=seed, model=MODEL, pretrained=pretrained, return_details=True)
    start = time.perf_counter()
    stereo = fuse(left, right, None, **common)
    rows["stereo only (lsn)"] = _metrics(stereo.disparity, gt)
    seconds["stereo only"] = time.perf_counter() - start
    start = time.perf_counter()
    fusion = fuse(left, right, lidar, **common)
    rows["fusion network"] = _metrics(fusion.network, gt)
    rows["fusion (lsn.fuse)"] = _metrics(fusion.disparity, gt)
    seconds["fusion"] = time.perf_counter() - start
    on_lidar = lidar > 0
    # scored like the input Lidar's row: on the pixels it has (a sparse prediction)
    rows["fusion at the Lidar's pixels"] = _metrics(np.where(on_lidar, fusion.disparity, 0.0),
                                                    gt)

    top = max(float(gt.max()), 1.0)
    _write_pictures(out, left, gt, top, rows, {
        "lidar": lidar, "interpolation": interpolated, "sgbm_lidar_fill": lidar_fill,
        "stereo": stereo.disparity, "fusion": fusion.disparity})
    write_disparity_png(out / "fusion_disparity_16bit.png", fusion.disparity)
    if fusion.lidar_left is not None and fusion.kept_left is not None:
        small = _resize_image(left, fusion.lidar_left.shape)
        save_inspection(out / "lidar_cleaned.png", small, fusion.lidar_left, fusion.kept_left,
                        max_disparity=top, filter_name="Verify")
    weights = (f"shipped ({SHIPPED[MODEL].name})" if pretrained is True
               else "random" if pretrained is False else str(pretrained))
    notes = {"steps": steps, "adapt_scale": adapt_scale, "size": list(gt.shape), "seed": seed,
             "weights": weights,
             "lidar_points": int((lidar > 0).sum()),
             "lidar_wrong_1px": float(wrong[lidar > 0].mean()) if (lidar > 0).any() else 0.0}
    result = DemoResult(rows, out, seconds, notes)
    atomic_write_bytes(out / "metrics.json", json.dumps(
        {"rows": rows, "seconds": seconds, "notes": notes}, indent=2).encode())
    return result


def _write_pictures(out: Path, left: np.ndarray, gt: np.ndarray, top: float,
                    rows: dict[str, dict[str, float]], maps: dict[str, np.ndarray]) -> None:
    """The titled pictures: ``left.png``, ``disparity_truth.png`` and, for each of
    :data:`PICTURES` (``maps``: name -> (H, W) disparity, px), ``disparity_<name>.png`` on the
    scale 0 to ``top`` px (the Lidar's points drawn over the dimmed left image) and, but for
    the Lidar, ``error_<name>.png`` (KITTI's rule), each with its colour bar."""
    write_image(out / "left.png", add_title(left, "left image"))
    truth = add_disparity_bar(colorize_disparity(gt, top), top)
    write_image(out / "disparity_truth.png", add_title(truth, "ground truth (Middlebury 2014)"))
    for name, disparity in maps.items():
        row = rows[PICTURES[name]]
        score = f"bad-3 {row['bad3']:.3f}, EPE {row['epe']:.2f} px"
        if name == "lidar":
            picture = overlay_lidar(left, disparity, max_disparity=top)
            title = f"input Lidar ({int((disparity > 0).sum()):,} points): {score} on its points"
        else:
            picture, title = colorize_disparity(disparity, top), f"{PICTURES[name]}: {score}"
            error = add_error_bar(colorize_error(disparity, gt))
            write_image(out / f"error_{name}.png", add_title(
                error, f"{PICTURES[name]}, error: KITTI bad-3 {row['kitti_bad3']:.3f}"))
        picture = add_title(add_disparity_bar(picture, top), title)
        write_image(out / f"disparity_{name}.png", picture)


def _resize_image(image: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    from skimage.transform import resize

    if image.shape[:2] == tuple(shape):
        return image
    return (resize(image, shape, anti_aliasing=True) * 255).round().astype(np.uint8)


def _resize(size: float, left: np.ndarray, right: np.ndarray, gt: np.ndarray,
            lidar: np.ndarray, wrong: np.ndarray) -> tuple[np.ndarray, ...]:
    """The pair, its truth and its Lidar at ``size`` times their resolution."""
    import torch

    from lsn.pipeline.resize import resize_sparse_disparity, scaled_size

    shape = scaled_size(gt.shape[0], gt.shape[1], size)
    small_gt = resize_sparse_disparity(torch.from_numpy(gt), shape).numpy()
    small_lidar = resize_sparse_disparity(torch.from_numpy(lidar), shape).numpy()
    small_wrong = resize_sparse_disparity(torch.from_numpy(wrong.astype(np.float32)),
                                          shape).numpy() > 0
    return (_resize_image(left, shape), _resize_image(right, shape), small_gt, small_lidar,
            small_wrong)
