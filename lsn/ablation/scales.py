"""The two scales of the ablation rows trained in place (:class:`Row`, :class:`Scale`): the
CPU scale (60 steps from the shipped weights) and the paper's; see :mod:`lsn.ablation`."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch
from torch import Tensor

from lsn.build import model_spec
from lsn.errors import InputError, size_text
from lsn.evaluation import evaluate_model
from lsn.factory import merge_changes
from lsn.pipeline.inference import right_lidar_from_left
from lsn.pretrained import SHIPPED, load_weights, read_weights

METRICS = ("abs_rel", "kitti_bad2", "kitti_bad3", "kitti_bad5")
"""The paper's columns: Abs Rel, > 2 px, > 3 px, > 5 px."""

LABELS = {"abs_rel": "Abs Rel", "kitti_bad2": "> 2 px", "kitti_bad3": "> 3 px",
          "kitti_bad5": "> 5 px"}

CPU_SCENES = ("middlebury2001/venus", "middlebury2003/cones", "middlebury2005_2006/Baby1",
              "eth3d/terrace_2s", "kitti2012/000070_10", "middlebury2003/teddy")
"""The validation scenes a CPU-scale row is judged on (64 simulated lines; ``lines`` of
:func:`cpu_scale` changes them): indoor, outdoor and driving, disparities within the lite
network's reach at half size."""


@dataclass
class Row:
    """One row of an ablation table.

    Attributes:
        name: the row's label, as the paper prints it.
        changes: fields of the model spec that make this row, merged into the scale's
            model (e.g. ``{"feedback": {"mode": "type1"}}``, ``{"fusion": "early"}``).
        paper: the paper's figures for the row, by :data:`METRICS` name (None: not a row
            of the paper).
        lidar_lines: the Lidar the row is judged with: ``n`` of the 64 beams and one point
            in ``64 / n`` along each (the paper's vertical and horizontal thinning, Fig. 6;
            0: no Lidar); None: the scale's.
    """

    name: str
    changes: dict[str, Any] = field(default_factory=dict)
    paper: dict[str, float] | None = None
    lidar_lines: int | None = None



@dataclass
class Scale:
    """How rows are trained and judged.

    Attributes:
        name: ``"cpu"`` or ``"paper"``.
        model: the model preset (or spec) the rows change.
        data: a run spec's ``data`` section (:class:`lsn.training.run_spec.DataSpec`).
        train: a run spec's ``train`` section (:class:`lsn.training.trainer.TrainOptions`).
        init: weights every row starts from (None: the model's initialisation).
        evaluate: ``(network, row) -> {metric: value}``.
        training: how rows train, in words (without the number of steps).
        judging: how rows are judged, in words.
    """

    name: str
    model: Any
    data: dict[str, Any]
    train: dict[str, Any]
    init: Path | None
    evaluate: Callable[[torch.nn.Module, Row], dict[str, float]]
    training: str
    judging: str

    @property
    def note(self) -> str:
        """What the scale is, in one line, for a table's caption."""
        return (f"{self.name.upper() if self.name == 'cpu' else self.name.capitalize()} "
                f"scale: {self.training}, {self.train['steps']} steps; {self.judging}")


# -- the two scales -------------------------------------------------------------------------
def _shared(root: str | Path | None) -> Path:
    from lsn.data.sample import sample_data_dir

    found = sample_data_dir() if root is None else Path(root)
    if found is None or not (found / "middlebury2014_unlabeled").is_dir():
        raise InputError("shared data: expected the folder with middlebury2014_unlabeled/ and "
                         "the validation scenes (LSN_SHARED_DATA or ../shared/data), got "
                         f"{found}")
    return found


