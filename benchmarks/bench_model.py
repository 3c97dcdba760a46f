"""Speed and peak memory of LidarStereoNet, against the released code's way, in one run.

    python benchmarks/bench_model.py                       # 256x512 and 384x1248
    python benchmarks/bench_model.py --sizes 256x512 --train-repeats 0
    python benchmarks/bench_model.py --sizes 384x1248 --warmup 0 --repeats 1   # one call each
    python benchmarks/bench_model.py --preset lidarstereonet-lite --cases ours --sizes 192x384

Cases, each in a fresh subprocess (so each peak is its own), same weights and inputs:

- ``ours``: ``lsn.build_model(preset)``; inference is the left view in eval mode, a
  training step is both views with every hourglass output, backward and an Adam step.
- ``baseline``: the same weights run the way the released code does: a Python loop over
  disparity planes into a zeroed ``(B, 2C, D, H, W)`` volume, the 3D modules in that
  layout with batch norm as a separate pass, both views through the hourglasses, every
  output upsampled trilinearly to ``(192, H, W)`` before the softmax.
- ``ours-bf16``: our inference under ``torch.autocast("cpu", torch.bfloat16)``, with its
  disparity difference from fp32.

Inputs: the Middlebury motorcycle pair shipped with scikit-image, resized to each size,
and a simulated Lidar (5% of its ground-truth pixels). The weights are random (no trained
checkpoint ships yet) with batch-norm statistics calibrated by one training-mode pass, so
activations have trained-like scales. The training loss is a stand-in (PSMNet's
0.5/0.7/1.0-weighted smooth L1 against the ground truth): the point is the network's cost.

Time: the minimum over repeats after one warm-up call. Memory: the peak resident set
above what the process held with the model and inputs loaded (``VmHWM`` after a reset).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor, nn


# -- inputs and weights ---------------------------------------------------------------------
def inputs(height: int, width: int, seed: int = 0) -> tuple[Tensor, ...]:
    """(left, right, lidar_left, lidar_right, target): the motorcycle pair at (height, width)."""
    from skimage.data import stereo_motorcycle

    from lsn.pipeline.inference import right_lidar_from_left

    left, right, disp = stereo_motorcycle()
    to = lambda a: torch.from_numpy(a).permute(2, 0, 1)[None].float() / 255  # noqa: E731
    left, right = (F.interpolate(to(x), (height, width), mode="bilinear", align_corners=False)
                   .clamp(0, 1) for x in (left, right))
    disp = torch.from_numpy(disp)[None, None].float()
    disp = torch.where(torch.isfinite(disp), disp, torch.zeros_like(disp))
    disp = F.interpolate(disp, (height, width), mode="nearest") * (width / 741)
    g = torch.Generator().manual_seed(seed)
    lidar = disp * (torch.rand(disp.shape, generator=g) < 0.05)
    # the right view's Lidar: the same points, moved by their disparity (z-buffered)
    return left, right, lidar, right_lidar_from_left(lidar), disp.clamp(max=191)


def calibrated_weights(preset: str, path: Path) -> None:
    """Random weights (seed 0) whose batch-norm statistics come from one training pass."""
    import lsn

    torch.manual_seed(0)
    model = lsn.build_model(preset)
    bns = [m for m in model.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]
    for m in bns:
        m.momentum = None  # cumulative average: one pass sets the batch statistics
    model.train()
    with torch.no_grad():
        model(*inputs(256, 512)[:4])
    for m in bns:
        m.momentum = 0.1
    torch.save(model.state_dict(), path)


def trained_weights(preset: str, checkpoint: str, path: Path) -> None:
    """The weights of a trained checkpoint, checked against ``preset``'s architecture."""
    import lsn

    model = lsn.create_model(preset, pretrained=checkpoint)
    torch.save(model.state_dict(), path)


# -- the released code's way ----------------------------------------------------------------
def _cbn(seq: nn.Sequential, x: Tensor) -> Tensor:
    """A PSMNet conv-bn pair on a (B, C, D, H, W) volume: convolution, then batch norm."""
    conv, bn = seq[0], seq[1]
    if isinstance(conv, nn.ConvTranspose3d):
        x = F.conv_transpose3d(x, conv.weight, None, conv.stride, conv.padding,
                               conv.output_padding)
    else:
        x = F.conv3d(x, conv.weight, None, conv.stride, conv.padding)
    return bn(x)


def _hourglass(hg: nn.Module, x: Tensor, presqu: Tensor | None, postsqu: Tensor | None):
    out = F.relu(_cbn(hg.conv1[0], x), inplace=True)
    pre = _cbn(hg.conv2, out)
    pre = F.relu(pre + postsqu if postsqu is not None else pre, inplace=True)
    out = F.relu(_cbn(hg.conv3[0], pre), inplace=True)
    out = F.relu(_cbn(hg.conv4[0], out), inplace=True)
    post = F.relu(_cbn(hg.conv5, out) + (presqu if presqu is not None else pre), inplace=True)
    return _cbn(hg.conv6, post), pre, post


