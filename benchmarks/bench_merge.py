"""Time of :func:`lsn.fuse` with each merge, in one process, on a KITTI frame (issue 37).

On the shared KITTI object frame 000000 with its real scan (``bench_classical.kitti_frame``;
a synthetic pair of that size without the shared data), ``lsn.fuse(left, right, lidar,
model=net, merge=M)`` for each merge named (the network built once beforehand, as ``lsn
infer`` runs it), the calls alternating merge by merge so that both see the same machine;
each merge's median, and its ratio to the first's with a 95% bootstrap interval over the
repeats. ``--details`` times ``return_details=True`` (what ``lsn infer`` asks for).

    python benchmarks/bench_merge.py --merges confidence learned --repeats 7
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

import lsn
from bench_classical import kitti_frame  # beside this script
from lsn.factory import create_model
from lsn.pipeline.fusion import MODEL


def main(argv: list[str] | None = None) -> str:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--merges", nargs="+", default=["confidence", "learned"])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--details", action="store_true")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    left, right, lidar = kitti_frame()[:3]
    net = create_model(MODEL, pretrained=True).eval()
    seconds: dict[str, list[float]] = {m: [] for m in args.merges}
    for repeat in range(args.repeats + 1):  # the first round warms up
        for merge in args.merges:
            start = time.perf_counter()
            lsn.fuse(left, right, lidar, model=net, merge=merge, progress=False,
                     return_details=args.details)
            if repeat:
                seconds[merge].append(time.perf_counter() - start)
    base = np.asarray(seconds[args.merges[0]])
    rng = np.random.default_rng(0)
    lines = [f"lsn.fuse on KITTI 000000 (375 x 1242, its real scan), {args.repeats} alternating "
             f"calls each, {args.threads} threads, return_details={args.details}", "",
             "| merge | median s | / first | 95% interval |", "| --- | --- | --- | --- |"]
    for merge, values in seconds.items():
        values = np.asarray(values)
        draws = rng.integers(0, len(values), (2000, len(values)))
        ratio = np.median(values[draws], 1) / np.median(base[draws], 1)
        low, high = np.percentile(ratio, [2.5, 97.5])
        lines.append(f"| {merge} | {np.median(values):.3f} | "
                     f"{np.median(values) / np.median(base):.3f}x | [{low:.3f}, {high:.3f}] |")
    text = "\n".join(lines)
    print(text)
    return text


if __name__ == "__main__":
    main()
