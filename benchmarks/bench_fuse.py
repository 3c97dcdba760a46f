"""Speed of :func:`lsn.fuse` at its defaults, whole and stage by stage, against OpenCV SGBM.

On two frames:

- the shared KITTI object frame 000000 with its real scan projected as the Lidar
  (``bench_classical.kitti_frame``, 375 x 1242; a synthetic pair of that size stands in
  without the shared data);
- the validation scene ``middlebury2003/cones@64``, Middlebury 2003's cones with a 64-line
  Lidar simulated from its ground truth (:func:`lsn.data.validation.validation_scenes`,
  375 x 450; skipped, with a note, without the shared data);

it times, in one process:

- OpenCV SGBM on the grey pair (3-way, block 5: ``bench_classical.opencv_sgbm``), the
  baseline: 192 disparities on KITTI (as ``bench_classical.py``), on cones the range
  ``lsn.fuse`` chose;
- ``lsn.fuse(left, right, lidar, model=net, progress=False)``, the network built once
  beforehand (``lsn.create_model("lidarstereonet-lite", pretrained=True).eval()``), as
  ``lsn infer`` runs it frame after frame;
- ``lsn.fuse(left, right, lidar, progress=False)`` as a user calls it: the network is built
  inside, on every call; building it (``create_model`` with the shipped weights) is timed
  alone too;

each the median of ``--repeats`` runs after a warm-up, with the ratio to SGBM's median, and
the process's peak resident memory after each. Then the stages of one call of each kind
(the user's call; and ``return_details=True`` with ``model=net``, what ``lsn infer`` asks
for), by cProfile over the real ``lsn.fuse`` call: the cumulative seconds of the functions
:data:`STAGES` names, counting only their calls from ``lsn.fuse`` itself (``predict`` runs
``working_range`` and ``upsample_disparity`` too: those are the network's); ``other`` is
the whole call less the stages (argument checks, building the matcher, moving the network
to its device, tensor conversions; with ``return_details``, the Verify test of the Lidar
points). cProfile adds a little to each Python call: its whole is one call's split, the
medians above are the timings.
``--plot PATH`` draws the stages of each frame and call as stacked bars.

    python benchmarks/bench_fuse.py --threads 2
    python benchmarks/bench_fuse.py --repeats 1 --plot fuse_stages.png
"""

from __future__ import annotations

import argparse
import cProfile
import inspect
import pstats
import time
from typing import Any, Callable

import numpy as np
import torch

import lsn
from bench_classical import (alternating, kitti_frame, median_seconds, opencv_sgbm,
                             peak_mb)  # beside this file
from lsn.classical.base import match
from lsn.pipeline.confidence import blend, network_confidence
from lsn.merging.confidence_merge import ConfidenceMerge, rule_confidence
from lsn.merging.learned import LearnedMerge
from lsn.factory import create_model
from lsn.pipeline.fusion import ADAPT_STEPS, CLASSICAL_MATCHER, MODEL, _inputs, checked_lidar
from lsn.pipeline.inference import predict, working_range
from lsn.pipeline.inputs import lidar_maps_from_points
from lsn.pipeline.resize import resize_map, upsample_disparity

CONES = "middlebury2003/cones@64"
"""The validation scene timed beside the KITTI frame."""

KITTI_MAX_DISPARITY = 191
"""SGBM's range on the KITTI frame, px (192 disparities, as ``bench_classical.py``)."""

STAGES: dict[str, tuple[Callable[..., Any], ...]] = {
    "inputs": (lidar_maps_from_points, _inputs),
    "range": (working_range,),
    "Lidar check": (checked_lidar,),
    "classical matcher": (match,),
    "network": (predict,),
    "merge": (ConfidenceMerge.__call__, LearnedMerge.__call__, upsample_disparity),
    "confidence": (network_confidence, rule_confidence, blend, resize_map),
    "model": (create_model,),
}
"""Stage -> the functions :func:`lsn.fuse` calls for it: checking the inputs (and projecting
a raw scan), choosing the disparity range, the check of the Lidar that guides the matcher
(SGBM, ``guide_lidar="checked"``), the classical matcher, the network (the Verify
pass with ``clean_lidar``), the confidence-aware merge and the upsampling of the outputs to
the input size, the confidence maps (c_net; with ``return_details`` the calibrated probability
of what the merge took, :func:`~lsn.merging.confidence_merge.rule_confidence`, or without a matcher
the blend; their resize),
building the network (only when ``lsn.fuse`` is not given one)."""


