"""Does the learned merge's choice carry further with a wider net, longer training or spatial
context? Leave-one-group-out on the tune split (issue 37), the choice alone (no margin).

For each ``--hidden`` x ``--steps`` and each ``--context`` (box windows, px: the mean of
:data:`CONTEXT` channels of the evidence over each window, appended to today's channels; none:
today's evidence), one :class:`~lsn.merging.merge_model.MergeNet` is trained without each
held-out group of ``--kinds`` (:func:`lsn.merging.fit.leave_one_group_out`, every other tune
version in training) and judged on it; a line per setting gives the mean over the groups of
the rule's, the choice's and its ceiling's (``oracle3``, the nearer of the network and the
other candidate) D1 (KITTI's rule) for each kind of group (``train_merge.group_lines``), and
the choice's D1 per group. Reads the maps
``examples/train_merge.py`` cached (``--cache``). Session 23's figures are in
``docs/accuracy.md`` ("how far the choice is from its ceiling").

    python examples/merge_probe.py --hidden 32 64 --steps 300 1000
    python examples/merge_probe.py --context 15,41 41,101
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from lsn.files import atomic_write_bytes
from lsn.merging import fit
from lsn.merging.base import box_mean
from lsn.merging.evidence import FEATURES

CONTEXT = ("gap", "network confidence", "classical valid", "lidar gap network",
           "lidar gap other", "cost gap")
"""The evidence channels whose box means ``--context`` appends."""


def with_context(features: np.ndarray, windows: tuple[int, ...]) -> np.ndarray:
    """(H, W, F) evidence and, for each of ``windows`` (px, odd), the box mean of each
    :data:`CONTEXT` channel (the border mirrored, :func:`lsn.merging.base.box_mean`):
    (H, W, F + len(windows) * len(CONTEXT)) float32."""
    planes = [features]
    for size in windows:
        for name in CONTEXT:
            planes.append(box_mean(features[..., FEATURES.index(name)], size)[..., None])
    return np.concatenate(planes, -1).astype(np.float32)


def windows_of(text: str) -> tuple[int, ...]:
    """``"15,41"`` -> (15, 41); ``"none"`` -> () (today's evidence)."""
    return () if text == "none" else tuple(int(v) for v in text.split(","))


def main(argv: list[str] | None = None) -> dict:
    import train_merge  # beside this script: the tune maps, cached

    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cache", default="runs/merge-cache-tune")
    parser.add_argument("--kinds", nargs="+", default=["drive"],
                        choices=["drive", "scene", "error model"])
    parser.add_argument("--hidden", type=int, nargs="+", default=[32])
    parser.add_argument("--steps", type=int, nargs="+", default=[300])
    parser.add_argument("--context", nargs="+", default=["none"],
                        help="box windows (px) of the context channels, e.g. 15,41; none: "
                        "today's evidence")
    parser.add_argument("--pixels", type=int, default=2500, help="samples of each version")
    parser.add_argument("--json", default=None, help="write every figure here")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    maps = train_merge.tune_maps(argparse.Namespace(
        seeds=[0], lines=[64, 16], error_models=list(train_merge.ERROR_MODELS),
        cache=args.cache))
    evidence = {m.name: m.features for m in maps}
    found: dict = {}
    for text in args.context:
        for m in maps:
            m.features = with_context(evidence[m.name], windows_of(text))
        for hidden in args.hidden:
            for steps in args.steps:
                started = time.perf_counter()
                held = fit.leave_one_group_out(maps, args.pixels, kinds=args.kinds,
                                               hidden=hidden, steps=steps)
                _, figures = train_merge.group_lines(held.rows, ("rule", "learned", "oracle3"))
                name = f"context {text}, {hidden} hidden, {steps} steps"
                found[name] = figures
                for kind, entry in figures.items():
                    print(f"{name}, {kind}: " + ", ".join(
                        f"{k} {entry['mean'][k]:.4f}" for k in ("rule d1", "learned d1",
                                                               "oracle3 d1"))
                          + "; the choice per group: "
                          + ", ".join(f"{g.rsplit('/', 1)[-1]} {v['learned d1']:.4f}"
                                      for g, v in entry["groups"].items())
                          + f" ({time.perf_counter() - started:.0f} s)", flush=True)
                if args.json:
                    atomic_write_bytes(args.json, (json.dumps(found, indent=1) + "\n").encode())
    return found


if __name__ == "__main__":
    main()
