"""Speed of the classical matchers: census SGM (lsn.classical.census_sgm) against OpenCV SGBM.

On a KITTI frame (the shared ``kitti_object/training`` frame 000000 with its real scan
projected as the guidance, 375 x 1242, 192 disparities) it times, in one process:

- OpenCV SGBM on the grey pair (3-way, block 5: the usual KITTI baseline), once per run;
- ``census-sgm`` with guidance, 4 and 8 paths, the whole call: the left view (what
  :func:`lsn.fuse` asks for; the right one is found too, for the check, without its
  confidence) and both views, at its default backend (numba on the CPU where it is
  importable; :attr:`CensusSGM.backend`);
- the default's left view by each backend, compiled (numba) and torch, in alternating calls
  (numba, torch, numba, ...: the machine's load falls on both alike), with the ratio of the
  medians; and stage by stage for each (census, cost volume, guidance, aggregation, both
  winners, speckle filter: each stage's function timed by cProfile in one call; numba makes
  each pixel's cost on the paths, never a volume: its aggregation holds that and both
  winners);

each the median of ``--repeats`` runs after a warm-up, with the ratio to SGBM's median, and
the process's peak resident memory after each configuration (its growth is what the
matcher took at most). The numba kernels run on torch's ``--threads`` (at most
``NUMBA_NUM_THREADS``). Without the shared data a synthetic textured pair of that size
stands in.

    python benchmarks/bench_classical.py --threads 2
"""

from __future__ import annotations

import argparse
import resource
import statistics
import time
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from lsn.classical.census_sgm import CensusSGM


def kitti_frame() -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """(left, right, lidar, what): the shared KITTI frame with its scan, or a synthetic pair."""
    from lsn.data import sample_data_dir

    root = sample_data_dir()
    frame = None if root is None else Path(root) / "kitti_object" / "training"
    if frame is None or not (frame / "velodyne" / "000000.bin").exists():
        rng = np.random.default_rng(0)
        base = (rng.random((375, 1242 + 40, 3)) * 255).astype(np.uint8)
        lidar = np.where(rng.random((375, 1242)) < 0.05, 40.0, 0.0).astype(np.float32)
        return base[:, :1242], base[:, 40:], lidar, "synthetic 375x1242 pair, shift 40 px"
    from lsn.data import read_calibration
    from lsn.pipeline.inputs import lidar_maps_from_points
    from lsn.io import read_image, read_points, to_uint8

    left, right = (to_uint8(read_image(frame / side / "000000.png"), side)
                   for side in ("image_2", "image_3"))
    calib = read_calibration(frame / "calib" / "000000.txt")
    lidar, _ = lidar_maps_from_points(read_points(frame / "velodyne" / "000000.bin"), calib,
                                      left.shape[:2])
    lidar = lidar[0, 0].numpy() if isinstance(lidar, torch.Tensor) else np.asarray(lidar)
    return left, right, lidar, "KITTI object 000000 with its real scan"


