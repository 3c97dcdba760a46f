"""The paper's "Gradually cleaned input Lidar points" figure: what the feedback loop keeps and
removes of a real scan at two points of training.

    python examples/cleaned_lidar.py                    # CPU scale: about 15 minutes here
    python examples/cleaned_lidar.py --scale paper --root /data/kitti

Options as the other ablation examples' (``examples/_ablation_cli.py``: ``--out`` is the
shared runs folder, this example trains in its ``cleaned_lidar/``), plus ``--pictures`` and
``--first``.

The full model trains as in ``examples/feedback_loop.py`` (:mod:`lsn.ablation`); after
``--first`` steps and after ``--steps`` steps its Verify pass cleans the real Velodyne scan
of the KITTI object frame 000000 (the frame of the shared data; at paper scale, the first
frame of the KITTI 141 subset). Each picture is the paper's panel: the left image with the
kept (green) and removed (red) points, the raw scan, and the kept and the removed points
coloured by disparity. A table gives the counts; the last line says whether the removed
points grew between the two points of training, as the paper's figure shows ("the error
measurements on the right car have been gradually removed").
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from _ablation_cli import EXAMPLES, PAPER_EPOCHS, parse
from lsn.ablation import Row, cpu_scale, paper_scale, row_spec, start_weights
from lsn.build import build_filter
from lsn.pipeline.disparity_range import using_range
from lsn.filters.loop import clean_lidar
from lsn.files import atomic_write_bytes
from lsn.pipeline.inference import right_lidar_from_left, working_range
from lsn.training.run_spec import DataSpec
from lsn.training.trainer import Trainer, TrainOptions
from lsn.viz import save_inspection

NAME = "cleaned_lidar"

FIGURE = ("Gradually cleaned input Lidar points (Fig. 8): the paper shows KITTI VO frames at "
          "its 2nd and 5th epoch, with no counts")


def frame(scale: str, root: Path | None) -> tuple[str, np.ndarray, np.ndarray, np.ndarray]:
    """(name, left uint8 (H, W, 3), right, raw Lidar disparity (H, W) px) of the frame shown."""
    if scale == "paper":
        from lsn.data import Kitti141

        sample = Kitti141(root / "raw", root / "kitti2015", pairs=root / "kitti141.txt")[0]
        image = [(sample[k].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
                 for k in ("left", "right")]
        return sample["name"], image[0], image[1], sample["lidar_left"][0].numpy()
    from lsn.data.validation import validation_scenes

    scene = validation_scenes(names=["kitti_object/000000"], holdout_every=1000)[0]
    return scene.name, scene.left, scene.right, scene.lidar_left


def verify(net: torch.nn.Module, left: np.ndarray, right: np.ndarray,
           lidar: np.ndarray) -> np.ndarray:
    """The kept mask (H, W) bool of the network's Verify pass on the scan, over the
    disparity range the scan needs (as :func:`lsn.fuse` runs it)."""
    def image(x: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(x).permute(2, 0, 1)[None].float() / 255.0

    images = [image(left), image(right)]
    lidar_left = torch.from_numpy(lidar)[None, None]
    chosen = working_range(net, images, [lidar_left, None], "auto").max_disparity
    with torch.no_grad(), using_range(net, chosen):
        out = clean_lidar(net, build_filter(net.spec.filter), *images, lidar_left,
                          right_lidar_from_left(lidar_left))
    return out.mask_left[0, 0].numpy()


def options(parser: argparse.ArgumentParser) -> None:
    """The options beyond the ablation examples' (:func:`_ablation_cli.parse`)."""
    parser.add_argument("--pictures", type=Path, default=EXAMPLES / "results",
                        help="folder of cleaned_lidar_step_N.png (default: examples/results)")
    parser.add_argument("--first", type=int, default=None,
                        help="steps of the first picture (default: 40 at CPU scale, the 2nd "
                        "epoch at paper scale); --steps: of the second (120, the 5th epoch)")


def main(argv: list[str] | None = None) -> int:
    args = parse(NAME, __doc__, argv, extra=options)
    if args.scale == "paper":
        scale = paper_scale(args.root, epochs=PAPER_EPOCHS)
        per_epoch = scale.train["steps"] // PAPER_EPOCHS
        first, steps = 2 * per_epoch, PAPER_EPOCHS * per_epoch  # the paper's 2nd and 5th epoch
    else:
        scale = cpu_scale(shared=args.root)
        first, steps = 40, 120
    if args.smoke:
        first, steps = 1, 2
    first = args.first if args.first is not None else first
    steps = args.steps if args.steps is not None else steps
    if not 0 < first < steps:
        raise SystemExit(f"examples/{NAME}.py: error: --first, --steps: expected 0 < first < "
                         f"steps, got {first} and {steps}")
    run = args.out / NAME  # the full model's own run: it trains past the rows' steps
    spec = row_spec(Row("Full model"), scale)
    trainer = Trainer(spec, DataSpec(**scale.data).build(train=True), run,
                      options=TrainOptions(**{**scale.train, "steps": steps}),
                      init=start_weights(spec, scale), progress=args.progress)
    name, left, right, lidar = frame(args.scale, args.root)
    points = int((lidar > 0).sum())
    lines = [f"{FIGURE}. Ours: {name}, {points} Lidar points, cleaned by the Verify pass of "
             f"the full model ({scale.training}) after {first} and {steps} steps.", "",
             "| training step | kept | removed | picture |", "| --- | --- | --- | --- |"]
    removed = []
    for step in (first, steps):
        trainer.fit(step)
        kept = verify(trainer.net.eval(), left, right, lidar)
        trainer.net.train()
        picture = args.pictures / f"cleaned_lidar_step_{step}.png"
        save_inspection(picture, left, lidar, kept, filter_name=f"Verify at step {step}",
                        radius=1)
        removed.append(int(((lidar > 0) & ~kept).sum()))
        lines.append(f"| {step} | {points - removed[-1]} | {removed[-1]} | "
                     f"`{picture.name}` |")
    grew = removed[1] >= removed[0]
    lines += ["", f"The paper's trend (more erroneous points removed as training goes on) "
              f"{'held' if grew else 'did not hold'} at this scale: {removed[0]} removed at "
              f"step {first}, {removed[1]} at step {steps}."]
    text = "\n".join(lines) + "\n"
    atomic_write_bytes(args.table, text.encode())
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
