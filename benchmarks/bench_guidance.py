"""Which Lidar guidance of the cost volume helps the lite network most (issue 3).

For each guidance (``none``, ``gaussian``, ``hint_plane``) the lite preset is adapted from
the same random weights to single synthetic frames (:func:`lsn.pipeline.fusion.adaptation`: the
feedback loop and the paper's losses, no ground truth) and evaluated against the
generator's ground truth after each of ``--at`` steps: bad-3, EPE and the seconds of
adaptation so far, with the nearest-fill Lidar interpolation as the reference to reach.
Frames come from the synthetic scene generator only (never the demo's motorcycle pair).

    python benchmarks/bench_guidance.py --frames 2 --at 10 20 40 --threads 1
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

import lsn
from lsn.pipeline.baselines import nearest_fill
from lsn.data.synthetic import SyntheticScenes
from lsn.pipeline.fusion import adaptation
from lsn.metrics import evaluate

GUIDANCE = ("none", "gaussian", "hint_plane")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=2)
    parser.add_argument("--at", type=int, nargs="+", default=(10, 20, 40),
                        help="adaptation steps after which to evaluate")
    parser.add_argument("--size", type=int, nargs=2, default=(192, 384))
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    scenes = SyntheticScenes(length=args.frames, size=tuple(args.size), max_disparity=80,
                             seed=args.seed)
    rows: dict[str, dict[int, list[dict[str, float]]]] = {g: {} for g in GUIDANCE}
    reference = []
    for i in range(args.frames):
        sample = scenes[i]
        left, right = sample["left"], sample["right"]
        lidar, gt = sample["lidar_left"][0].numpy(), sample["gt_left"][0].numpy()
        kw = dict(focal=scenes.camera.focal, baseline=scenes.camera.baseline)
        reference.append(evaluate(nearest_fill(lidar), gt, **kw))
        print(f"frame {i} interpolation bad3 {reference[-1]['bad3']:.4f}", flush=True)
        for guidance in GUIDANCE:
            spec = lsn.model_spec("lidarstereonet-lite")
            spec.matching.guidance = guidance
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(args.seed)
                net = lsn.create_model(spec)
                trainer = adaptation(net, left, right, lidar, steps=max(args.at), scale=1.0,
                                     lr=1e-3, progress=False, seed=args.seed)
                seconds = 0.0
                for steps in sorted(args.at):
                    start = time.perf_counter()
                    trainer.fit(steps)
                    seconds += time.perf_counter() - start
                    out = lsn.predict(trainer.net.eval(), left, right, lidar)[0, 0].numpy()
                    row = {**evaluate(out, gt, **kw), "seconds": seconds}
                    rows[guidance].setdefault(steps, []).append(row)
                    print(f"frame {i} {guidance:<11} {steps:>4} steps {seconds:6.0f} s  "
                          f"bad3 {row['bad3']:.4f} epe {row['epe']:.3f}", flush=True)
    print(f"\n{args.frames} frames {args.size[0]}x{args.size[1]} from random weights, lr 1e-3, "
          "mean over frames:")
    summary = {"interpolation": {m: float(np.mean([r[m] for r in reference]))
                                 for m in ("bad3", "epe")}}
    print(f"  {'interpolation':<14}            bad3 {summary['interpolation']['bad3']:.4f}  "
          f"epe {summary['interpolation']['epe']:.3f}")
    for guidance, by_steps in rows.items():
        for steps, runs in sorted(by_steps.items()):
            mean = {m: float(np.mean([r[m] for r in runs])) for m in ("bad3", "epe", "seconds")}
            summary[f"{guidance}@{steps}"] = mean
            print(f"  {guidance:<14} {steps:>4} steps {mean['seconds']:5.0f} s  "
                  f"bad3 {mean['bad3']:.4f}  epe {mean['epe']:.3f}")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
