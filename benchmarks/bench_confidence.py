"""Does lsn's confidence mean a probability, and does it rank the errors? (issues 14, 30)

For every version of a validation split (:func:`lsn.merging.fit.version_maps`: the simulated
Lidar at ``--lines`` and ``--seeds``, the real scans; :func:`lsn.fuse` run once at its defaults,
cached in ``--cache``), each confidence below is judged on the judged pixels of the disparity it
belongs to, "right" meaning within 3 px of the truth:

- ``network spread``: c_net = exp(-sigma / 2 px), the network's own (the rule's disparity);
- ``blend``: the rule's confidence before issue 30 (:func:`lsn.pipeline.confidence.blend`:
  c_net with the agreement of the kept Lidar and the classical matcher's kept pixels);
- ``rule``: what ``FuseResult.confidence`` is now at the defaults: the probability of what the
  rule took, by the shipped merge model through the rule's calibration;
- ``learned``: the learned merge's own disparity and its calibrated probability.

Per confidence: the expected calibration error (ECE, 10 bins, pooled over the versions'
pixels, each version weighted alike), the area under the sparsification curve (least
confident removed first, bad-3 of the rest; lower is better) and its ratio to the oracle's
(pixels ordered by their true error); per merge, bad-3 with a 95% interval over scenes and
seeds (:mod:`lsn.intervals`) and the learned merge's ratio to the rule. It writes the
reliability diagram (share right against mean p per bin) as a PNG and the figures as JSON.

    python benchmarks/bench_confidence.py --split tune --cache runs/merge-cache --seeds 0 1 2
    python benchmarks/bench_confidence.py --split report --cache runs/merge-cache-report \\
        --seeds 0 1 2 --json docs/confidence-report.json --plot docs/images/reliability.png
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from lsn.files import atomic_write_bytes
from lsn.intervals import summary
from lsn.merging.calibration import WITHIN
from lsn.merging.evidence import FEATURES
from lsn.data.validation import validation_scenes
from lsn.merging.fit import bad3, oracle3, version_maps
from lsn.merging.merge_model import choose, load_merge_model, shipped
from lsn.metrics import expected_calibration_error, reliability, sparsification

CONFIDENCES = ("network spread", "blend", "rule", "learned")
PIXELS = 20000
"""Judged pixels drawn from each version for the pooled calibration figures."""


def judge(m, model) -> dict:
    """One version: per confidence its (error, p) at the judged pixels; per merge its bad-3."""
    judged = m.gt > 0
    p = model.probabilities(m.features)
    learned = choose(m.network, m.classical, m.fill, p)
    learned_conf = model.confidence(p, learned.source, "learned")
    rule_error = np.abs(m.rule - m.gt)[judged]
    spread = m.features[..., FEATURES.index("network confidence")]
    found = {"network spread": (rule_error, spread[judged]),
             "blend": (rule_error, m.blend[judged]),
             "rule": (rule_error, model.confidence(p, m.source, "rule")[judged]),
             "learned": (np.abs(learned.disparity - m.gt)[judged], learned_conf[judged])}
    bad = {"rule": bad3(m.rule, m.gt), "learned": bad3(learned.disparity, m.gt),
           "oracle": bad3(oracle3(m), m.gt)}
    return {"confidences": found, "bad3": bad}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--split", default="tune", choices=("tune", "report"))
    parser.add_argument("--cache", type=Path, required=True,
                        help="each version's lsn.fuse maps are kept here (one folder a split)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--lines", type=int, nargs="+", default=[64, 16])
    parser.add_argument("--weights", default=None, help="a learned merge (default: shipped)")
    parser.add_argument("--json", type=Path, default=None, help="write the figures here")
    parser.add_argument("--plot", type=Path, default=None, help="the reliability diagram")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    model = shipped() if args.weights is None else load_merge_model(args.weights)
    maps = version_maps(lambda seed: validation_scenes(split=args.split, lines=args.lines,
                                                       seed=seed), args.cache, args.seeds)
    rng = np.random.default_rng(0)
    pooled = {c: ([], []) for c in CONFIDENCES}
    auc = {c: [] for c in CONFIDENCES + ("oracle rule", "oracle learned")}
    values: dict[str, dict[str, dict[str, float]]] = {"rule": {}, "learned": {}, "oracle": {}}
    for m in maps:
        found = judge(m, model)
        scene, _, version = m.name.partition("@")
        for merge, value in found["bad3"].items():
            values[merge].setdefault(scene, {})[version] = value
        for name, (error, p) in found["confidences"].items():
            pick = rng.choice(error.size, min(PIXELS, error.size), replace=False)
            pooled[name][0].append(error[pick] <= WITHIN)
            pooled[name][1].append(p[pick])
            auc[name].append(sparsification(error, p)[1])
        for merge in ("rule", "learned"):
            error = found["confidences"][merge][0]
            auc[f"oracle {merge}"].append(sparsification(error, -error)[1])
        print(f"{m.name}: " + ", ".join(f"{k} {v:.4f}" for k, v in found["bad3"].items()),
              file=sys.stderr, flush=True)
    figures: dict = {"split": args.split, "versions": len(maps),
                     "scenes": len(values["rule"]), "seeds": args.seeds, "lines": args.lines}
    for merge in ("rule", "learned", "oracle"):
        figures[f"bad-3 {merge}"] = summary(values, merge, None if merge == "rule" else "rule")
    diagram = {}
    for name in CONFIDENCES:
        right, p = (np.concatenate(v) for v in pooled[name])
        mean_p, share, count = reliability(p, right)
        diagram[name] = share.tolist()
        oracle = np.mean(auc["oracle learned" if name == "learned" else "oracle rule"])
        figures[f"confidence {name}"] = {
            "ece": expected_calibration_error(p, right), "auc": float(np.mean(auc[name])),
            "auc / oracle": float(np.mean(auc[name]) / oracle),
            "bins": {"mean p": mean_p.tolist(), "share right": share.tolist(),
                     "count": count.tolist()}}
    print(f"\n{args.split} split, {len(maps)} versions of {figures['scenes']} scenes")
    print("| confidence | ECE | sparsification AUC | AUC / oracle's |\n| --- | --- | --- | --- |")
    for name in CONFIDENCES:
        f = figures[f"confidence {name}"]
        print(f"| {name} | {f['ece']:.4f} | {f['auc']:.4f} | {f['auc / oracle']:.2f}x |")
    print("\n| merge | bad-3 [95%] | / rule [95%] |\n| --- | --- | --- |")
    for merge in ("rule", "learned", "oracle"):
        f = figures[f"bad-3 {merge}"]
        ratio = (f"{f['ratio']:.2f}x [{f['ratio_low']:.2f}, {f['ratio_high']:.2f}]"
                 if "ratio" in f else "")
        print(f"| {merge} | {f['mean']:.4f} [{f['low']:.4f}, {f['high']:.4f}] | {ratio} |")
    if args.json is not None:
        atomic_write_bytes(args.json, (json.dumps(figures, indent=1) + "\n").encode())
    if args.plot is not None:
        from lsn.io import write_image
        from lsn.viz import line_plot

        centres = [(k + 0.5) / 10 for k in range(10)]
        series = {"ideal": centres, **diagram}
        write_image(args.plot, line_plot(
            series, [f"{c:.2f}" for c in centres], y_max=1.0,
            title=f"Reliability, {args.split} split ({len(maps)} versions)",
            x_title="confidence (bin centre)", y_title="share within 3 px"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
