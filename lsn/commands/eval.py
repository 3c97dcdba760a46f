"""``lsn eval``: a model on a dataset with ground truth -> the paper's metric table."""

from __future__ import annotations

import argparse
import inspect
import json
from pathlib import Path

from lsn.commands import UsageError, add_runtime_options, apply_runtime_options
from lsn.commands.model_options import (add_model_options, check_model_options,
                                        load_model_from_args)

NAME = "eval"
HELP = "evaluate a model on a dataset with ground truth: the paper's metric table (and JSON)"
EXAMPLE = """lsn eval kitti2015 data/kitti2015 --checkpoint runs/a/last.pt --json k15.json
lsn eval kitti2015 data/kitti2015 --classical none      # the network alone (lsn.predict)
lsn eval kitti141 data/kitti_raw --arg stereo_root=data/kitti2015 --arg pairs=kitti141.txt
lsn eval kitti2015 data/kitti2015 --protocol paper   # the paper's Table 1 (its own protocol)
lsn eval middlebury data/MiddEval3/trainingQ --arg 'scenes=["Adirondack"]' --scale 0.5
lsn eval folder my_rig/ --arg focal=721.5 --arg baseline=0.54   # needs gt_left/*.png
lsn eval synthetic --arg length=50 --arg seed=1000 --arg 'size=[192,384]'  # generated: no folder"""


def _dataset_names() -> list[str]:
    import lsn.data  # noqa: F401  (registers the datasets)
    from lsn.config.registries import DATASETS

    return DATASETS.names()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", help="dataset name: " + ", ".join(_dataset_names()))
    parser.add_argument("root", nargs="?", default=None,
                        help="the dataset's folder (its first argument: root, or raw_root for "
                        "kitti141 and depth_root for kitti_depth_completion); none for the "
                        "generated synthetic scenes")
    parser.add_argument("--arg", action="append", default=[], metavar="KEY=VALUE",
                        help="another keyword argument of the dataset, VALUE as JSON or a "
                        "plain string (e.g. --arg split=training --arg 'ids=[46]'); repeatable")
    parser.add_argument("--json", default=None, metavar="OUT.json",
                        help="also write the results (both averages, every region, per-image "
                        "metrics) as JSON, atomically")
    parser.add_argument("--max-frames", type=int, default=None,
                        help="evaluate only the first N frames with ground truth")
    parser.add_argument("--protocol", choices=("lsn", "paper"), default="lsn",
                        help="lsn (default): every metric, region (all, noc, occ) and average; "
                        "paper: the authors' own evaluation (Inference_kitti141.m) as the "
                        "paper's Table 1: non-occluded ground truth, KITTI's > 2/3/5 px & > 5 "
                        "%% rule, Abs Rel and delta < 1.25 with KITTI's fixed camera "
                        "f(width), B = 0.54 m for KITTI-sized frames, averaged per image")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_model_options(parser)
    add_runtime_options(parser)


def parse_dataset_args(name: str, root: str | None, pairs: list[str]) -> dict:
    """``{first parameter: root, key: value...}`` for ``DATASETS[name]`` (no root for a
    generated dataset, whose first parameter is not a folder)."""
    from lsn.config.registries import DATASETS

    if name not in _dataset_names():
        raise UsageError(f"DATASET: unknown dataset {name!r}; expected one of "
                         + ", ".join(_dataset_names()))
    params = [p for p in inspect.signature(DATASETS.get(name).component).parameters
              if p != "transform"]
    folder = bool(params) and params[0].endswith("root")
    if not folder and root is not None:
        raise UsageError(f"ROOT: dataset {name!r} is generated and takes no folder, got "
                         f"{root!r}; give its options with --arg KEY=VALUE")
    args: dict = {}
    if folder:
        if root is None:
            raise UsageError(f"ROOT: dataset {name!r} needs its folder ({params[0]})")
        if not Path(root).exists():
            raise UsageError(f"ROOT: folder {root!r} does not exist")
        args[params[0]] = root
    for pair in pairs:
        key, sep, value = pair.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or not key:
            raise UsageError(f"--arg: expected KEY=VALUE, got {pair!r}")
        if key not in params:
            raise UsageError(f"--arg: dataset {name!r} has no argument {key!r}; it takes "
                             + ", ".join(params))
        try:
            args[key] = json.loads(value)
        except json.JSONDecodeError:
            args[key] = value
    return args


def run(args: argparse.Namespace) -> int:
    from lsn.files import atomic_write_bytes
    from lsn.evaluation import evaluate_model, format_table
    from lsn.training.run_spec import make_dataset

    check_model_options(args)
    if args.max_frames is not None and args.max_frames < 1:
        raise UsageError(f"--max-frames: expected a positive number, got {args.max_frames}")
    dataset_args = parse_dataset_args(args.dataset, args.root, args.arg)
    dataset = make_dataset(args.dataset, dataset_args, label="--arg")
    device = apply_runtime_options(args)
    net = load_model_from_args(args, device)
    results = evaluate_model(net, dataset, max_frames=args.max_frames, bf16=args.bf16,
                             clean_lidar=args.clean_lidar, scale=args.scale,
                             classical=None if args.classical == "none" else args.classical,
                             progress=not args.no_progress, protocol=args.protocol)
    results["dataset"] = {"name": args.dataset, "args": dataset_args}
    results["checkpoint"] = args.checkpoint or "default"
    scored = ("the network alone (lsn.predict)" if args.classical == "none" else
              f"lsn.fuse, merged with {args.classical}")
    print(format_table(results, title=f"{args.dataset} ({results['frames']} frames, "
                       f"{results['seconds']:.1f} s): {scored}"))
    if args.json is not None:
        atomic_write_bytes(args.json, (json.dumps(results, indent=2) + "\n").encode())
        print(f"wrote {args.json}")
    return 0
