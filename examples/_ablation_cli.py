"""What the ablation examples share: their command line, their scale, training and judging
the rows, and writing the table.

Every example (``feedback_loop.py``, ``losses.py``, ``fusion_strategies.py``,
``plane_fitting.py``) takes the same options::

    python examples/NAME.py [--scale cpu|paper] [--root DIR] [--out DIR] [--table FILE]
                            [--steps N] [--smoke] [--threads N] [--progress]

- ``--scale cpu`` (the default): :func:`lsn.ablation.cpu_scale`, :data:`CPU_STEPS` steps a
  row; ``--root`` is the shared data folder (default: ``lsn.data.sample_data_dir()``).
- ``--scale paper --root /data/kitti``: :func:`lsn.ablation.paper_scale` (the paper's
  network, KITTI odometry, KITTI 141, :data:`PAPER_EPOCHS` epochs).
- ``--out``: where rows train (default ``runs/ablations``, shared by all the examples, so
  that a row two tables have, e.g. the full model, trains once); ``--table``: the markdown
  file (default ``examples/results/NAME.md``), also printed to stdout as it is.
- ``--smoke``: :data:`SMOKE_STEPS` steps, judged on one small validation scene at
  :data:`SMOKE_EVAL_SCALE` size (CPU scale) or with the lite network on crops of
  :data:`SMOKE_CROP` (paper scale), for the test suite.
- ``--threads``: torch's CPU threads (:data:`CPU_THREADS` at CPU scale by default).
"""

from __future__ import annotations

import argparse
import inspect
import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Sequence

import torch

from lsn.ablation import (CPU_SCENES, LABELS, LIDAR_ROW, Row, RunRow, Scale, by_unit,
                          cpu_scale, judge, learning_curves, paper_scale, row_run_spec,
                          row_spec, train_row, trained_runs)
from lsn.data.validation import validation_scenes
from lsn.files import atomic_write_bytes

EXAMPLES = Path(__file__).resolve().parent
REPO = EXAMPLES.parent
ABLATIONS = REPO / "pretraining" / "ablations"
"""Where the committed runs of the CPU-scale tables are (``pretraining/ablations/tables.sh``)."""

NEUTRAL_START = ABLATIONS / "neutral-supervised" / "neutral-supervised.safetensors"
"""The start of every committed table's runs (issues 32 and 41)."""

NEUTRAL_WORDS = (f"the neutral start {NEUTRAL_START.name} (stereo learned from synthetic "
                 "ground truth, never a Lidar input nor a Lidar loss)")

CPU_STEPS = inspect.signature(cpu_scale).parameters["steps"].default
"""Training steps of a row at CPU scale by default: :func:`lsn.ablation.cpu_scale`'s."""

CPU_THREADS = 1
"""Torch threads at CPU scale by default: on the 2 shared cores one thread ran a step of the
lite network 3x faster than two (6-10 s against 20-31 s; two threads wait for each other's
descheduled one)."""

CPU_EVAL_SCALE = 0.5
"""The size the CPU-scale rows are judged at (of the validation scenes' own)."""

PAPER_EPOCHS = 5
"""Epochs of a row at paper scale: the paper shows its 2nd and 5th epoch."""

LINES = 64
"""Beams of the simulated Lidar of the CPU-scale validation scenes."""

SMOKE_STEPS = 1
"""Training steps of a row in smoke mode: one, so that the suite's five smoke runs (14 rows)
take about 3 minutes on 2 loaded cores (each step is 5-10 s of the lite network)."""

SMOKE_SCENES = ("middlebury2001/venus",)
SMOKE_EVAL_SCALE = 0.25
SMOKE_CROP = (128, 256)
"""Paper-scale smoke crops: the smallest the lite network's pyramid pooling trains on."""

SMOKE_MODEL = "lidarstereonet-lite"
"""The network of a paper-scale smoke run (the paper's own is too big for a test)."""

PAPER = "Cheng et al., Noise-Aware Unsupervised Deep Lidar-Stereo Fusion, CVPR 2019"