def _baseline_view(head: nn.Module, ref: Tensor, other: Tensor, right_view: bool,
                   size: tuple[int, int], training: bool) -> list[Tensor]:
    b, c, h, w = ref.shape
    planes = head.planes
    cost = ref.new_zeros(b, 2 * c, planes, h, w)
    for i in range(min(planes, w)):  # the released code's loop (planes past w stay zero)
        if right_view:
            cost[:, :c, i, :, :w - i] = ref[..., :w - i]
            cost[:, c:, i, :, :w - i] = other[..., i:]
        else:
            cost[:, :c, i, :, i:] = ref[..., i:]
            cost[:, c:, i, :, i:] = other[..., :w - i]
    d0 = head.dres0
    cost0 = F.relu(_cbn(d0[2], F.relu(_cbn(d0[0], cost), inplace=True)), inplace=True)
    d1 = head.dres1
    cost0 = _cbn(d1[2], F.relu(_cbn(d1[0], cost0), inplace=True)) + cost0
    x, pre1, post, acc, costs = cost0, None, None, None, []
    for i in range(head.stages):
        x, pre, post = _hourglass(getattr(head, f"dres{i + 2}"), x, pre1, post)
        pre1 = pre if pre1 is None else pre1
        x = x + cost0
        cl = getattr(head, f"classif{i + 1}")
        score = F.conv3d(F.relu(_cbn(cl[0], x), inplace=True), cl[2].weight, None, 1, 1)
        acc = score if acc is None else score + acc
        costs.append(acc)
    if not training:
        costs = costs[-1:]
    disp = torch.arange(head.max_disparity, dtype=ref.dtype).view(1, -1, 1, 1)
    outs = []
    for s in costs:
        s = F.interpolate(s, [head.max_disparity, *size], mode="trilinear", align_corners=True)
        outs.append(torch.sum(F.softmax(s.squeeze(1), dim=1) * disp, 1, keepdim=True))
    return outs


def baseline_forward(model: nn.Module, left: Tensor, right: Tensor, lidar_l: Tensor,
                     lidar_r: Tensor) -> tuple[list[Tensor], list[Tensor]]:
    """Both views, the released code's way, with ``model``'s weights (sizes multiples of 16)."""
    feat_l = model._features(left, lidar_l)
    feat_r = model._features(right, lidar_r)
    size = tuple(left.shape[-2:])
    return (_baseline_view(model.matching, feat_l, feat_r, False, size, model.training),
            _baseline_view(model.matching, feat_r, feat_l, True, size, model.training))


# -- one case in a subprocess ---------------------------------------------------------------
def _rss_mb(field: str) -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"{field} not in /proc/self/status")


def _loss(stages: list[Tensor], target: Tensor) -> Tensor:
    weights = (0.5, 0.7, 1.0)[-len(stages):] if len(stages) <= 3 else [1.0] * len(stages)
    valid = target > 0
    return sum(w * F.smooth_l1_loss(s[valid], target[valid]) for w, s in zip(weights, stages))


def run_case(case: str, mode: str, height: int, width: int, repeats: int, preset: str,
             weights: str, out_path: str | None, warmup: int = 1) -> dict:
    import lsn

    model = lsn.build_model(preset)
    model.load_state_dict(torch.load(weights))
    left, right, lidar_l, lidar_r, target = inputs(height, width)
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
    autocast = case == "ours-bf16"

    def step() -> Tensor:
        if mode == "inference":
            model.eval()
            with torch.no_grad(), torch.autocast("cpu", torch.bfloat16, enabled=autocast):
                if case == "baseline":
                    return baseline_forward(model, left, right, lidar_l, lidar_r)[0][-1]
                return model(left, right, lidar_l, lidar_r).left.float()
        model.train()
        optimiser.zero_grad(set_to_none=True)
        if case == "baseline":
            ls, rs = baseline_forward(model, left, right, lidar_l, lidar_r)
        else:
            out = model(left, right, lidar_l, lidar_r)
            ls, rs = list(out.left_stages), list(out.right_stages)
        loss = _loss(ls, target) + _loss(rs, target)
        loss.backward()
        optimiser.step()
        return loss.detach()

    base = _rss_mb("VmRSS")
    Path("/proc/self/clear_refs").write_text("5")  # reset VmHWM to the current RSS
    times = []
    for _ in range(warmup + max(repeats, 1)):
        start = time.perf_counter()
        result = step()
        times.append(time.perf_counter() - start)
    peak = _rss_mb("VmHWM")
    if out_path is not None and mode == "inference":
        torch.save(result, out_path)
    return {"time_s": min(times[warmup:]), "peak_mb": peak - base, "first_s": times[0],
            "calls": len(times)}


