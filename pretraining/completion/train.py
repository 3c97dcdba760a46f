"""Train the shipped S2D and SINet weights (lsn.completion): the supervised depth-completion
baselines of the paper's Table 1, fitted the way a user without KITTI ground truth can.

    python pretraining/completion/train.py --export lsn/weights     # both, the chosen recipes
    python pretraining/completion/train.py --networks sinet --recipe synthetic --steps 300 --judge

Each network is trained by :func:`lsn.training.completion.train_baseline` (what
``examples/noise_resistance.py`` trains its baselines with), resumably, in
``pretraining/completion/<network>-<key>/last.pt`` (``key``: the recipe's options; more
steps of a recipe resume it). The recipes (:data:`RECIPES`):

- ``synthetic``: the synthetic scenes' exact ground truth (:mod:`lsn.data.synthetic`, 512
  frames of 128 x 256 at KITTI's focal length and baseline, disparities below 128 px), the
  input their ``scanner`` Lidar (a 64-beam scan with a real scanner's errors); the loss on
  the pixels within :data:`REACH` px of an input point (where the Lidar reaches, as KITTI's
  ground truth, made of accumulated scans, does);
- ``synthetic+kitti``: the same, plus 2 crops a step of the 39 real KITTI raw frames of
  ``../shared/data/kitti_raw_train`` (no ground truth), their input the real scan less 30%
  of its points at random, their target the whole scan;
- ``synthetic/all``, ``synthetic+kitti/all``: the synthetic loss on every pixel with a true
  disparity (``examples/noise_resistance.py``'s), which the networks cannot complete from
  the points where no point is near: worse on tune.

Never on the ``kitti2015_scans`` frames or any validation scene (:func:`real_names` refuses
a validation drive). ``--judge`` scores each trained network on the **tune** split's KITTI
2015 frames with their real scans (``lsn.data.validation``, ``kitti2015_scans/*@scan``, 21
frames of 4 drives; > 3 px by KITTI's rule on ``disp_occ_0``, the mean over frames):
what the recipe and its steps were chosen on (:data:`CHOSEN`). ``--export DIR`` writes
``DIR/<network>.safetensors`` (weights only) and the JSON beside it: spec, recipe, steps,
data, the split chosen on and the tune figures.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lsn.data.sample import sample_data_dir

HERE = Path(__file__).resolve().parent
KITTI_RAW = (sample_data_dir() or HERE.parents[2] / "shared" / "data") / "kitti_raw_train"
"""The real KITTI raw frames with their scans (no ground truth): the only real data read."""

SYNTHETIC = {"size": (128, 256), "batch": 4, "frames": 512, "max_disparity": 128.0,
             "noise": "scanner"}
KITTI = {"real": KITTI_RAW, "real_batch": 2, "real_drop": 0.3}
REACH = 8
"""px: the chosen recipes' synthetic loss counts the pixels within this of an input point."""
RECIPES = {
    "synthetic/all": SYNTHETIC,
    "synthetic": {**SYNTHETIC, "reach": REACH},
    "synthetic+kitti/all": {**SYNTHETIC, **KITTI},
    "synthetic+kitti": {**SYNTHETIC, **KITTI, "reach": REACH},
}
"""Recipe -> :func:`lsn.training.completion.train_baseline`'s options (seed 0, Adam 1e-3;
``/all``: the synthetic loss on every pixel with a true disparity)."""

CHOSEN = {"s2d": ("synthetic+kitti", 2600, (1800, 2300)),
          "sinet": ("synthetic+kitti", 550, (400,))}
"""Network -> (recipe, steps, the steps where the learning rate drops to a fifth), chosen on
the tune drives (``README.md`` beside this script has every candidate's figures)."""

DESCRIBED = {
    "synthetic": "the synthetic scenes' exact ground truth (lsn.data.synthetic.SyntheticScenes:"
                 " 512 frames of 128 x 256, KITTI's focal length and baseline, disparities below"
                 " 128 px), input their simulated 'scanner' Lidar (lsn.data.noise: 64 beams, "
                 "see-through, 2 cm range noise, mixed pixels, 3% outliers), batch 4",
    "kitti": "plus 2 crops (128 x 256) a step of the 39 real KITTI raw frames of "
             "kitti_raw_train (2011_09_26_drive_0009, 2011_09_30_drive_0016; no ground truth),"
             " input the real scan less 30% of its points at random, target the whole scan",
    "reach": f"the synthetic loss on the pixels within {REACH} px of an input point (where "
             "the Lidar reaches, as KITTI's ground truth does)",
    "all": "the synthetic loss on every pixel with a true disparity",
}


def described(recipe: str) -> str:
    """What a recipe fits on, in words."""
    parts = [DESCRIBED["synthetic"]] + ([DESCRIBED["kitti"]] if "kitti" in recipe else [])
    return "; ".join(parts + [DESCRIBED["all" if recipe.endswith("/all") else "reach"]])