def parse(name: str, description: str, argv: Sequence[str] | None = None, *,
          extra: Callable[[argparse.ArgumentParser], None] | None = None
          ) -> argparse.Namespace:
    """The options of example ``name`` (see the module), described by the first paragraph of
    ``description`` (the example's docstring), and those ``extra(parser)`` adds; adds
    ``scenes`` and ``eval_scale``, the validation scenes a CPU-scale row is judged on and
    their size."""
    parser = argparse.ArgumentParser(prog=f"examples/{name}.py",
                                     description=" ".join(description.split("\n\n")[0].split()))
    parser.add_argument("--scale", choices=("cpu", "paper"), default="cpu",
                        help="cpu: runs here (default); paper: the paper's settings")
    parser.add_argument("--root", type=Path, default=None,
                        help="paper scale: the KITTI folder (odometry/, raw/, kitti2015/, "
                        "kitti141.txt); CPU scale: the shared data folder (default: "
                        "lsn.data.sample_data_dir())")
    parser.add_argument("--out", type=Path, default=REPO / "runs" / "ablations",
                        help="where the rows train, resumable and shared by the examples "
                        "(default: runs/ablations)")
    parser.add_argument("--table", type=Path, default=EXAMPLES / "results" / f"{name}.md",
                        help=f"the markdown file (default: examples/results/{name}.md)")
    parser.add_argument("--steps", type=int, default=None,
                        help=f"training steps a row (default: {CPU_STEPS} at CPU scale, "
                        f"{PAPER_EPOCHS} epochs at paper scale)")
    parser.add_argument("--smoke", action="store_true",
                        help=f"{SMOKE_STEPS} step(s) a row on a small setting (for the tests)")
    parser.add_argument("--threads", type=int, default=None,
                        help=f"CPU threads for torch (default: {CPU_THREADS} at CPU scale, "
                        "torch's choice at paper scale)")
    parser.add_argument("--progress", action="store_true", help="progress bars on stderr")
    if extra is not None:
        extra(parser)
    args = parser.parse_args(argv)
    args.name = name
    if args.scale == "paper" and args.root is None:
        parser.error("--scale paper needs --root (the KITTI folder)")
    for option in ("steps", "threads"):
        if getattr(args, option) is not None and getattr(args, option) < 1:
            parser.error(f"--{option}: expected a positive number, got {getattr(args, option)}")
    threads = args.threads or (CPU_THREADS if args.scale == "cpu" else None)
    if threads is not None:
        torch.set_num_threads(threads)
    args.scenes = SMOKE_SCENES if args.smoke else CPU_SCENES
    args.eval_scale = SMOKE_EVAL_SCALE if args.smoke else CPU_EVAL_SCALE
    return args


def scale_from(args: argparse.Namespace, *, smoke_model: str = SMOKE_MODEL) -> Scale:
    """The :class:`~lsn.ablation.Scale` the options ask for; in smoke mode at paper scale the
    network is ``smoke_model`` on crops of :data:`SMOKE_CROP`."""
    if args.scale == "cpu":
        steps = SMOKE_STEPS if args.smoke else args.steps or CPU_STEPS
        scale = cpu_scale(steps, shared=args.root, scenes=args.scenes, lines=LINES,
                          eval_scale=args.eval_scale)
        return replace(scale, data=smoke_cache(scale, args)) if args.smoke else scale
    if args.smoke:
        scale = paper_scale(args.root, epochs=1, frames=SMOKE_STEPS)
        return replace(scale, model=smoke_model,
                       data={**smoke_cache(scale, args), "crop": list(SMOKE_CROP)},
                       training=f"smoke test of the paper's setting ({scale.training}) with "
                       f"{smoke_model} on crops of {SMOKE_CROP[0]}x{SMOKE_CROP[1]}")
    scale = paper_scale(args.root, epochs=PAPER_EPOCHS)
    if args.steps is None:
        return scale
    return replace(scale, train={**scale.train, "steps": args.steps},
                   training=f"{scale.training}, cut to {args.steps} steps")


def smoke_cache(scale: Scale, args: argparse.Namespace) -> dict:
    """The scale's data with its superpixels cached in ``args.out``: the rows of a smoke run
    see the same frames, so SLIC runs once a frame. (Smoke runs only: the cache's path is
    part of a row's key, :func:`lsn.ablation.row_key`, so a moved runs folder would train
    its rows again.)"""
    return {**scale.data, "cache_dir": str(Path(args.out).resolve() / "superpixels")}


def with_superpixels(scale: Scale, segments: int) -> Scale:
    """``scale`` with ``segments`` SLIC segments a training frame (itself where it has them)."""
    if scale.data.get("superpixels") == segments:
        return scale
    return replace(scale, data={**scale.data, "superpixels": segments},
                   training=f"{scale.training}, SLIC {segments} segments")


