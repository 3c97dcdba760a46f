"""Speed of the exported network: onnxruntime and TorchScript against eager PyTorch, on a CPU.

    python benchmarks/bench_export.py                            # 256x512 and 192x624, 1 thread
    python benchmarks/bench_export.py --sizes 192x624 --threads 2 --repeats 5
    python benchmarks/bench_export.py --weights runs/a/last.pt   # a checkpoint of the preset

What runs: ``lsn.export.InferenceGraph`` of the preset (the lite one, with its shipped weights
by default), i.e. ``(left, right, lidar_left, lidar_right) -> left disparity`` in eval mode,
at the network's own disparity range, three ways in one process, on the same inputs:

- ``eager``: the module itself under ``torch.no_grad()``;
- ``torchscript``: the file ``lsn.export.export_model(format="torchscript")`` wrote, loaded
  with ``torch.jit.load``;
- ``onnxruntime``: the file ``export_model(format="onnx")`` wrote, in an
  ``onnxruntime.InferenceSession`` (CPU provider, default graph optimisations) with
  ``intra_op_num_threads`` = ``--threads`` and ``inter_op_num_threads`` = 1.

``torch.set_num_threads(--threads)`` sets torch's threads (eager and TorchScript).
Inputs: the Middlebury motorcycle pair shipped with scikit-image, resized to each size, and a
simulated Lidar (5% of its ground-truth pixels; the right map from the same points). Time:
the median of ``--repeats`` calls after ``--warmup`` untimed ones; the max abs difference is
against the eager output on those inputs, px. Needs ``pip install lsn[onnx]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Sequence

import torch

import bench_model  # beside this script: the inputs it times the network on
import lsn
from lsn.export import INPUT_NAMES, OUTPUT_NAME, InferenceGraph, export_model, parse_size


def inputs(height: int, width: int, seed: int = 0) -> tuple[torch.Tensor, ...]:
    """(left, right, lidar_left, lidar_right): the motorcycle pair at (height, width) with a
    Lidar on 5% of its pixels, as ``bench_model.py`` times the network on."""
    return bench_model.inputs(height, width, seed)[:4]


def timed(call: Callable[[], torch.Tensor], warmup: int,
          repeats: int) -> tuple[float, torch.Tensor]:
    """(median seconds of ``repeats`` calls after ``warmup`` untimed ones, the last output)."""
    for _ in range(warmup):
        out = call()
    times = []
    for _ in range(max(repeats, 1)):
        start = time.perf_counter()
        out = call()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def bench_size(net: torch.nn.Module, size: tuple[int, int], threads: int, warmup: int,
               repeats: int, folder: Path) -> dict:
    import onnxruntime

    x = inputs(*size)
    graph = InferenceGraph(net)
    row: dict = {"size": size}
    start = time.perf_counter()
    export_model(net, folder / "net.onnx", format="onnx", size=size, check=False)
    row["onnx_export_s"] = time.perf_counter() - start
    export_model(net, folder / "net.pt", format="torchscript", size=size, check=False)
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    options.log_severity_level = 3
    session = onnxruntime.InferenceSession(str(folder / "net.onnx"), options,
                                           providers=["CPUExecutionProvider"])
    feed = {name: t.numpy() for name, t in zip(INPUT_NAMES, x)}
    scripted = torch.jit.load(str(folder / "net.pt"))
    with torch.no_grad():
        row["eager_s"], eager = timed(lambda: graph(*x), warmup, repeats)
        row["torchscript_s"], ts = timed(lambda: scripted(*x), warmup, repeats)
    row["onnxruntime_s"], ort = timed(
        lambda: torch.from_numpy(session.run([OUTPUT_NAME], feed)[0]), warmup, repeats)
    row["onnxruntime_diff"] = float((ort - eager).abs().max())
    row["torchscript_diff"] = float((ts - eager).abs().max())
    return row


def table(rows: list[dict]) -> str:
    lines = ["| size (HxW) | eager PyTorch | TorchScript | onnxruntime | onnxruntime / eager "
             "| max abs diff, onnxruntime | max abs diff, TorchScript | ONNX export |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        h, w = r["size"]
        lines.append(f"| {h}x{w} | {r['eager_s']:.2f} s | {r['torchscript_s']:.2f} s | "
                     f"{r['onnxruntime_s']:.2f} s | {r['onnxruntime_s'] / r['eager_s']:.2f} | "
                     f"{r['onnxruntime_diff']:.1e} px | {r['torchscript_diff']:.1e} px | "
                     f"{r['onnx_export_s']:.0f} s |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="256x512,192x624",
                        help="comma-separated HxW (192x624: KITTI's 375x1242 halved, rounded "
                        "to multiples of 16)")
    parser.add_argument("--preset", default="lidarstereonet-lite")
    parser.add_argument("--weights", default=None,
                        help="a weights file of the preset (default: its shipped weights)")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads and onnxruntime's intra-op threads (default: 1)")
    parser.add_argument("--warmup", type=int, default=1, help="untimed calls first")
    parser.add_argument("--repeats", type=int, default=3, help="timed calls (the median)")
    args = parser.parse_args(argv)
    import onnxruntime

    torch.set_num_threads(args.threads)
    sizes = [parse_size(s, "--sizes") for s in args.sizes.split(",")]
    net = lsn.create_model(args.preset, pretrained=args.weights or True)
    print(f"export benchmark: preset {args.preset!r} ({args.weights or 'shipped weights'}), "
          f"max disparity {net.max_disparity} px, torch {torch.__version__}, onnxruntime "
          f"{onnxruntime.__version__}, {args.threads} thread(s), median of {args.repeats} "
          f"after {args.warmup} warm-up, load average {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} CPUs", flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for size in sizes:
            rows.append(bench_size(net, size, args.threads, args.warmup, args.repeats,
                                   Path(tmp)))
            print(f"  {size[0]}x{size[1]} done", file=sys.stderr, flush=True)
    text = table(rows)
    print(text)
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")
    return text


if __name__ == "__main__":
    main()