def judge(net: torch.nn.Module, scenes: list[Any]) -> dict[str, Any]:
    """> 3 px (KITTI's rule), Abs Rel and EPE of ``net`` on ``scenes``: the mean over frames,
    and > 3 px per drive."""
    from lsn.metrics import evaluate

    per_frame = []
    for scene in scenes:
        image = torch.from_numpy(scene.left).permute(2, 0, 1)[None].float() / 255.0
        with torch.no_grad():
            out = net(image, torch.from_numpy(scene.lidar_left)[None, None].float())
        pred = out[0, 0].clamp_min(1e-3).numpy()
        figures = evaluate(pred, scene.gt, focal=scene.focal, baseline=scene.baseline,
                           doffs=scene.doffs)
        per_frame.append((scene.drive, figures))
    drives = sorted({d for d, _ in per_frame})
    return {"d1": float(np.mean([f["kitti_bad3"] for _, f in per_frame])),
            "abs_rel": float(np.mean([f["abs_rel"] for _, f in per_frame])),
            "epe": float(np.mean([f["epe"] for _, f in per_frame])),
            "d1_by_drive": {d: float(np.mean([f["kitti_bad3"] for x, f in per_frame if x == d]))
                            for d in drives},
            "frames": len(per_frame)}


def tune_scenes() -> list[Any]:
    """The tune split's KITTI 2015 frames with their real 64-beam scans (``@scan``)."""
    from lsn.data.validation import SPLITS, validation_scenes

    names = [s for s in SPLITS["tune"] if s.startswith("kitti2015_scans/")]
    return validation_scenes(split="tune", names=names, real_lines=(64,))


def parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--networks", nargs="+", choices=sorted(CHOSEN), default=sorted(CHOSEN))
    parser.add_argument("--recipe", choices=sorted(RECIPES), default=None,
                        help="default: each network's chosen one (CHOSEN)")
    parser.add_argument("--steps", type=int, default=None,
                        help="default: each network's chosen steps (CHOSEN)")
    parser.add_argument("--lr-drops", type=int, nargs="*", default=None,
                        help="steps where the learning rate drops to a fifth (default: each "
                        "network's chosen ones with its chosen steps, else none)")
    parser.add_argument("--out", default=str(HERE), help="the runs' folders (resumed)")
    parser.add_argument("--judge", action="store_true",
                        help="score each network on the tune drives (kitti2015_scans@scan)")
    parser.add_argument("--export", default=None,
                        help="write <network>.safetensors and .json here (e.g. lsn/weights)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    if args.steps is not None and args.steps < 0:
        parser.error(f"--steps: expected a number >= 0, got {args.steps}")
    return args


def main(argv: list[str] | None = None) -> dict[str, Any]:
    from lsn.completion.pretrained import save_completion_weights
    from lsn.training.completion import train_baseline

    args = parse(argv)
    torch.set_num_threads(args.threads)
    scenes = tune_scenes() if args.judge else None
    results: dict[str, Any] = {}
    for name in args.networks:
        recipe = args.recipe or CHOSEN[name][0]
        steps = CHOSEN[name][1] if args.steps is None else args.steps
        drops = args.lr_drops
        if drops is None:
            drops = CHOSEN[name][2] if (recipe, steps) == CHOSEN[name][:2] else ()
        options = {**RECIPES[recipe], **({"lr_drops": list(drops)} if drops else {})}
        start = time.perf_counter()
        net = train_baseline(name, steps, args.out, progress=not args.no_progress, **options)
        seconds = time.perf_counter() - start
        result: dict[str, Any] = {"network": name, "recipe": recipe, "steps": steps,
                                  "lr_drops": list(drops), "seconds this call": round(seconds, 1)}
        if scenes is not None:
            result["tune"] = judge(net, scenes)
        print(json.dumps(result), flush=True)
        results[name] = result
        if args.export:
            fitted = {
                "fitted on": described(recipe), "recipe": recipe, "steps": steps,
                "optimiser": f"Adam, lr 1e-3 (a fifth from each of steps {list(drops)}), L1 "
                             "(px) on the pixels with a target; seed 0",
                "never on": "KITTI ground truth, the kitti2015_scans frames, any validation "
                            "scene (tune or report), the motorcycle demo pair",
                "chosen on": "the tune split's kitti2015_scans frames with their real scans "
                             "(21 frames, drives 0013, 0014, 0019, 0046; > 3 px by KITTI's rule "
                             "on disp_occ_0); the report drives never read",
                "command": f"python pretraining/completion/train.py --networks {name} "
                           f"--recipe {recipe} --steps {steps} --lr-drops "
                           f"{' '.join(map(str, drops))} --export {args.export}"}
            if "tune" in result:
                fitted["tune"] = result["tune"]
            save_completion_weights(Path(args.export) / f"{name}.safetensors", net, name,
                                    **fitted)
    return results


if __name__ == "__main__":
    main(sys.argv[1:])