def train_and_judge(rows: Sequence[Row], scale: Scale, args: argparse.Namespace
                    ) -> tuple[dict[str, dict[str, float]], dict[str, torch.nn.Module]]:
    """Every row trained in ``args.out`` (:func:`lsn.ablation.train_row`) and judged by the
    scale: (row name -> {metric: value}, row name -> its trained network, in eval mode)."""
    results, nets = {}, {}
    for row in rows:
        nets[row.name] = train_row(row, scale, args.out, progress=args.progress)
        results[row.name] = scale.evaluate(nets[row.name], row)
    return results, nets


@dataclass(frozen=True)
class Committed:
    """A table's committed runs at CPU scale (issue 32; :mod:`lsn.ablation.runs`).

    Attributes:
        rows: the rows, each a shipped run spec.
        runs: the folder of their runs (``<row.folder>-seed<s>`` in it).
        start: the weights every run starts from; None: the model's initialisation.
        seeds: the training seeds of every row.
        start_words: the start, in words, for the table's note.
    """

    rows: Sequence[RunRow]
    runs: Path
    start: Path | None
    seeds: tuple[int, ...]
    start_words: str


def committed_options(committed: Committed) -> Callable[[argparse.ArgumentParser], None]:
    """The options of an example judging ``committed`` (for :func:`parse`'s ``extra``):
    ``--runs``, ``--seeds`` and ``--split``."""
    def extra(parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--runs", type=Path, default=committed.runs,
                            help="CPU scale: the committed runs (default: %(default)s); an "
                            "unfinished run is trained first, resumed where it stopped")
        parser.add_argument("--seeds", type=int, nargs="+", default=list(committed.seeds),
                            help="CPU scale: the training seeds of every row (default: "
                            f"{' '.join(map(str, committed.seeds))})")
        parser.add_argument("--split", choices=("tune", "report"), default="report",
                            help="CPU scale: the validation scenes judged (default: report; "
                            "the recipes were chosen without them)")
    return extra


def judge_committed(args: argparse.Namespace, committed: Committed,
                    verified: dict[str, str] | None = None, stereo_only: Sequence[str] = ()):
    """The committed runs of ``committed`` (``args.runs``, ``args.seeds``; in smoke mode
    only what is finished, else trained first where unfinished) judged on the ``args.split``
    scenes (smoke: :data:`SMOKE_SCENES`) with their 64-line Lidar, the network alone, at
    ``args.eval_scale``; ``verified`` adds rows (new name -> a row's name) of a row's networks
    judged with a Verify pass at test; the rows ``stereo_only`` are judged without the Lidar
    input. Returns (row -> seed -> network, the scenes, metric
    -> row -> scene -> seed -> value, the note under the table)."""
    nets = trained_runs(committed.rows, args.seeds, args.runs, committed.start,
                        train=not args.smoke, steps=args.steps, progress=args.progress)
    names = list(args.scenes) if args.smoke else None
    split = "smoke" if args.smoke else args.split
    scenes = validation_scenes(args.root, split="all" if args.smoke else args.split,
                               lines=(LINES,), real_lines=(LINES,), seed=0, names=names)
    extra = {name: nets[row] for name, row in (verified or {}).items()}
    judged = by_unit(judge({**nets, **extra}, scenes, scale=args.eval_scale,
                           verified=set(extra), stereo_only=set(stereo_only)),
                     {scene.name: scene.group for scene in scenes})
    units = len(next(iter(judged.values()))[committed.rows[0].name])
    spec = row_run_spec(committed.rows[0])
    data = spec.data
    note = (f"CPU scale: lidarstereonet-lite (D = {spec.model.matching.max_disparity}) from "
            f"{committed.start_words}, {args.steps or spec.train.steps} steps a row, batch 1, crop "
            f"{data.crop[0]}x{data.crop[1]}, lr {spec.train.lr:g}, on {data_words(data)}, "
            f"seeds {' '.join(map(str, args.seeds))}; judged "
            f"on the {len(scenes)} {split} scenes, the network alone with their {LINES}-line "
            f"Lidar, at {args.eval_scale:g}x size (the {LIDAR_ROW} row: the input Lidar on its "
            f"own points); the {units} units of the scenes (a scene, or a drive's frames: "
            f"near-copies, one unit), the mean over units of the mean over their frames and "
            f"seeds [95% interval] (two-stage bootstrap: units, then their frames and seeds).")
    return nets, scenes, judged, note