def cpu_scale(steps: int = 60, *, shared: str | Path | None = None,
              scenes: Sequence[str] = CPU_SCENES, lines: int = 64, crop: tuple[int, int] =
              (128, 256), eval_scale: float = 0.5, lr: float = 1e-4) -> Scale:
    """The scale that runs here: the lite network from the shipped weights, ``steps`` steps
    of batch 1 on synthetic scenes (192 x 384) interleaved 2:1 with the real unlabeled
    Middlebury 2014 pairs (``crop``), judged at ``eval_scale`` on ``scenes`` with a
    ``lines``-beam Lidar simulated from their ground truth (realistic noise, fixed seeds).
    """
    root = _shared(shared)
    data = {"dataset": "synthetic",
            "args": {"length": 100000, "size": [192, 384], "max_disparity": 80, "seed": 5},
            "weight": 2,
            "mix": [{"dataset": "middlebury",
                     "args": {"root": str(root / "middlebury2014_unlabeled" / "trainingQ")}}],
            "crop": list(crop), "superpixels": 300, "augment": True}

    def evaluate(net: torch.nn.Module, row: Row) -> dict[str, float]:
        from lsn.data.validation import validation_scenes

        beams = lines if row.lidar_lines is None else row.lidar_lines
        found = validation_scenes(root, lines=(max(beams, 1),),
                                  names=[n.split("@")[0] for n in scenes])
        return _mean_metrics(net, [_scene_sample(s, beams) for s in found], eval_scale)

    return Scale("cpu", "lidarstereonet-lite", data,
                 {"steps": int(steps), "lr": lr, "checkpoint_every": 50, "seed": 0},
                 SHIPPED["lidarstereonet-lite"], evaluate,
                 f"lidarstereonet-lite from the shipped weights, batch 1, crop "
                 f"{size_text(*crop)}, lr {lr:g}, on synthetic scenes + the real unlabeled "
                 "Middlebury 2014 pairs",
                 f"judged on {len(scenes)} real validation scenes, {lines}-line simulated "
                 f"Lidar, at {eval_scale:g}x size")


