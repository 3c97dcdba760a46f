"""Where the network alone beats the fused map on the tune drives, and what the merge misses
there (issue 37, item 5).

On the tune drives' KITTI 2015 frames with their real scans (the maps of
``examples/train_merge.py``'s cache), D1 (KITTI's rule) of the network alone, the rule's merge,
the learned merge (trained leave-one-drive-out on every other tune version: no frame judges a
model that saw its drive) and the per-pixel oracle, in regions of the image: KITTI's cars (its
object map), far range (truth below 15 px, beyond ~26 m), near range (above 40 px), the rows
above the scan's first row in each column (no Lidar there), the matcher's holes (its
left-right check rejected the pixel) and the rest. Each region's share of the judged pixels
is given, and how often the network is right where the rule's choice is wrong (and back).
``--picture`` draws one frame: where the network is right and the merge wrong (red), the
other way (blue), both wrong (white).

    python examples/merge_regions.py --picture docs/images/network-trust.png
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from lsn.data.validation import scene_names, validation_scenes
from lsn.merging.fit import folds, samples, train, version_maps
from lsn.merging.merge_model import MergeModel, choose

REGIONS = ("all", "cars", "far (< 15 px)", "near (> 40 px)", "above the scan",
           "matcher's holes", "rest")


def right(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """KITTI's rule: within 3 px or 5% of the truth."""
    error = np.abs(pred - gt)
    return (error <= 3.0) | (error <= 0.05 * gt)


def regions(m) -> dict[str, np.ndarray]:
    """(H, W) bool masks of the judged pixels in each of :data:`REGIONS`."""
    judged = m.gt > 0
    cars = judged & (m.objects > 0) if m.objects is not None else np.zeros_like(judged)
    lidar = m.lidar if m.lidar is not None else np.zeros_like(m.gt)
    has = lidar > 0
    first = np.where(has.any(0), has.argmax(0), m.gt.shape[0])
    above = judged & (np.arange(m.gt.shape[0])[:, None] < first[None, :])
    holes = judged & ~np.asarray(m.classical.valid, bool)
    out = {"all": judged, "cars": cars, "far (< 15 px)": judged & (m.gt < 15),
           "near (> 40 px)": judged & (m.gt > 40), "above the scan": above,
           "matcher's holes": holes}
    out["rest"] = judged & ~(cars | out["far (< 15 px)"] | out["near (> 40 px)"] | above | holes)
    return out


def main(argv: list[str] | None = None) -> str:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cache", default="runs/merge-cache-tune")
    parser.add_argument("--pixels", type=int, default=2500)
    parser.add_argument("--picture", default=None, help="draw one tune frame here (PNG)")
    parser.add_argument("--frame", default="kitti2015_scans/000027_10@scan")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    from lsn.data.noise import ERROR_MODELS

    maps, seen = [], set()
    for noise in ERROR_MODELS:
        found = version_maps(lambda seed, noise=noise: validation_scenes(
            split="tune", seed=seed, noise=noise), args.cache, (0,))
        maps += [m for m in found if m.name not in seen]
        seen |= {m.name for m in found}
    drives = [m for m in maps if (m.group or "").startswith("kitti2015_scans/")]
    assert drives, f"no tune drive in {scene_names()[:3]}..."
    learned: dict[str, np.ndarray] = {}
    for kind, group, held in folds(maps):
        if kind != "drive":
            continue
        model = MergeModel([train(*samples([m for m in maps if not held(m)], args.pixels))])
        for m in (m for m in maps if held(m)):
            learned[m.name] = choose(m.network, m.classical, m.fill,
                                     model.probabilities(m.features)).disparity
    counts = {r: {k: [0, 0] for k in ("network", "rule", "learned", "oracle")} for r in REGIONS}
    swaps = {r: [0, 0] for r in REGIONS}
    for m in drives:
        best = np.where(np.abs(m.network - m.gt) < np.abs(m.fill - m.gt), m.network, m.fill)
        best = np.where(m.classical.valid & (np.abs(m.classical.disparity - m.gt)
                                             < np.abs(best - m.gt)), m.classical.disparity, best)
        rights = {"network": right(m.network, m.gt), "rule": right(m.rule, m.gt),
                  "learned": right(learned[m.name], m.gt), "oracle": right(best, m.gt)}
        for region, mask in regions(m).items():
            for key, ok in rights.items():
                counts[region][key][0] += int((~ok & mask).sum())
                counts[region][key][1] += int(mask.sum())
            swaps[region][0] += int((rights["network"] & ~rights["rule"] & mask).sum())
            swaps[region][1] += int((~rights["network"] & rights["rule"] & mask).sum())
    total = counts["all"]["rule"][1]
    lines = [f"{len(drives)} versions of the tune drives' frames (real scans at 64, 32 and 16 "
             "beams), D1 pooled over their judged pixels; the learned merge leave-one-drive-out",
             "", "| region | share of pixels | network | rule | learned | oracle | network "
             "right, rule wrong | rule right, network wrong |", "|" + " --- |" * 8]
    for region in REGIONS:
        c = counts[region]
        n = c["rule"][1]
        if not n:
            continue
        lines.append(f"| {region} | {n / total:.1%} | " + " | ".join(
            f"{c[k][0] / n:.4f}" for k in ("network", "rule", "learned", "oracle"))
            + f" | {swaps[region][0] / n:.2%} | {swaps[region][1] / n:.2%} |")
    text = "\n".join(lines)
    print(text)
    if args.picture:
        picture(next(m for m in drives if m.name == args.frame), learned[args.frame],
                args.picture)
    return text


def picture(m, learned: np.ndarray, path: str) -> None:
    """The left image, dimmed, with the pixels where the network is right and the rule's
    merge wrong in red, the other way in blue, both wrong in white; below it the same for the
    learned merge."""
    from lsn.io import write_image

    panels = []
    grey = m.left.mean(axis=2) if m.left.ndim == 3 else m.left.astype(np.float32)
    for merged in (m.rule, learned):
        net_ok, merge_ok = right(m.network, m.gt), right(merged, m.gt)
        judged = m.gt > 0
        image = np.repeat((grey * 0.5)[..., None], 3, axis=2).astype(np.uint8)
        image[judged & net_ok & ~merge_ok] = (255, 40, 40)
        image[judged & ~net_ok & merge_ok] = (60, 120, 255)
        image[judged & ~net_ok & ~merge_ok] = (255, 255, 255)
        panels.append(image)
    write_image(path, np.concatenate(panels, axis=0))


if __name__ == "__main__":
    main()
