"""Draws docs/images/architecture.png, the picture of docs/architecture.md, with OpenCV alone.

    .venv/bin/python docs/images/architecture.py        # rewrites docs/images/architecture.png

Left: lsn's layers, each importing only the ones below it. Right: how a spec becomes a
network, one training step, and ``lsn.fuse``. Everything is drawn at twice the size and
scaled down, so the Hershey font comes out smooth. Edit the text here, not in the PNG.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

S = 2                      # drawn at S times the final size
W, H = 2000, 1000          # final size, px
FONT = cv2.FONT_HERSHEY_SIMPLEX
BOLD = cv2.FONT_HERSHEY_DUPLEX
INK = (40, 40, 40)
GREY = (110, 110, 110)
ARROW = (70, 70, 70)

# band colours (BGR), bottom to top
FOUNDATION = (232, 232, 232)
SPEC = (250, 230, 205)
COMPONENT = (215, 240, 215)
MODEL = (205, 235, 250)
DOOR = (235, 220, 245)
RUN = (210, 225, 250)
PIPE = (245, 235, 210)
CLI = (225, 225, 245)

canvas = np.full((H * S, W * S, 3), 255, np.uint8)


def _p(x: float, y: float) -> tuple[int, int]:
    return int(round(x * S)), int(round(y * S))


def text(x: float, y: float, s: str, size: float = 0.5, colour=INK, bold: bool = False) -> None:
    """``s`` with its baseline at (x, y), final px; ``size`` is the final cap height / 22."""
    cv2.putText(canvas, s, _p(x, y), BOLD if bold else FONT, size * S, colour,
                max(1, int(round((1.6 if bold else 1.2) * S * size / 0.5))), cv2.LINE_AA)


def width(s: str, size: float = 0.5, bold: bool = False) -> float:
    (w, _), _ = cv2.getTextSize(s, BOLD if bold else FONT, size * S, 1)
    return w / S


def rect(x: float, y: float, w: float, h: float, fill, edge=GREY, thick: float = 1.0) -> None:
    cv2.rectangle(canvas, _p(x, y), _p(x + w, y + h), fill, -1, cv2.LINE_AA)
    cv2.rectangle(canvas, _p(x, y), _p(x + w, y + h), edge, int(thick * S), cv2.LINE_AA)


def box(x: float, y: float, w: float, h: float, title: str, lines: list[str] = (),
        fill=(255, 255, 255), size: float = 0.46) -> None:
    """A white box with a bold title and lines of smaller text under it."""
    rect(x, y, w, h, fill)
    text(x + 7, y + 19, title, 0.52, bold=True)
    for i, line in enumerate(lines):
        text(x + 7, y + 38 + 17 * i, line, size, GREY if line.startswith("(") else INK)


def arrow(x0: float, y0: float, x1: float, y1: float, colour=ARROW, label: str = "",
          dx: float = 6, dy: float = 0) -> None:
    length = max(1.0, float(np.hypot(x1 - x0, y1 - y0)))
    cv2.arrowedLine(canvas, _p(x0, y0), _p(x1, y1), colour, int(1.6 * S), cv2.LINE_AA,
                    tipLength=min(0.5, 11 / length))
    if label:
        text((x0 + x1) / 2 + dx, (y0 + y1) / 2 + 5 + dy, label, 0.42, GREY)


def band(y: float, h: float, name: str, fill, note: str = "") -> None:
    rect(20, y, 950, h, fill, edge=(190, 190, 190))
    text(30, y + 20, name, 0.5, bold=True)
    if note:
        text(30, y + 38, note, 0.4, GREY)


# -- title ---------------------------------------------------------------------------------
text(20, 36, "lsn: the layers (left: a layer imports its own and the layers below it) and "
     "the data flows (right)", 0.75, bold=True)

# -- left: the layers, top = command line, bottom = foundation ------------------------------
BX = 185  # where the boxes of a band start


def row(y: float, items: list[tuple[str, list[str], float]], h: float, gap: float = 8) -> None:
    x = BX
    for title, lines, w in items:
        box(x, y, w, h, title, lines)
        x += w + gap


band(60, 76, "command line", CLI, "lsn COMMAND")
row(66, [("cli.py, commands/", ["demo  train  infer  eval  list  spec",
                                "(the only importers of lsn.commands)"], 460)], 64)

band(146, 76, "pipelines", PIPE)
row(152, [("fusion.py", ["lsn.fuse"], 120), ("evaluation.py", ["metric tables"], 135),
          ("ablation/", ["paper tables, runs, intervals"], 185), ("demo.py", ["lsn demo"], 100),
          ("viz.py", ["pictures"], 85)], 64)

band(232, 96, "training,", RUN, "inference")
row(238, [("train.py", ["Trainer, DDP", "(torchrun)"], 125),
          ("run_spec.py", ["RunSpec: model,", "data, train"], 130),
          ("feedback.py", ["Verify, filter,", "Update (Sec. 3.2)"], 150),
          ("inference.py", ["predict", "(bf16 option)"], 120),
          ("inputs.py, resize.py", ["disparity_range, baselines,", "confidence_merge"], 225)], 84)

band(338, 76, "front door", DOOR, "spec -> network")
row(344, [("factory.py", ["create_model, list_models"], 215),
          ("build.py", ["build_model/_loss/_filter"], 215),
          ("pretrained.py", ["weights, safetensors"], 180),
          ("checkpoint.py", ["last.pt"], 130)], 64)

band(424, 94, "model, data", MODEL)
row(430, [("model.py", ["LidarStereoNet, Eq. 1", "(Sec. 4.1, Fig. 4)"], 200),
          ("data/", ["DATASETS: kitti_*, middlebury, ...; sample dict;",
                     "transforms; calibration (Sec. 3.1); Lidar noise"], 555)], 82)

band(528, 120, "components", COMPONENT, "registered, by name")
row(534, [("encoders/", ["psm, sparse_conv,", "dense_resnet, none", "(Sec. 4.1)"], 150),
          ("matching/", ["hourglass:", "volume, 3D CNN,", "soft-argmin (4.1)"], 140),
          ("losses/", ["Eqs. 2-11 (Sec. 4.2)", "lidarstereonet, lidar,", "warping, plane ..."],
           170),
          ("filters/", ["feedback,", "robust_only", "(Sec. 3.2)"], 100),
          ("classical/", ["sgbm", "(OpenCV)"], 90),
          ("completion/", ["sinet, s2d", "(baselines)"], 105)], 108, gap=6)

band(658, 96, "registry, spec", SPEC, "names -> classes")
row(664, [("registry.py, registries.py", ["Registry, entry points;", "ENCODERS MATCHING LOSSES .."],
           244),
          ("spec.py", ["Spec, Component()", "pydantic, extra=forbid"], 190),
          ("modelspec.py", ["ModelSpec,", "FeedbackSpec"], 135),
          ("model_presets.py", ["+ presets.py: a preset", "per row of the paper"], 190)], 84)

band(764, 76, "foundation", FOUNDATION)
row(770, [("errors, files, io, sides", ["LsnError; atomic writes; formats"], 290),
          ("checks, warp, metrics", ["shapes; warping, O; bad-N"], 235),
          ("random_state, init, progress", ["seeds; PSMNet init"], 250)], 64)

# the one big "imports" arrow down the left margin
arrow(12, 70, 12, 835, label="")
text(30, 868, "imports point down; the main rules are import-linter contracts in pyproject.toml "
     "(run lint-imports).", 0.45, GREY)
text(30, 889, "One circle, inside a layer: registry.py <-> spec.py (Registry.build imports "
     "resolve_spec inside the function).", 0.45, GREY)
text(30, 910, "lsn.data imports classical/ (SGBM proxy labels of a transform) but no network, "
     "loss or filter.", 0.45, GREY)

# -- right, A: a spec becomes a network ------------------------------------------------------
RX = 1000
text(RX, 78, "A. a spec becomes a network", 0.6, bold=True)
box(RX, 92, 300, 62, "lsn.create_model(", ['"lidarstereonet-lite",', 'matching={"max_disparity": 192})'],
    fill=DOOR)
arrow(RX + 300, 123, RX + 340, 123)
box(RX + 345, 92, 290, 62, "model_spec() -> ModelSpec", ["preset, JSON file or dict; overrides",
                                                          "merged, validated (pydantic)"], fill=SPEC)
arrow(RX + 635, 123, RX + 675, 123)
box(RX + 680, 92, 300, 62, "LidarStereoNet.from_spec", ["ENCODERS.build(image_encoder), (lidar)",
                                                          "MATCHING.build(matching, in_ch.)"],
    fill=MODEL)
text(RX, 176, "loss and filter of the same spec: LOSSES.build(spec.loss), FILTERS.build(spec.filter), "
     "in the Trainer", 0.45, GREY)

# -- right, B: one training step ---------------------------------------------------------------
text(RX, 218, "B. training (lsn train run.json, torchrun for DDP)", 0.6, bold=True)
box(RX, 232, 300, 96, "dataset (DATASETS)", ["kitti_odometry ... -> sample dict:",
                                              "left, right (3,H,W) [0,1]",
                                              "lidar_left, lidar_right (1,H,W) px",
                                              "focal, baseline, name"], fill=MODEL)
arrow(RX + 300, 280, RX + 340, 280)
box(RX + 345, 232, 290, 96, "transforms (run_spec.DataSpec)", ["Superpixels (SLIC, cached)",
                                                               "  -> segments_left/right",
                                                               "RandomCrop 256x512",
                                                               "PhotometricAugment"], fill=MODEL)
arrow(RX + 635, 280, RX + 675, 280)
box(RX + 680, 232, 300, 96, "Trainer (train.py)", ["DistributedSampler(seed, epoch)",
                                                    "DataLoader(batch_size per rank,",
                                                    "  workers)",
                                                    "one step = one batch per rank"], fill=RUN)
arrow(RX + 830, 328, RX + 830, 359)

# the feedback loop
rect(RX, 360, 980, 250, (250, 250, 250), edge=(190, 190, 190))
text(RX + 10, 382, "feedback loop (feedback.py, Sec. 3.2, Fig. 3); mode full | type2 | type1 "
     "(Table 4)", 0.5, bold=True)
box(RX + 20, 398, 290, 96, "Verify pass", ["net(I_l, I_r, D_l^s, D_r^s)",
                                           "no gradient; batch-norm",
                                           "buffers saved and restored",
                                           "-> D_l^v, D_r^v"], fill=MODEL)
arrow(RX + 310, 446, RX + 350, 446)
box(RX + 355, 398, 280, 96, "Lidar filter (FILTERS)", ["feedback: keep a point where",
                                                       "|D^v - D^s| <= max(3 px,",
                                                       "  0.05 D^s)",
                                                       "-> cleaned D^sc, mask M"], fill=COMPONENT)
arrow(RX + 635, 446, RX + 675, 446)
box(RX + 680, 398, 280, 96, "Update pass", ["net(I_l, I_r, D_l^sc, D_r^sc)",
                                            "with gradient, both views,",
                                            "every hourglass output",
                                            "-> D_l, D_r  (Eq. 1)"], fill=MODEL)
text(RX + 20, 520, "type1: no Verify pass, raw D^s in and in the loss;  type2: raw D^s in, "
     "D^sc and M in the loss;", 0.45, GREY)
text(RX + 20, 540, "full (the paper): D^sc in and in the loss.  Before feedback.start_step "
     "the loop runs as type1.", 0.45, GREY)
arrow(RX + 820, 494, RX + 820, 559)
box(RX + 20, 560, 940, 42, "loss (LOSSES: lidarstereonet, Eq. 2)",
    [], fill=COMPONENT)
text(RX + 345, 579, "L = L_l + mu_1 L_w + mu_2 L_s + mu_3 L_p   (mu = 1, 0.001, 0.01)", 0.5)
text(RX + 345, 597, "L_l Eqs. 7-8, L_w = L_i + 0.1 L_c + L_g Eqs. 3-6, L_s Eq. 9, "
     "L_p Eqs. 10-11", 0.42, GREY)
arrow(RX + 490, 610, RX + 490, 649)
box(RX + 260, 650, 460, 64, "backward, Adam (lr 1e-3), next step",
    ["every checkpoint_every steps: out/last.pt (resumable);",
     "every step: a line of out/log.jsonl"], fill=RUN)

# -- right, C: inference -----------------------------------------------------------------------
text(RX, 752, "C. inference: lsn.fuse(left, right, lidar_left)  (fusion.py)", 0.6, bold=True)
steps = [("inputs.py", ["checked, to", "tensors; right", "Lidar warped"], 150, MODEL),
         ("range", ["choose_range:", "Lidar's robust", "max, else SGBM's"], 150, MODEL),
         ("SGBM", ["CLASSICAL sgbm,", "left-right", "checked + conf."], 150, COMPONENT),
         ("network", ["lite, shipped", "weights, raw", "Lidar (predict)"], 150, MODEL),
         ("merge", ["confidence_merge:", "SGBM where it", "fits images best"], 165, RUN)]
x = RX
for i, (title, lines, w, fill) in enumerate(steps):
    box(x, 766, w, 82, title, lines, fill=fill)
    if i < len(steps) - 1:
        arrow(x + w, 807, x + w + 27, 807)
    x += w + 32
text(RX, 870, "-> (H, W) float32 left disparity, px of the input; return_details=True: a "
     "FuseResult", 0.45, GREY)
text(RX, 889, "lsn infer and lsn eval call predict (the network alone), optionally with "
     "--bf16 and --clean-lidar", 0.45, GREY)
text(RX, 910, "(a Verify pass at test time; the paper feeds the raw Lidar).", 0.45, GREY)

# -- legend ------------------------------------------------------------------------------------
y = 950
text(20, y, "colours:", 0.5, bold=True)
x = 110
for name, fill in (("command line", CLI), ("pipelines", PIPE), ("training, inference", RUN),
                   ("front door", DOOR), ("model, data", MODEL), ("components", COMPONENT),
                   ("registry, spec", SPEC), ("foundation", FOUNDATION)):
    rect(x, y - 14, 22, 16, fill)
    text(x + 28, y, name, 0.45)
    x += 28 + width(name, 0.45) + 24
text(20, 980, "Sections and equations: Cheng et al., Noise-Aware Unsupervised Deep Lidar-Stereo "
     "Fusion, CVPR 2019 (arXiv:1904.03868).  Source of this picture: docs/images/architecture.py",
     0.45, GREY)

out = cv2.resize(canvas, (W, H), interpolation=cv2.INTER_AREA)
path = Path(__file__).with_suffix(".png")
cv2.imwrite(str(path), out)
print(path)