def paper_scale(root: str | Path, *, epochs: int = 5, frames: int | None = None) -> Scale:
    """The paper's setting (Section 5.1): ``lidarstereonet`` from PSMNet's initialisation,
    Adam at 1e-3, batch 1, crops 256 x 512, on KITTI odometry without sequences 17 and 20
    (``root/odometry``), for ``epochs`` epochs (the paper shows its 2nd and 5th; it does not
    state the total); judged on the KITTI 141 subset (``root/raw`` + ``root/kitti2015``,
    ``root/kitti141.txt``) at full size.

    Args:
        root: the KITTI folder: ``odometry/``, ``raw/``, ``kitti2015/`` and ``kitti141.txt``.
        epochs: passes over the training frames.
        frames: the training frames per epoch (None: all of them, 42,104 in the paper's
            split); for a quick check.
    """
    from lsn.data import Kitti141, KittiOdometry

    root = Path(root)
    sequences = [f"{i:02d}" for i in range(22) if i not in (17, 20)]
    train = KittiOdometry(root / "odometry", sequences=sequences)
    per_epoch = len(train) if frames is None else min(frames, len(train))
    data = {"dataset": "kitti_odometry",
            "args": {"root": str(root / "odometry"), "sequences": sequences},
            "crop": [256, 512], "superpixels": 1000, "augment": True}

    def evaluate(net: torch.nn.Module, row: Row) -> dict[str, float]:
        beams = 64 if row.lidar_lines is None else row.lidar_lines
        test = Kitti141(root / "raw", root / "kitti2015", pairs=root / "kitti141.txt",
                        lines=beams, horizontal_step=64 // beams if beams else 1)
        summary = evaluate_model(net, test)["model"]["all"]["mean"]
        return {m: float(summary[m]) for m in METRICS}

    return Scale("paper", "lidarstereonet", data,
                 {"steps": int(epochs) * per_epoch, "lr": 1e-3, "checkpoint_every": 1000,
                  "seed": 0},
                 None, evaluate,
                 f"lidarstereonet from PSMNet's initialisation, batch 1, crop 256x512, lr 1e-3, "
                 f"{epochs} epochs of {per_epoch} KITTI odometry frames",
                 "judged on KITTI 141")


# -- judging ----------------------------------------------------------------------------------
def _scene_sample(scene: Any, beams: int) -> dict[str, Any]:
    """A validation scene as a sample of :mod:`lsn.data.sample` (what lsn eval reads), its
    simulated ``beams``-line Lidar thinned horizontally to one point in ``64 / beams``
    (every ``64 / beams``-th image column: the beams run along the rows; 0: no Lidar)."""
    def image(x: np.ndarray) -> Tensor:
        return torch.from_numpy(x).permute(2, 0, 1).float() / 255.0

    lidar = torch.zeros((1, *scene.lidar_left.shape))
    if beams:
        step = 64 // beams
        lidar[0, :, ::step] = torch.from_numpy(scene.lidar_left[:, ::step])
    return {"name": scene.name, "left": image(scene.left), "right": image(scene.right),
            "lidar_left": lidar, "lidar_right": right_lidar_from_left(lidar[None])[0],
            "gt_left": torch.from_numpy(scene.gt)[None], "focal": float(scene.focal),
            "baseline": float(scene.baseline), "doffs": float(scene.doffs)}


def _mean_metrics(net: torch.nn.Module, samples: list[dict[str, Any]],
                  scale: float) -> dict[str, float]:
    summary = evaluate_model(net, samples, scale=scale)["model"]["all"]["mean"]
    return {m: float(summary[m]) for m in METRICS}


# -- running -------------------------------------------------------------------------------
def row_spec(row: Row, scale: Scale) -> Any:
    """The model spec of ``row`` at ``scale``: the scale's model with the row's changes."""
    return model_spec(merge_changes(model_spec(scale.model).model_dump(), row.changes))


def _input_layout(spec: Any) -> dict[str, list[tuple[str, int]]]:
    """The named input channels of the layers whose inputs depend on the fusion strategy:
    the first image convolution (RGB, then the Lidar disparity for early fusion) and the
    first 3D convolution of the cost volume (each view's image then Lidar features, then
    the hint plane)."""
    image = spec.image_encoder.channels
    lidar = 0 if spec.lidar_encoder.type == "none" else spec.lidar_encoder.channels
    hint = 1 if spec.matching.guidance == "hint_plane" else 0
    return {"image_encoder.firstconv.0.0.weight":
            [("rgb", 3), ("early lidar", 1 if spec.fusion == "early" else 0)],
            "matching.dres0.0.0.weight":
            [("image l", image), ("lidar l", lidar), ("image r", image), ("lidar r", lidar),
             ("hint", hint)]}


def _fit_inputs(weight: Tensor, have: list[tuple[str, int]],
                want: list[tuple[str, int]]) -> Tensor:
    """``weight`` (out, in, ...) re-laid from the input channels ``have`` to ``want``: the
    groups both have are copied, a group only ``want`` has is zero (it adds nothing at the
    start, and learns from there)."""
    starts, at = {}, 0
    for name, count in have:
        starts[name], at = (at, count), at + count
    parts = []
    for name, count in want:
        start, had = starts.get(name, (0, 0))
        parts.append(weight[:, start:start + count] if had == count else
                     weight.new_zeros((weight.shape[0], count, *weight.shape[2:])))
    return torch.cat(parts, 1)


def start_weights(spec: Any, scale: Scale) -> dict[str, Tensor] | None:
    """The common starting point for ``spec``: :attr:`Scale.init` loaded into it, over a
    seeded initialisation. Where the fusion strategy changes a layer's inputs (no Lidar
    branch, early fusion, no hint plane), the channels both networks have are copied and
    the new ones start at zero: every row starts from the shipped network's weights, a
    new input (the early-fusion Lidar channel) contributing nothing yet."""
    from lsn.build import model_spec as to_spec
    from lsn.model import LidarStereoNet
    from lsn.random_state import seeded

    if scale.init is None:
        return None
    with seeded(0):
        net = LidarStereoNet.from_spec(spec)
    weights = read_weights(scale.init)
    state = dict(weights.state_dict)
    have, want = _input_layout(to_spec(weights.spec)), _input_layout(spec)
    for key in want:
        if key in state and state[key].shape != net.state_dict()[key].shape:
            state[key] = _fit_inputs(state[key], have[key], want[key])
    load_weights(net, state, str(scale.init), strict=False)
    return net.state_dict()


def row_key(spec: Any, scale: Scale, options: Any) -> str:
    """The folder name of a row's training: a hash of what defines it."""
    data = {k: v for k, v in scale.data.items() if k != "cache_dir"}  # where, not what
    text = json.dumps({"spec": spec.model_dump(mode="json"), "data": data,
                       "train": options.model_dump(mode="json"), "init": str(scale.init)},
                      sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def train_row(row: Row, scale: Scale, out: str | Path, *, steps: int | None = None,
              progress: bool = False) -> torch.nn.Module:
    """The network of ``row`` trained at ``scale`` (resumed or reused from ``out``), in
    eval mode; ``steps`` overrides the scale's (the suite's smoke mode)."""
    from lsn.files import atomic_write_bytes
    from lsn.training.run_spec import DataSpec
    from lsn.training.trainer import Trainer, TrainOptions

    options = TrainOptions(**{**scale.train, **({} if steps is None else {"steps": steps})})
    spec = row_spec(row, scale)
    folder = Path(out) / row_key(spec, scale, options)
    if not (folder / "row.json").is_file():  # the first table to train it names it
        atomic_write_bytes(folder / "row.json", (json.dumps(
            {"row": row.name, "scale": scale.note, "spec": spec.model_dump(mode="json")},
            indent=2) + "\n").encode())
    trainer = Trainer(spec, DataSpec(**scale.data).build(train=True), folder, options=options,
                      init=start_weights(spec, scale), progress=progress)
    trainer.fit()
    return trainer.net.eval()


def run(rows: Sequence[Row], scale: Scale, out: str | Path, *, steps: int | None = None,
        progress: bool = False) -> dict[str, dict[str, float]]:
    """Train (:func:`train_row`) and judge every row (see the module).

    Returns:
        row name -> {metric: value}.
    """
    return {row.name: scale.evaluate(train_row(row, scale, out, steps=steps,
                                               progress=progress), row) for row in rows}


# -- reporting -------------------------------------------------------------------------------
def table(rows: Sequence[Row], results: dict[str, dict[str, float]], scale: Scale,
          metrics: Sequence[str] = METRICS) -> str:
    """A markdown table: a line per row, ours then the paper's for each metric."""
    head = ["row"] + [f"{LABELS.get(m, m)} (ours)" for m in metrics] + [
        f"{LABELS.get(m, m)} (paper)" for m in metrics]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for row in rows:
        ours = [f"{results[row.name][m]:.4f}" for m in metrics]
        paper = [f"{row.paper[m]:.4f}" if row.paper and m in row.paper else "-"
                 for m in metrics]
        lines.append("| " + " | ".join([row.name] + ours + paper) + " |")
    return "\n".join(lines) + f"\n\n{scale.note}."


def ordering(rows: Sequence[Row], results: dict[str, dict[str, float]],
             metric: str = "kitti_bad3", tolerance: float = 1e-3) -> str:
    """One line: whether the rows rank by ``metric`` as the paper's do (best first); rows
    closer than ``tolerance`` cannot be told apart, so the ordering does not hold."""
    ranked = [r for r in rows if r.paper and metric in r.paper]
    paper = sorted(ranked, key=lambda r: r.paper[metric])
    ours = sorted(ranked, key=lambda r: results[r.name][metric])
    values = [results[r.name][metric] for r in ours]
    tied = any(b - a < tolerance for a, b in zip(values, values[1:]))
    held = [r.name for r in paper] == [r.name for r in ours] and not tied
    verdict = "held" if held else "did not hold" + (
        f" (rows within {tolerance:g} of each other count as not told apart)" if tied else "")
    return (f"The paper's ordering by {LABELS.get(metric, metric)} "
            f"({' < '.join(r.name for r in paper)}) {verdict} at this scale "
            f"(ours: {', '.join(f'{r.name} {results[r.name][metric]:.4f}' for r in ours)}).")
