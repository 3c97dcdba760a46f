"""Train the learned merge on every kind of tune data and choose it group by group (issue 37).

Every tune version is run once through :func:`lsn.fuse` (the rule's merge; its maps cached in
``--cache``): the tune drives' KITTI 2015 frames with their real scans (64, 32 and 16 beams),
the indoor and other scenes with ground truth under each simulated Lidar error model of
:data:`lsn.data.noise.ERROR_MODELS` (``--lines``, ``--seeds``), and the KITTI object frame
with held-out beams. Then a :class:`lsn.merging.merge_model.MergeNet` is trained without each
held-out group and judged on it (:func:`lsn.merging.fit.leave_one_group_out`): each drive,
each other scene, each error model. A line per group gives the rule's, the learned merge's,
the network's and the oracles' mean bad-3 and D1; the learned merge may replace the rule only
where it is worse on no group. The held-out probabilities of what each merge took give the
calibration (isotonic, per source). Finally one is trained on every tune version and written
with what it was fitted for (the network's weights, the matcher, the scale, the Lidar kinds),
its settings, calibration and figures (``--out``, a safetensors file and the JSON beside it).
The report split is never read.

    python examples/train_merge.py --out lsn/weights/merge-learned.safetensors
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from lsn.data.noise import ERROR_MODELS
from lsn.data.validation import validation_scenes
from lsn.merging.calibration import apply
from lsn.merging.fit import (calibration, leave_one_group_out, maps_stamp, margin_key,
                             train_members, version_maps)
from lsn.merging.merge_model import ensemble_state
from lsn.metrics import expected_calibration_error

KEYS = ("rule", "learned", "network", "oracle", "oracle3")

NOTES = ("The learned merge and the scorer of the rule's choice (lsn.merging, issue 37): "
         "trained by `{command}` on the tune split only (the report split never read): the "
         "tune drives' KITTI 2015 frames with their real scans, the other tune scenes under "
         "each simulated Lidar error model. 'versions' holds every held-out group's figures "
         "(leave one drive, scene or error model out); settings.margin ({margin}: towards "
         "the network, towards the other candidate) is, of the margins worse than the rule on "
         "no group, the one with the lowest bad-3: where the model's choice is not that far "
         "from one half the rule's choice stands. 'fitted for' says what it was "
         "fitted on; 'calibration' holds the isotonic curves of the held-out pixels (key "
         "'rule' for the rule's choice, 'learned' for the choice alone).")


def tune_maps(args: argparse.Namespace) -> list:
    """The maps of every tune version: each error model's simulated Lidars (the real scans'
    versions once, with the first)."""
    maps, seen = [], set()
    for noise in args.error_models:
        found = version_maps(lambda seed, noise=noise: validation_scenes(
            split="tune", lines=args.lines, seed=seed, noise=noise), args.cache, args.seeds)
        maps += [m for m in found if m.name not in seen]
        seen |= {m.name for m in found}
    return maps


def group_lines(rows: dict, keys: tuple[str, ...] = KEYS) -> tuple[list[str], dict]:
    """A markdown line per held-out group (mean over its versions) and the figures by kind
    (mean over groups), with the groups where each learned merge is worse than the rule."""
    lines = ["| held out | versions | " + " | ".join(f"{k} bad-3" for k in keys) + " | "
             + " | ".join(f"{k} D1" for k in keys) + " |", "|" + " --- |" * (2 + 2 * len(keys))]
    figures: dict = {}
    for fold, versions in rows.items():
        means = {k: float(np.mean([v[k] for v in versions.values()]))
                 for k in keys + tuple(f"{k} d1" for k in keys)}
        lines.append(f"| {fold} | {len(versions)} | " + " | ".join(
            f"{means[k]:.4f}" for k in keys) + " | " + " | ".join(
            f"{means[k + ' d1']:.4f}" for k in keys) + " |")
        kind = fold.partition("/")[0]
        figures.setdefault(kind, {"groups": {}})["groups"][fold] = means
    for kind, entry in figures.items():
        groups = entry["groups"].values()
        entry["mean"] = {k: float(np.mean([g[k] for g in groups])) for k in next(iter(groups))}
        entry["worse than the rule"] = {
            key: {metric: [f for f, g in entry["groups"].items()
                           if g[f"{key}{suffix}"] > g[f"rule{suffix}"]]
                  for metric, suffix in (("bad-3", ""), ("D1", " d1"))}
            for key in keys if key.startswith("learned")}
    return lines, figures


def margin_grid(values: list[float]) -> list[tuple[float, float]]:
    """Every ``(towards the network, towards the other candidate)`` pair of ``values``."""
    return [(up, down) for up in sorted(values) for down in sorted(values)]


def choose_margin(figures: dict, grid: list[tuple[float, float]]
                  ) -> tuple[tuple[float, float] | None, bool]:
    """The learned merge to ship: of the choice alone (None) and the margins of ``grid``,
    those worse than the rule (bad-3 or D1) on no held-out group of any kind, the one with
    the lowest bad-3 (the mean over the kinds of the mean over their groups); with none such,
    the one worse on the fewest groups. Returns ``(margin or None, whether it is worse on no
    group)``."""
    options = [None] + list(grid)
    worse, mean = {}, {}
    kinds = [entry for entry in figures.values() if "groups" in entry]
    for option in options:
        key = margin_key(option)
        worse[option] = sum(len(groups) for entry in kinds
                            for groups in entry["worse than the rule"][key].values())
        mean[option] = float(np.mean([entry["mean"][key] for entry in kinds]))
    clean = [o for o in options if worse[o] == 0]
    if clean:
        return min(clean, key=lambda o: mean[o]), True
    return min(options, key=lambda o: (worse[o], mean[o])), False


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--lines", type=int, nargs="+", default=[64, 16])
    parser.add_argument("--error-models", nargs="+", default=list(ERROR_MODELS))
    parser.add_argument("--cache", default="runs/merge-cache-tune")
    parser.add_argument("--hidden", type=int, default=32)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--pixels", type=int, default=2500, help="samples of each version")
    parser.add_argument("--margins", type=float, nargs="*", default=[0.2, 0.3, 0.4, 0.45],
                        help="also judge the learned choice overruling the rule only where "
                        "it is this sure: every pair (up, down) of these values, the network "
                        "taken where the rule did not above 1/2 + up, the other candidate "
                        "where the rule took the network below 1/2 - down")
    parser.add_argument("--members", type=int, default=1,
                        help="an ensemble of this many nets, each from its own seed (samples "
                        "and initial weights), their probabilities averaged")
    parser.add_argument("--out", default=None, help="write the final merge here (safetensors)")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    maps = tune_maps(args)
    settings = {"hidden": args.hidden, "steps": args.steps, "pixels_per_version": args.pixels,
                "members": args.members}
    started = time.perf_counter()
    grid = margin_grid(args.margins)
    held_out = leave_one_group_out(maps, args.pixels, hidden=args.hidden, steps=args.steps,
                                   margins=grid, members=args.members)
    keys = KEYS + tuple(margin_key(m) for m in grid)
    lines, figures = group_lines(held_out.rows, keys)
    print("\n".join(lines))
    for kind, entry in figures.items():
        mean = entry["mean"]
        print(f"{kind}: mean over {len(entry['groups'])} groups: " + ", ".join(
            f"{k} {mean[k]:.4f} / D1 {mean[k + ' d1']:.4f}" for k in keys)
            + f"; worse than the rule on {entry['worse than the rule']}")
    print(f"({time.perf_counter() - started:.0f} s)")
    margin, qualifies = choose_margin(figures, grid)
    settings["margin"] = None if margin is None else list(margin)
    figures["chosen"] = {"margin": settings["margin"],
                         "worse than the rule on no group": qualifies}
    print(f"chosen: {margin_key(margin)}; "
          f"{'worse than the rule on no held-out group' if qualifies else 'worse than the rule on some group: not to be the default'}")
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
    command = "python examples/train_merge.py " + " ".join(
        sys.argv[1:] if argv is None else argv)
    out = {"notes": NOTES.format(command=command, margin=margin),
           "figures": figures, "versions": held_out.rows, "settings": settings,
           "calibration": curves,
           "fitted for": {
               **maps_stamp(), "scale": 1.0,
               "lidar": ["real KITTI HDL-64E scans (64, 32, 16 beams)",
                         *[f"simulated: {m}" for m in args.error_models]]},
           "data": {"split": "tune", "lines": args.lines, "seeds": args.seeds,
                    "error models": args.error_models,
                    "versions": [m.name for m in maps]}}
    if args.out:
        from safetensors.torch import save

        from lsn.files import atomic_write_bytes

        nets = train_members(maps, args.pixels, args.members, hidden=args.hidden,
                             steps=args.steps)
        path = Path(args.out)
        atomic_write_bytes(path, save(ensemble_state(nets)))
        atomic_write_bytes(path.with_suffix(".json"), (json.dumps(out, indent=1) + "\n").encode())
        print(f"wrote {path} and {path.with_suffix('.json')}")
    return out


if __name__ == "__main__":
    main()