def _key(function: Callable[..., Any]) -> tuple[str, int, str]:
    """cProfile's key of ``function``: (file, first line, name)."""
    code = inspect.unwrap(function).__code__
    return code.co_filename, code.co_firstlineno, code.co_name


def stages(left: Any, right: Any, lidar: Any, **options: Any) -> dict[str, float]:
    """Seconds of each stage of one ``lsn.fuse(left, right, lidar, **options)`` call, by
    cProfile over the call itself: per :data:`STAGES` entry, the cumulative time of its
    functions' calls whose caller is :func:`lsn.fuse`; ``other``, the call's whole less those;
    and ``whole call (profiled)``, the call's wall time under the profiler."""
    profile = cProfile.Profile()
    start = time.perf_counter()
    profile.runcall(lsn.fuse, left, right, lidar, **options)
    whole = time.perf_counter() - start
    stats = pstats.Stats(profile).stats  # key -> (cc, nc, tt, ct, {caller: (cc, nc, tt, ct)})
    fuse = _key(lsn.fuse)
    out = {stage: sum(stats[_key(f)][4].get(fuse, (0, 0, 0.0, 0.0))[3]
                      for f in functions if _key(f) in stats)
           for stage, functions in STAGES.items()}
    out["other"] = whole - sum(out.values())
    out["whole call (profiled)"] = whole
    return out


Frame = tuple[str, str, np.ndarray, np.ndarray, np.ndarray, int | None]
"""``(label, description, left, right, lidar, SGBM's range)``: uint8 ``(H, W, 3)`` images,
the left Lidar ``(H, W)`` float32 px (0 = no point), SGBM's largest disparity, px (None:
the range lsn.fuse chooses)."""


def frames() -> tuple[list[Frame], list[str]]:
    """The frames timed, and notes on the frames skipped."""
    left, right, lidar, what = kitti_frame()
    label = "KITTI 000000" if what.startswith("KITTI") else "synthetic"
    out = [(label, what, left, right, lidar, KITTI_MAX_DISPARITY)]
    from lsn.data.validation import validation_scenes

    try:
        scene, = validation_scenes(lines=(64,), names=[CONES])
    except FileNotFoundError as error:
        return out, [f"{CONES} skipped: {error}"]
    out.append((CONES.partition("/")[2], f"{CONES}, simulated 64-line Lidar", scene.left,
                scene.right, scene.lidar_left, None))
    return out, []


def _stage_table(runs: dict[str, dict[str, float]]) -> list[str]:
    """Markdown rows of stage -> seconds and share of the whole, one column pair per run."""
    lines = ["| stage | " + " | ".join(f"{name}, s | share" for name in runs) + " |",
             "| --- |" + " --- | --- |" * len(runs)]
    for stage in next(iter(runs.values())):
        cells = [f"{seconds[stage]:.3f} | {seconds[stage] / seconds['whole call (profiled)']:.0%}"
                 for seconds in runs.values()]
        lines.append(f"| {stage} | " + " | ".join(cells) + " |")
    return lines


def kept_memory_rows(frame: tuple, top: int, net: torch.nn.Module, repeats: int) -> list[str]:
    """The first frame's SGBM (``top``: its largest disparity, as the main table's) and
    ``lsn.fuse(model=net)`` again, after :func:`lsn.keep_freed_memory` (the ``lsn`` command's
    setting; it stays for the rest of the process, so these rows come last), each timed
    alone and then the two called in turn (each pair's ratio: a host whose speed drifts
    within the run moves both of a pair alike): table rows, or a note where it cannot be
    set."""
    import cv2

    label, _, left, right, lidar, _ = frame
    if not lsn.keep_freed_memory():
        return ["", "(lsn.keep_freed_memory() could not be set here (not glibc, or the "
                "user's MALLOC_* settings): no rows with freed memory kept)"]
    sgbm = opencv_sgbm(top)
    grey = [cv2.cvtColor(x, cv2.COLOR_RGB2GRAY) for x in (left, right)]
    reference = median_seconds(lambda: sgbm.compute(*grey), repeats)
    def fused() -> np.ndarray:
        return lsn.fuse(left, right, lidar, model=net, progress=False)

    seconds = median_seconds(fused, repeats)
    kept = "freed memory kept (lsn.keep_freed_memory(), the lsn command's setting)"
    pairs = alternating({"sgbm": lambda: sgbm.compute(*grey), "fuse": fused}, repeats)
    ratios = np.array(pairs["fuse"]) / np.array(pairs["sgbm"])
    return [f"| {label}, {kept} | OpenCV SGBM | {reference:.3f} | 1.0 | {peak_mb():.0f} |",
            f"| {label}, {kept} | lsn.fuse(model=net) | {seconds:.3f} | "
            f"{seconds / reference:.1f} | {peak_mb():.0f} |",
            f"| {label}, {kept}, the two called in turn {repeats} times (each pair's ratio: "
            f"median [least, most]) | lsn.fuse(model=net); OpenCV SGBM | "
            f"{np.median(pairs['fuse']):.3f}; {np.median(pairs['sgbm']):.3f} | "
            f"{np.median(ratios):.1f} [{ratios.min():.1f}, {ratios.max():.1f}] | "
            f"{peak_mb():.0f} |"]


