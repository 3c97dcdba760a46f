"""``lsn demo``: the main job on data that ships with the dependencies."""

from __future__ import annotations

import argparse
import json

from lsn.commands import UsageError, add_runtime_options, apply_runtime_options
from lsn.errors import size_text

NAME = "demo"
HELP = ("fuse a real stereo pair (Middlebury motorcycle, from scikit-image) with a simulated "
        "noisy 64-line Lidar, and compare with the ground truth")
EXAMPLE = """lsn demo                          # full resolution, under a minute on 2 CPU cores
lsn demo --out my_demo --steps 8   # adapt the weights to the pair first (slower)
lsn demo --fast                    # a quick check: small image, few steps"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from lsn.pipeline.fusion import ADAPT_SCALE, ADAPT_STEPS

    parser.add_argument("--out", default="lsn-demo",
                        help="output folder for the pictures and metrics.json (default: lsn-demo)")
    parser.add_argument("--steps", type=int, default=None,
                        help=f"adaptation steps on the pair (default: {ADAPT_STEPS}; --fast: 2)")
    parser.add_argument("--adapt-scale", type=float, default=None,
                        help=f"working scale of the adaptation, with --steps (default: "
                        f"{ADAPT_SCALE}; --fast: 1); the prediction runs at the pair's size")
    parser.add_argument("--fast", action="store_true",
                        help="a quick run: the pair at half its size, 2 steps (for tests)")
    parser.add_argument("--checkpoint", default="default",
                        help="weights: 'default' (the shipped lite weights), a file, or 'none' "
                        "(random)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_runtime_options(parser)


def run(args: argparse.Namespace) -> int:
    from lsn.commands.model_options import checkpoint_weights
    from lsn.demo import run_demo
    from lsn.pipeline.fusion import ADAPT_SCALE, ADAPT_STEPS

    device = apply_runtime_options(args)
    steps = args.steps if args.steps is not None else (2 if args.fast else ADAPT_STEPS)
    scale = args.adapt_scale if args.adapt_scale is not None else (
        1.0 if args.fast else ADAPT_SCALE)
    if steps < 0:
        raise UsageError(f"--steps: expected a number >= 0, got {steps}")
    if not 0 < scale <= 1:
        raise UsageError(f"--adapt-scale: expected 0 < scale <= 1, got {scale}")
    pretrained = checkpoint_weights(args.checkpoint)
    result = run_demo(args.out, steps=steps, adapt_scale=scale, size=0.5 if args.fast else 1.0,
                      seed=0 if args.seed is None else args.seed, device=device, progress=not args.no_progress,
                      pretrained=pretrained)
    adapted = f"{steps} adaptation steps at scale {scale}" if steps else "no adaptation"
    print(f"motorcycle pair {size_text(*result.notes['size'])}, "
          f"{result.notes['lidar_points']} Lidar points "
          f"({100 * result.notes['lidar_wrong_1px']:.1f}% off by > 1 px), "
          f"weights: {result.notes['weights']}, {adapted}")
    print(result.table())
    print("seconds: " + json.dumps({k: round(v, 1) for k, v in result.seconds.items()}))
    print(f"pictures and metrics.json in {result.out_dir}/")
    return 0
