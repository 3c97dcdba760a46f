"""lsn.fuse on a GPU: its time, and its result against the CPU's (issue 39, item 5).

On the shared KITTI object frame 000000 with its real scan (``bench_classical.kitti_frame``;
a synthetic pair of that size without the shared data), ``lsn.fuse(left, right, lidar,
model=net, progress=False)`` with the shipped network built once on each device: the median
of ``--repeats`` calls after a warm-up on the GPU (each call synchronised), and one call on
the CPU. The two disparities are compared: the largest difference, the share of pixels more
than 1 px and more than 3 px apart, and whether the census SGM's result (the matcher run alone
on each device) is the same bit for bit (its costs are integers on both). It prints a table
and exits 1 where the maps differ by more than 3 px on over 0.5% of the pixels or the
matcher's results are not equal: the GPU path then needs a look. Without a GPU it says so and
exits 0.

    python benchmarks/device_check.py --repeats 5
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import torch

import lsn
from bench_classical import kitti_frame  # beside this script
from lsn.config.registries import CLASSICAL
from lsn.factory import create_model
from lsn.pipeline.fusion import CLASSICAL_MATCHER, MODEL

MAX_SHARE_OFF = 0.005
"""The most pixels more than 3 px apart between the GPU's and the CPU's fused maps."""


def fused(left, right, lidar, device: str, repeats: int) -> tuple[np.ndarray, float]:
    """The fused disparity on ``device`` and the median seconds of ``repeats`` calls."""
    net = create_model(MODEL, pretrained=True).to(device).eval()
    seconds, out = [], None
    for repeat in range(repeats + 1):  # the first warms up
        if device != "cpu":
            torch.cuda.synchronize()
        start = time.perf_counter()
        out = lsn.fuse(left, right, lidar, model=net, progress=False)
        if device != "cpu":
            torch.cuda.synchronize()
        if repeat:
            seconds.append(time.perf_counter() - start)
    return out, float(np.median(seconds))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    if not torch.cuda.is_available():
        print("device_check: no CUDA device here: nothing to check")
        return 0
    left, right, lidar, what = kitti_frame()
    gpu, gpu_s = fused(left, right, lidar, "cuda", args.repeats)
    cpu, cpu_s = fused(left, right, lidar, "cpu", 1)
    gap = np.abs(gpu - cpu)
    matched = [CLASSICAL.build({"type": CLASSICAL_MATCHER, "device": d})(
        left, right, 192.0, lidar_left=lidar) for d in ("cuda", "cpu")]
    same = all(np.array_equal(getattr(matched[0], k), getattr(matched[1], k))
               for k in ("disparity", "confidence", "valid"))
    print(f"lsn.fuse on {what}, {torch.cuda.get_device_name()}\n\n"
          "| | GPU | CPU |\n| --- | --- | --- |\n"
          f"| median s | {gpu_s:.3f} ({args.repeats} calls) | {cpu_s:.3f} (1 call) |\n\n"
          f"disparity GPU vs CPU: largest gap {gap.max():.3f} px, > 1 px {(gap > 1).mean():.4%}, "
          f"> 3 px {(gap > 3).mean():.4%}; census SGM alone equal bit for bit: {same}")
    return 0 if same and (gap > 3).mean() <= MAX_SHARE_OFF else 1


if __name__ == "__main__":
    sys.exit(main())