DATASET_WORDS = {"kitti_raw": "the real KITTI raw frames with their scans",
                 "synthetic": "synthetic scenes (the {noise} Lidar preset)",
                 "middlebury": "the unlabeled Middlebury 2014 pairs"}
"""How the note under a table names a recipe's datasets (``{noise}``: the dataset's own)."""


def data_words(data) -> str:
    """The datasets of a run spec's ``data`` (its dataset and its mix), in words."""
    parts = [(data.dataset, data.args)] + [(p.dataset, p.args) for p in data.mix or ()]
    words = [DATASET_WORDS.get(name, f"the {name} dataset").format(
        noise=args.get("noise", "default")) for name, args in parts]
    return ", ".join(words[:-1]) + " and " + words[-1] if len(words) > 1 else words[0]


CURVE_WINDOW = 100
"""Steps a point of the learning curves averages."""

TERMS = {"loss": "training loss (all terms)",
         "lidar": "Lidar term L_l (frames with Lidar points)",
         "warping": "warping term L_w",
         "plane": "plane fitting term L_p"}


def curves_section(committed: Committed, args: argparse.Namespace,
                   terms: Sequence[str] = ("loss", "lidar")) -> str:
    """The learning curves of the committed runs: each row's ``terms`` (of :data:`TERMS`),
    mean over windows of :data:`CURVE_WINDOW` steps and over the seeds, a markdown section
    (a table a term)."""
    parts = []
    for key in terms:
        curves = learning_curves(committed.rows, args.seeds, args.runs, key=key,
                                 window=CURVE_WINDOW)
        windows = max(len(c) for c in curves.values())
        head = ["row"] + [f"{w * CURVE_WINDOW + 1}-{(w + 1) * CURVE_WINDOW}"
                          for w in range(windows)]
        lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
        for name, curve in curves.items():
            cells = ["-" if math.isnan(v) else f"{v:.4f}" for v in curve]
            lines.append("| " + " | ".join([name] + cells + ["-"] * (windows - len(cells)))
                         + " |")
        parts.append(f"Learning curve, {TERMS[key]}, by steps (mean over the window and the "
                     f"{len(args.seeds)} seeds):\n\n" + "\n".join(lines))
    return "\n\n".join(parts)


DOMAINS = {"driving (KITTI)": lambda name: name.startswith("kitti"),
           "indoor and outdoor (Middlebury, ETH3D)": lambda name: not name.startswith("kitti")}
"""The scenes' two kinds, by name: the driving frames, and the rest."""


def domain_section(rows: Sequence, judged, metric: str = "kitti_bad3") -> str:
    """Each row's ``metric`` on each kind of scene (:data:`DOMAINS`), mean [95% interval], a
    markdown table: the Lidar and the losses act differently on a driving frame's scan than on
    a simulated scan of a close indoor scene."""
    from lsn.ablation.verdicts import cell, interval_ordering

    values = judged[metric]
    names = [row.name for row in rows] + ([LIDAR_ROW] if LIDAR_ROW in values else [])
    counts, cells, verdicts = {}, {name: [] for name in names}, []
    for domain, member in DOMAINS.items():
        part = {name: {s: v for s, v in values[name].items() if member(s)} for name in names}
        counts[domain] = len(part[rows[0].name])
        for name in names:
            cells[name].append(cell(part, name) if part[name] else "-")
        if counts[domain]:
            verdicts.append(f"On the {domain} units alone: "
                            + interval_ordering(rows, {metric: part}, metric))
    head = ["row"] + [f"{domain}, {counts[domain]} units" for domain in DOMAINS]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    lines += ["| " + " | ".join([name] + cells[name]) + " |" for name in names]
    return (f"By kind of scene, {LABELS.get(metric, metric)} (mean over the units of the mean "
            "over their frames and seeds [95% interval]; the paper's tables are on KITTI, the "
            "driving column):\n\n" + "\n".join(lines) + "\n\n" + "\n\n".join(verdicts))


PAPER_STEPS = 5 * 42_104
"""Steps of a row at the paper's scale (5 epochs of the 42,104 KITTI odometry frames, batch 1:
``docs/paper-scale.md``)."""

FLAT = 0.02
"""A learning curve is flat where its last window is within this share of the window
:data:`FLAT_STEPS` steps before."""
FLAT_STEPS = 500


