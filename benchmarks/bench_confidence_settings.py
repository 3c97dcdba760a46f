"""Where does lsn.fuse's confidence hold? Its calibration in each setting a user can choose
(issue 38).

For each setting below (lsn.fuse's defaults, then one option changed at a time), every tune
version at 64 beams (the protocol's simulated Lidar on the Middlebury, ETH3D and KITTI 2012
scenes, the real scans of the tune drives and of KITTI 000000) is fused with
``return_details=True`` (inside :func:`lsn.pipeline.confidence_domain.measuring`, so the
confidence is given wherever it would be withheld), and ``FuseResult.confidence`` is judged
on the judged pixels: "right" is within 3 px of the truth. Per setting and domain (driving:
the KITTI collections; indoor: the rest, Middlebury and ETH3D's terrace): the expected
calibration error (10 bins, 20,000 pixels drawn from each version, each version weighted alike), the worst bin's gap (|share
right - mean p| over bins holding at least 1% of the pixels), and what ``--min-confidence
0.3`` does there (the share of pixels kept, bad-3 of the kept against bad-3 of all).

``--record`` writes the settings, their errors and whether each holds (every domain's ECE
at most :data:`lsn.pipeline.confidence_domain.MAX_ECE`) into the shipped merge's file, which
:func:`lsn.fuse` reads to give or withhold its confidence. Each version's pixels are kept in
``--cache`` (a rerun resumes).

    python benchmarks/bench_confidence_settings.py --cache /work/runs/confidence-settings \\
        --json docs/confidence-settings.json --record
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

import lsn
from lsn.data.validation import validation_scenes
from lsn.factory import create_model
from lsn.files import atomic_write_bytes
from lsn.merging.calibration import WITHIN
from lsn.metrics import expected_calibration_error, reliability
from lsn.pipeline import confidence_domain
from lsn.pipeline.fusion import CLASSICAL_MATCHER, GUIDE_LIDAR, MERGE, MODEL

SETTINGS = {
    "defaults": {},
    "scale 0.5": {"scale": 0.5},
    "classical sgbm": {"classical": "sgbm"},
    "no classical": {"classical": None},
    "no Lidar": {"lidar": False},
    "guide verified": {"guide_lidar": "verified"},
    "guide raw": {"guide_lidar": "raw"},
    "merge confidence": {"merge": "confidence"},
}
"""Each setting: the options of lsn.fuse it changes from the defaults (``lidar``: whether the
scan is given)."""

PIXELS = 20000
"""Judged pixels drawn from each version."""

MIN_CONFIDENCE = 0.3
"""The ``--min-confidence`` judged per domain (the README's example)."""

DRIVING = ("kitti2012", "kitti2015_scans", "kitti_object")
"""The collections of the driving domain; the rest are indoor."""


def version_pixels(scene, options: dict, net, cache: Path) -> dict[str, np.ndarray]:
    """One version under one setting: the drawn judged pixels' error (px) and confidence."""
    path = cache / (scene.name.replace("/", "_") + ".npz")
    if path.is_file():
        return dict(np.load(path))
    options = dict(options)
    lidar = scene.lidar_input() if options.pop("lidar", True) else {}
    with confidence_domain.measuring():
        result = lsn.fuse(scene.left, scene.right, **lidar, model=net, progress=False,
                          return_details=True, **options)
    judged = scene.gt > 0
    error = np.abs(result.disparity - scene.gt)[judged]
    p = result.confidence[judged]
    pick = np.random.default_rng(0).choice(error.size, min(PIXELS, error.size), replace=False)
    found = {"error": error[pick].astype(np.float32), "p": p[pick].astype(np.float32)}
    cache.mkdir(parents=True, exist_ok=True)
    with open(path.with_suffix(".tmp"), "wb") as handle:
        np.savez(handle, **found)
    path.with_suffix(".tmp").replace(path)
    return found


def judge(pixels: list[dict[str, np.ndarray]]) -> dict[str, float]:
    """One domain's calibration and what ``--min-confidence`` does there."""
    error = np.concatenate([v["error"] for v in pixels])
    p = np.clip(np.concatenate([v["p"] for v in pixels]), 0.0, 1.0)
    right = error <= WITHIN
    mean_p, share, count = reliability(p, right)
    filled = count >= 0.01 * count.sum()
    kept = p >= MIN_CONFIDENCE
    return {"ece": expected_calibration_error(p, right),
            "worst bin": float(np.nanmax(np.abs(share - mean_p)[filled])),
            "worst bin at": float(mean_p[filled][np.nanargmax(np.abs(share - mean_p)[filled])]),
            f"kept at {MIN_CONFIDENCE}": float(kept.mean()),
            f"bad-3 kept at {MIN_CONFIDENCE}": float(1.0 - right[kept].mean()) if kept.any()
            else float("nan"),
            "bad-3 all": float(1.0 - right.mean()), "versions": len(pixels)}


def call_setting(net, options: dict) -> dict:
    """The :func:`lsn.pipeline.confidence_domain.setting` of a call with ``options``."""
    return confidence_domain.setting(
        net, options.get("classical", CLASSICAL_MATCHER), options.get("merge", MERGE),
        scale=options.get("scale", 1.0), lidar=options.get("lidar", True),
        guide_lidar=options.get("guide_lidar", GUIDE_LIDAR), bf16=False, clean_lidar=None)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cache", type=Path, required=True)
    parser.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS))
    parser.add_argument("--json", type=Path, default=None, help="write the figures here")
    parser.add_argument("--record", action="store_true",
                        help="record the settings in lsn/weights/merge-learned.json")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    net = create_model(MODEL, pretrained=True).eval()
    scenes = validation_scenes(split="tune", lines=(64,), real_lines=(64,))
    figures, records = {}, []
    for name in args.settings:
        options = SETTINGS[name]
        domains: dict[str, list] = {"driving": [], "indoor": []}
        for scene in scenes:
            domain = "driving" if scene.name.split("/")[0] in DRIVING else "indoor"
            domains[domain].append(version_pixels(scene, options, net,
                                                  args.cache / name.replace(" ", "-")))
            print(f"{name}: {scene.name}", file=sys.stderr, flush=True)
        figures[name] = {d: judge(v) for d, v in domains.items()}
        ece = {d: f["ece"] for d, f in figures[name].items()}
        records.append({"name": name, "setting": call_setting(net, options), "ece": ece,
                        "holds": all(e <= confidence_domain.MAX_ECE for e in ece.values())})
    print(f"\ntune split, {len(scenes)} versions at 64 beams; --min-confidence {MIN_CONFIDENCE}")
    print("| setting | domain | ECE | worst bin (at p) | kept | bad-3 kept / all | holds |\n"
          "| --- | --- | --- | --- | --- | --- | --- |")
    for record in records:
        for domain, f in figures[record["name"]].items():
            print(f"| {record['name']} | {domain} | {f['ece']:.3f} | {f['worst bin']:.3f} "
                  f"({f['worst bin at']:.2f}) | {f[f'kept at {MIN_CONFIDENCE}']:.2f} | "
                  f"{f[f'bad-3 kept at {MIN_CONFIDENCE}']:.4f} / {f['bad-3 all']:.4f} | "
                  f"{'yes' if record['holds'] else 'no'} |")
    if args.json is not None:
        atomic_write_bytes(args.json, (json.dumps({"figures": figures, "records": records},
                                                  indent=1) + "\n").encode())
    if args.record:
        meta = json.loads(confidence_domain.RECORD.read_text())
        meta[confidence_domain.KEY] = records
        atomic_write_bytes(confidence_domain.RECORD, (json.dumps(meta, indent=1) + "\n").encode())
    return 0


if __name__ == "__main__":
    sys.exit(main())
