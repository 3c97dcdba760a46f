"""The paper's input-sparsity figure (Fig. 6): one trained network judged with 0 to 64 Lidar
lines, the scan thinned vertically and horizontally.

    python examples/input_sparsity.py                   # CPU scale (the full model's row)
    python examples/input_sparsity.py --scale paper --root /data/kitti

Options as the other ablation examples' (``examples/_ablation_cli.py``), plus ``--plot``.

The network is the full model of ``examples/feedback_loop.py`` (:mod:`lsn.ablation`, the
same training folder: it trains once for both). For ``n`` lines it sees ``n`` of the 64
beams, evenly spread (:func:`lsn.data.geometry.reduce_lines`'s choice), and one point in
``64 / n`` along each beam: the paper's "downsampled the vertical and horizontal
resolution"; 0 lines is pure stereo (:attr:`lsn.ablation.Row.lidar_lines`: at CPU scale
simulated beams on the real validation scenes, every ``64 / n``-th column of them; at paper
scale KITTI 141's real scans thinned by :class:`lsn.data.Kitti141`).

It writes a markdown table and a PNG plot (bad-3 and Abs Rel against the lines). The paper
prints no numbers for the figure; its text says the network "performs equally well when
using 8 or more lines": the last line says whether that held here (bad-3 from 8 to 64
lines within 0.005 of each other) and whether the Lidar helps at all (64 lines better
than 0).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from _ablation_cli import EXAMPLES, parse, scale_from
from lsn.ablation import LABELS, METRICS, Row, train_row
from lsn.files import atomic_write_bytes
from lsn.io import write_image
from lsn.viz import line_plot

NAME = "input_sparsity"

LINES = (0, 1, 2, 4, 8, 16, 32, 64)
"""The Lidar densities of the figure, in beams of the 64."""


def options(parser: argparse.ArgumentParser) -> None:
    """The options beyond the ablation examples' (:func:`_ablation_cli.parse`)."""
    parser.add_argument("--plot", type=Path, default=EXAMPLES / "results" / f"{NAME}.png",
                        help=f"the PNG plot (default: examples/results/{NAME}.png)")


def main(argv: list[str] | None = None) -> int:
    args = parse(NAME, __doc__, argv, extra=options)
    lines_judged = (0, 8, 64) if args.smoke else LINES
    scale = scale_from(args)
    steps = scale.train["steps"]
    net = train_row(Row("Full model"), scale, args.out, progress=args.progress)
    results = {n: scale.evaluate(net, Row(f"{n} lines", lidar_lines=n)) for n in lines_judged}
    head = ["Lidar lines"] + [LABELS[m] for m in METRICS]
    rows = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    rows += ["| " + " | ".join([str(n)] + [f"{results[n][m]:.4f}" for m in METRICS]) + " |"
             for n in lines_judged]
    dense = [results[n]["kitti_bad3"] for n in lines_judged if n >= 8]
    flat = max(dense) - min(dense) <= 0.005
    helps = results[64]["kitti_bad3"] < results[0]["kitti_bad3"]
    text = "\n".join([
        "Input sparsity (Fig. 6): the paper gives no numbers, only the plot and \"performs "
        "equally well when using 8 or more lines\".", "", *rows, "",
        f"The network: the full model, {scale.training}, {steps} steps; "
        f"{scale.judging} (here with the lines of each row).",
        "", f"The paper's trend (8 to 64 lines equally good) {'held' if flat else 'did not hold'}"
        f" at this scale (bad-3 from {min(dense):.4f} to {max(dense):.4f}); the Lidar "
        f"{'helps' if helps else 'does not help'} (64 lines {results[64]['kitti_bad3']:.4f}, "
        f"0 lines {results[0]['kitti_bad3']:.4f})."]) + "\n"
    atomic_write_bytes(args.table, text.encode())
    write_image(args.plot, line_plot(
        {LABELS[m]: [results[n][m] for n in lines_judged] for m in ("kitti_bad3", "abs_rel")},
        [str(n) for n in lines_judged], title="Input sparsity (lower is better)",
        x_title="Lidar lines (vertical and horizontal thinning of 64)",
        y_title="error (fraction)"))
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