def resolution_section(committed: Committed, judged, args: argparse.Namespace,
                       metric: str = "kitti_bad3") -> str:
    """What would tell apart the rows this table does not (a markdown paragraph): for each
    pair the paper orders whose paired interval holds 1, the scenes that would narrow the
    interval enough if the ratio held (the half-width falls as one over the root of the
    scenes), and from the learning curves whether more steps would still move the rows;
    with what the paper's scale costs (``docs/paper-scale.md``)."""
    from lsn.ablation import compare

    values = judged[metric]
    ranked = sorted((r for r in committed.rows if r.paper and metric in r.paper),
                    key=lambda r: r.paper[metric])
    scenes = len(values[ranked[0].name])
    open_pairs = []
    for i, ahead in enumerate(ranked):
        for behind in ranked[i + 1:]:
            verdict, s = compare(values, ahead.name, behind.name)
            if verdict != "not told apart":
                continue
            gap, half = abs(s["ratio"] - 1), (s["ratio_high"] - s["ratio_low"]) / 2
            need = (f"about {math.ceil(scenes * (half / gap) ** 2)} scenes or drives (now "
                    f"{scenes}) if the ratio held" if gap >= 0.005 else
                    "no number of scenes: the rows are within 0.5% of each other")
            open_pairs.append(f"{ahead.name} / {behind.name} ({s['ratio']:.3f}x, the interval "
                              f"{half:.3f} either side): {need}")
    if not open_pairs:
        return "Every pair the paper orders is told apart at this scale."
    curves = learning_curves(committed.rows, args.seeds, args.runs, key="loss",
                             window=CURVE_WINDOW)
    back = FLAT_STEPS // CURVE_WINDOW
    changes = {name: curve[-1] / curve[-1 - back] - 1 for name, curve in curves.items()
               if len(curve) > back and curve[-1 - back] > 0}
    moving = any(abs(change) > FLAT for change in changes.values())
    steps = (f"Over the last {FLAT_STEPS} steps the training loss changed by "
             + ", ".join(f"{name} {change:+.1%}" for name, change in changes.items()) + ": "
             + ("still moving, so more steps of this recipe may separate the rows."
                if moving else "flat, so more steps of this recipe would not; more data and "
                "the paper's network would.")) if changes else ""
    return (f"Not told apart: {'; '.join(open_pairs)}. {steps} The paper's scale: "
            f"{PAPER_STEPS:,} steps a row and seed on KITTI odometry at 256x512 with the "
            f"paper's network (python examples/{args.name}.py --scale paper --root "
            f"/data/kitti); at an assumed 1 s a step, {PAPER_STEPS / 3600:.0f} GPU hours a row "
            "and seed (no GPU step was measured here: docs/paper-scale.md).")


def start_share(row: Row, scale: Scale) -> float | None:
    """The share of ``row``'s parameters (by count) its start takes from :attr:`Scale.init`
    (the rest keep their initialisation: names or shapes that do not fit); None: no init."""
    from lsn.model import LidarStereoNet
    from lsn.pretrained import load_weights, read_weights

    if scale.init is None:
        return None
    net = LidarStereoNet.from_spec(row_spec(row, scale))
    report = load_weights(net, read_weights(scale.init).state_dict, str(scale.init),
                          strict=False)
    params = dict(net.named_parameters())
    loaded = sum(params[k].numel() for k in report.loaded if k in params)
    return loaded / sum(p.numel() for p in params.values())


ALIKE = ("Every row starts from the same weights and trains the same steps on the same "
         "data; ours are judged as the line under the table says.")


def publish(args: argparse.Namespace, title: str, source: str, caption: str,
            sections: Sequence[str], verdict: str) -> int:
    """Write the markdown file ``args.table`` and print it (see :func:`report`): a title,
    the paper's table it regenerates, the caption (and :data:`ALIKE`), the sections (tables
    and their notes; an empty one left out), and last the one line of the ordering verdict.
    Returns 0."""
    report("\n\n".join([f"# {title}", f"Regenerates {source} of {PAPER}.",
                         f"{caption} {ALIKE}", *filter(None, sections), verdict]) + "\n",
           args.table)
    return 0


def report(text: str, path: str | Path) -> None:
    """Write ``text`` to ``path`` (folders made) and print it to stdout as it is."""
    atomic_write_bytes(Path(path), text.encode())
    sys.stdout.write(text)
    sys.stdout.flush()