def _child(args: list[str], preset: str, threads: int) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS=str(threads))
    proc = subprocess.run([sys.executable, __file__, "--preset", preset, "--threads",
                           str(threads), "--child", *args], env=env,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        return {"error": (proc.stderr.strip().splitlines() or ["killed"])[-1]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _available_mb() -> float:
    for line in Path("/proc/meminfo").read_text().splitlines():
        if line.startswith("MemAvailable"):
            return int(line.split()[1]) / 1024
    return float("inf")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="256x512,384x1248")
    parser.add_argument("--preset", default="lidarstereonet")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=2, help="timed inference calls")
    parser.add_argument("--train-repeats", type=int, default=1, help="timed training steps "
                        "(0: skip training)")
    parser.add_argument("--warmup", "--train-warmup", type=int, default=1, choices=(0, 1),
                        help="untimed calls before the timed ones (0: time the first call, "
                        "for slow sizes)")
    parser.add_argument("--weights", help="a trained checkpoint (lsn's, or a PSMNet-style "
                        "state dict) instead of random weights with calibrated batch norm")
    parser.add_argument("--cases", default="baseline,ours,ours-bf16",
                        help="comma-separated subset of baseline, ours, ours-bf16")
    parser.add_argument("--child", nargs=8, help=argparse.SUPPRESS)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if args.child:
        case, mode, h, w, repeats, warmup, weights, out = args.child
        print(json.dumps(run_case(case, mode, int(h), int(w), int(repeats), args.preset,
                                  weights, None if out == "-" else out, int(warmup))))
        return

    os.environ["OMP_NUM_THREADS"] = str(args.threads)
    cases = args.cases.split(",")
    if not set(cases) <= {"baseline", "ours", "ours-bf16"}:
        parser.error(f"--cases: expected a subset of baseline, ours, ours-bf16, got {args.cases}")
    print(f"LidarStereoNet benchmark: preset {args.preset!r}, torch {torch.__version__}, "
          f"{args.threads} threads, load average {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} CPUs")
    flags = set(Path("/proc/cpuinfo").read_text().split()) if Path("/proc/cpuinfo").exists() \
        else set()
    print("bf16 hardware: " + (", ".join(f for f in ("amx_bf16", "avx512_bf16") if f in flags)
                               or "none (no amx_bf16 / avx512_bf16: bf16 is emulated)"))
    with tempfile.TemporaryDirectory() as tmp:
        weights = str(Path(tmp) / "weights.pt")
        if args.weights:
            trained_weights(args.preset, args.weights, Path(weights))
            print(f"weights: {args.weights}")
        else:
            calibrated_weights(args.preset, Path(weights))
        # the baseline's training peak at 256x512, to skip sizes that would not fit; the
        # released code's 6.5 GB (REFERENCE.md) until this run has measured it
        train_peak_256 = 6.5 * 1024
        for size in args.sizes.split(","):
            h, w = (int(v) for v in size.split("x"))
            print(f"\n== {h}x{w} ==")
            res = {}
            for case in cases:
                res[case] = _child([case, "inference", str(h), str(w), str(args.repeats),
                                    str(args.warmup),
                                    weights, str(Path(tmp) / f"{case}.pt")],
                                   args.preset, args.threads)
            _report("inference", res)
            disp = {c: torch.load(Path(tmp) / f"{c}.pt") for c in res if "error" not in res[c]}
            if "baseline" in disp and "ours" in disp:
                print(f"  ours vs baseline (same function): max |diff| "
                      f"{(disp['ours'] - disp['baseline']).abs().max():.2e} px")
            if "ours-bf16" in disp and "ours" in disp:
                err = (disp["ours-bf16"] - disp["ours"]).abs()
                print(f"  bf16 vs fp32: mean |diff| {err.mean():.3f} px, "
                      f"{(err > 1).float().mean() * 100:.2f}% > 1 px, "
                      f"{(err > 3).float().mean() * 100:.2f}% > 3 px, max {err.max():.2f} px "
                      + ("(trained weights)" if args.weights else
                         "(random weights, calibrated batch norm)"))
            if args.train_repeats <= 0:
                continue
            res = {}
            for case in [c for c in cases if c != "ours-bf16"]:
                scale = h * w / (256 * 512)
                if case == "baseline" and train_peak_256 * scale > 0.9 * _available_mb():
                    res[case] = {"error": f"skipped: would need about "
                                 f"{train_peak_256 * scale / 1024:.1f} GB (scaled from "
                                 f"256x512), {_available_mb() / 1024:.1f} GB available"}
                    continue
                res[case] = _child([case, "train", str(h), str(w), str(args.train_repeats),
                                    str(args.warmup), weights, "-"], args.preset, args.threads)
                if case == "baseline" and (h, w) == (256, 512) and "peak_mb" in res[case]:
                    train_peak_256 = res[case]["peak_mb"]
            _report("training step (both views)", res)
        print(f"\nload average at the end: {os.getloadavg()[0]:.1f}")


def _report(title: str, res: dict) -> None:
    print(f"  {title}:")
    base = res.get("baseline", {})
    for case, r in res.items():
        if "error" in r:
            print(f"    {case:10s} {r['error']}")
            continue
        line = (f"    {case:10s} {r['time_s']:7.2f} s  {r['peak_mb'] / 1024:6.2f} GB peak"
                f"  ({r['calls']} calls, first {r['first_s']:.2f} s)")
        if case != "baseline" and "time_s" in base:
            line += (f"   speed-up x{base['time_s'] / r['time_s']:.2f}, "
                     f"memory x{r['peak_mb'] / base['peak_mb']:.2f} of baseline")
        print(line)


if __name__ == "__main__":
    main()
