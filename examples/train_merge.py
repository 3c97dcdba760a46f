"""Train the learned merge on the tune split and judge it scene by scene (issue 30).

Every tune scene version (the simulated Lidar at ``--lines`` and ``--seeds``, the real scan's
versions) is run once through :func:`lsn.fuse` (the rule's merge; its maps cached in
``--cache``); then, for each tune scene, a :class:`lsn.merging.learned.MergeNet` is trained on
the other scenes and judged on it (leave-one-scene-out: bad-3 of the rule, the learned merge
and the oracles, the per-pixel best of the two estimates and of the three candidates). The
held-out probabilities of what each merge took give the calibration (isotonic, per source:
:func:`lsn.merging.fit.calibration`), and their expected calibration error before it is
printed. Finally one is trained on every tune scene and written with its data, settings,
calibration and figures (``--out``, a safetensors file and the JSON beside it). The report
split is never read.

    python examples/train_merge.py --out lsn/weights/merge-learned.safetensors
    python examples/train_merge.py --raw 2   # + every 2nd kitti_raw_train frame (sparse labels)
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from lsn.data import sample_data_dir
from lsn.data.kitti import KittiRaw
from lsn.data.validation import holdout_scenes, validation_scenes
from lsn.merging.calibration import apply
from lsn.merging.fit import (cached, calibration, leave_one_scene_out, samples, scene_maps,
                             train, version_maps)
from lsn.metrics import expected_calibration_error


def raw_maps(args: argparse.Namespace) -> list:
    """Training frames of ``kitti_raw_train`` (every ``--raw``-th), each with every 5th beam of
    its real scan held out as sparse labels (:func:`lsn.data.validation.holdout_scenes`, 64
    input beams): real driving scenes, never judged."""
    if not args.raw:
        return []
    data = KittiRaw(sample_data_dir() / "kitti_raw_train")
    maps = []
    for index in range(0, len(data), args.raw):
        name = f"train/{data.frames[index].name}"
        maps.append(cached(args.cache, name, lambda: _frame_maps(data, index, name)))
    return maps


def _frame_maps(data, index, name):
    scene = holdout_scenes(data, index, real_lines=(64,), name=name)[0]
    return scene_maps(scene)


def by_scene(rows: dict, key: str) -> float:
    """Mean over scenes of each scene's mean over its versions."""
    scenes: dict[str, list[float]] = {}
    for version, row in rows.items():
        scenes.setdefault(version.partition("@")[0], []).append(row[key])
    return float(np.mean([np.mean(v) for v in scenes.values()]))


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--lines", type=int, nargs="+", default=[64, 16])
    parser.add_argument("--cache", default="runs/merge-cache")
    parser.add_argument("--hidden", type=int, default=32)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--pixels", type=int, default=5000, help="samples of each version")
    parser.add_argument("--raw", type=int, default=0, metavar="N",
                        help="also train on every N-th frame of kitti_raw_train, its held-out "
                        "beams as labels (0: none)")
    parser.add_argument("--out", default=None, help="write the final merge here (safetensors)")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    maps = version_maps(lambda seed: validation_scenes(split="tune", lines=args.lines, seed=seed),
                        args.cache, args.seeds)
    extra = raw_maps(args)
    settings = {"hidden": args.hidden, "steps": args.steps, "pixels_per_version": args.pixels}
    started = time.perf_counter()
    held_out = leave_one_scene_out(maps, args.pixels, extra, hidden=args.hidden,
                                   steps=args.steps)
    rows = held_out.rows
    kinds = ("rule", "learned", "oracle", "oracle3")
    print("| version | " + " | ".join(kinds) + " |\n|" + " --- |" * (len(kinds) + 1))
    for version, row in rows.items():
        print(f"| {version} | " + " | ".join(f"{row[k]:.4f}" for k in kinds) + " |")
    figures = {k: by_scene(rows, k) for k in kinds}
    gap = figures["rule"] - figures["oracle3"]
    figures["gap closed"] = (figures["rule"] - figures["learned"]) / gap if gap > 0 else 0.0
    print(f"\nleave-one-scene-out, mean bad-3 over {len({v.partition('@')[0] for v in rows})} "
          f"tune scenes: " + ", ".join(f"{k} {figures[k]:.4f}" for k in kinds)
          + f"; gap to the 3-candidate oracle closed: {figures['gap closed']:.0%} "
          f"({time.perf_counter() - started:.0f} s)")
    curves = calibration(held_out)
    for merge, sources in held_out.taken.items():
        p = np.concatenate([np.concatenate(v[0]) for v in sources.values()])
        right = np.concatenate([np.concatenate(v[1]) for v in sources.values()])
        fitted = np.concatenate([apply(np.concatenate(v[0]), curves[merge][name])
                                 if name in curves[merge] else np.concatenate(v[0])
                                 for name, v in sources.items()])
        figures[f"ece {merge} raw"] = expected_calibration_error(p, right)
        figures[f"ece {merge} calibrated (in sample)"] = expected_calibration_error(fitted, right)
        print(f"{merge}: held-out ECE raw {figures[f'ece {merge} raw']:.4f}, calibrated on the "
              f"same pixels {figures[f'ece {merge} calibrated (in sample)']:.4f}")
    out = {"figures": figures, "versions": rows, "settings": settings, "calibration": curves,
           "data": {"split": "tune", "lines": args.lines, "seeds": args.seeds,
                    "versions": [m.name for m in maps],
                    "training frames": [m.name for m in extra]}}
    if args.out:
        from safetensors.torch import save_file

        net = train(*samples(maps + extra, args.pixels), hidden=args.hidden, steps=args.steps)
        path = Path(args.out)
        save_file({k: v.contiguous() for k, v in net.state_dict().items()}, str(path))
        path.with_suffix(".json").write_text(json.dumps(out, indent=1) + "\n")
        print(f"wrote {path} and {path.with_suffix('.json')}")
    return out


if __name__ == "__main__":
    main()