def main(argv: list[str] | None = None) -> str:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--plot", help="write the stages as stacked bars to this image file")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    import cv2

    cv2.setNumThreads(args.threads)
    chosen, notes = frames()
    base_mb = peak_mb()
    load = median_seconds(lambda: create_model(MODEL, pretrained=True).eval(), args.repeats)
    net = create_model(MODEL, pretrained=True).eval()
    lines = [f"{args.threads} threads, median of {args.repeats} after a warm-up; "
             f"lsn.fuse at its defaults ({MODEL}, {CLASSICAL_MATCHER}, {ADAPT_STEPS} "
             f"adaptation steps)", "",
             f"Building the network (lsn.create_model({MODEL!r}, pretrained=True)): "
             f"{load:.3f} s; peak RSS {peak_mb():.0f} MB (before it: {base_mb:.0f} MB)", "",
             "| frame | call | seconds | x OpenCV SGBM | peak RSS, MB |",
             "| --- | --- | --- | --- | --- |"]
    profiles: dict[str, dict[str, float]] = {}
    stage_lines: list[str] = []
    tops: list[int] = []  # each frame's SGBM range
    for label, what, left, right, lidar, top in chosen:
        chosen_range = lsn.fuse(left, right, lidar, model=net, progress=False,
                                return_details=True).range
        top = chosen_range.max_disparity - 1 if top is None else top  # D disparities: 0 to D-1
        tops.append(top)
        sgbm = opencv_sgbm(top)
        grey = [cv2.cvtColor(x, cv2.COLOR_RGB2GRAY) for x in (left, right)]
        reference = median_seconds(lambda: sgbm.compute(*grey), args.repeats)
        lines.append(f"| {what}, {left.shape[0]}x{left.shape[1]} | OpenCV SGBM (grey, 3-way, "
                     f"disparities 0-{top}) | {reference:.3f} | 1.0 | {peak_mb():.0f} |")
        calls = {"lsn.fuse(model=net)": lambda: lsn.fuse(left, right, lidar, model=net,
                                                           progress=False),
                 "lsn.fuse (network built inside)": lambda: lsn.fuse(left, right, lidar,
                                                                       progress=False)}
        for name, call in calls.items():
            seconds = median_seconds(call, args.repeats)
            lines.append(f"| {label} | {name} | {seconds:.3f} | {seconds / reference:.1f} | "
                         f"{peak_mb():.0f} |")
        called = stages(left, right, lidar, progress=False)
        details = stages(left, right, lidar, model=net, progress=False, return_details=True)
        profiles.update({label: called, f"{label}, details": details})
        stage_lines += ["", f"Stages of one call on {label} under cProfile (range: "
                        f"{chosen_range.max_disparity} px from the {chosen_range.source}): "
                        "lsn.fuse as a user calls it, and with return_details=True, model=net "
                        "(lsn infer's call):", "",
                        *_stage_table({"as called": called, "details": details})]
    lines += kept_memory_rows(chosen[0], tops[0], net, args.repeats)
    text = "\n".join(lines + stage_lines + [f"\n({note})" for note in notes])
    print(text)
    if args.plot:
        from lsn.io import write_image
        from lsn.viz import stacked_bars

        bars = {name: {stage: seconds[stage] for stage in (*STAGES, "other")}
                for name, seconds in profiles.items()}
        write_image(args.plot, stacked_bars(bars, title=f"lsn.fuse by stage, {args.threads} "
                                            f"threads (cProfile, one call)", y_title="seconds"))
    return text


if __name__ == "__main__":
    main()