def median_seconds(call: Callable[[], object], repeats: int) -> float:
    call()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def alternating(calls: dict[str, Callable[[], object]], repeats: int) -> dict[str, list[float]]:
    """Seconds of each of ``calls``, called in turn ``repeats`` times (after a warm-up of
    each: numba compiles, or loads its cache, on the first call)."""
    for call in calls.values():
        call()
    times: dict[str, list[float]] = {name: [] for name in calls}
    for _ in range(repeats):
        for name, call in calls.items():
            start = time.perf_counter()
            call()
            times[name].append(time.perf_counter() - start)
    return times


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def opencv_sgbm(max_disparity: int) -> cv2.StereoSGBM:
    """OpenCV's SGBM, the usual KITTI baseline (3-way, block 5), searching disparities 0 to
    ``max_disparity`` px (rounded up to a multiple of 16 disparities); call ``.compute`` on
    the grey pair."""
    import cv2

    return cv2.StereoSGBM_create(0, 16 * -(-(max_disparity + 1) // 16), 5, 600, 2400, 1,
                                 0, 10, 100, 2, cv2.STEREO_SGBM_MODE_SGBM_3WAY)


STAGES = {"census": ("census", "census_codes"), "cost volume": ("census_cost",),
          "guidance": ("guidance",), "aggregation": ("aggregate", "match"),
          "winners": ("winner",), "speckle filter": ("_speckles",)}
"""Stage -> the functions of lsn.classical.census_sgm (torch) and census_sgm_numba that do
it; a stage's time leaves out the other stages' functions it calls (torch's
``census_cost`` calls ``census``; numba's ``match`` makes its own censuses, and each pixel's
cost on the paths, and finds both winners: its aggregation row holds the cost volume's
work)."""


def stages(matcher: CensusSGM, left: np.ndarray, right: np.ndarray, lidar: np.ndarray,
           max_disparity: float) -> dict[str, float]:
    """Seconds of each stage of one ``matcher(...)`` call: the cumulative time of each stage's
    function under cProfile (the call itself, not a copy of its steps), and the call's whole."""
    import cProfile
    import pstats

    profile = cProfile.Profile()
    start = time.perf_counter()
    profile.runcall(matcher, left, right, max_disparity, lidar)
    whole = time.perf_counter() - start
    stats = pstats.Stats(profile).stats  # (file, line, name) -> (cc, nc, tt, ct, callers)
    ours = {key: stage for key in stats for stage, names in STAGES.items()
            if key[2] in names and key[0].endswith(("census_sgm.py", "census_sgm_numba.py"))}
    out = dict.fromkeys(STAGES, 0.0)
    for key, stage in ours.items():
        out[stage] += stats[key][3]
        for caller, (_, _, _, within) in stats[key][4].items():  # less it, from its caller's
            if ours.get(caller, stage) != stage:
                out[ours[caller]] -= within
    out["whole call (profiled)"] = whole
    return out


def main(argv: list[str] | None = None) -> str:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--max-disparity", type=int, default=191)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    import cv2

    cv2.setNumThreads(args.threads)
    left, right, lidar, what = kitti_frame()
    grey = [cv2.cvtColor(x, cv2.COLOR_RGB2GRAY) for x in (left, right)]
    sgbm = opencv_sgbm(args.max_disparity)
    base_mb = peak_mb()
    reference = median_seconds(lambda: sgbm.compute(*grey), args.repeats)
    lines = [f"{what}, {left.shape[0]}x{left.shape[1]}, disparities 0-{args.max_disparity}, "
             f"{args.threads} threads, median of {args.repeats}", "",
             "| matcher | seconds | x OpenCV SGBM | peak RSS, MB |", "| --- | --- | --- | --- |",
             f"| OpenCV SGBM (grey, 3-way) | {reference:.3f} | 1.0 | {peak_mb():.0f} |"]
    for paths in (4, 8):
        matcher = CensusSGM(paths=paths)
        for name, call in (("left view (lsn.fuse's call)", matcher), ("both views", matcher.pair)):
            seconds = median_seconds(lambda: call(left, right, args.max_disparity, lidar),
                                     args.repeats)
            lines.append(f"| census-sgm ({matcher.backend}), {paths} paths, guided, {name} | "
                         f"{seconds:.3f} | {seconds / reference:.1f} | {peak_mb():.0f} |")
    backends = {b: CensusSGM(backend=b) for b in ("numba", "torch")
                if b == "torch" or CensusSGM().backend == "numba"}
    times = alternating({b: lambda m=m: m(left, right, args.max_disparity, lidar)
                         for b, m in backends.items()}, args.repeats)
    torch_median = statistics.median(times["torch"])
    lines += ["", f"The default census-sgm's left view by backend, {args.repeats} alternating "
              "calls each:", "", "| backend | median, s | min-max, s | x torch |",
              "| --- | --- | --- | --- |"]
    for b, seconds in times.items():
        lines.append(f"| {b} | {statistics.median(seconds):.3f} | {min(seconds):.3f}-"
                     f"{max(seconds):.3f} | {statistics.median(seconds) / torch_median:.2f} |")
    lines += ["", f"Stages of the default census-sgm ({backends['torch'].spec.paths} paths), one "
              "left-view call under cProfile:", "", "| stage | " + " | ".join(
                  f"{b}, s" for b in backends) + " |", "|" + " --- |" * (len(backends) + 1)]
    profiles = {b: stages(m, left, right, lidar, args.max_disparity) for b, m in backends.items()}
    for name in profiles["torch"]:
        lines.append(f"| {name} | " + " | ".join(f"{p[name]:.3f}" for p in profiles.values())
                     + " |")
    lines.append(f"\n(process peak RSS before the matchers: {base_mb:.0f} MB)")
    text = "\n".join(lines)
    print(text)
    return text


if __name__ == "__main__":
    main()
