"""Spatial context for the merge's choice: a small CNN over the evidence maps against the
per-pixel MLP, leave-one-group-out on the tune split (issue 37, item 3).

The CNN reads the (H, W, F) evidence of :func:`lsn.merging.evidence.evidence` as an image: a
1 x 1 layer, three 3 x 3 layers of 16 channels dilated 1, 2 and 4 (a 15 px receptive field),
one logit: "the network is within 3 px where the other candidate is not", trained as the
MLP's choice is, on the pixels where exactly one of the two is right (Adam, ``--steps``
batches of 32 random 64 x 64 crops, ``--crops`` crops a version). For each held-out group of
``--kinds`` (:func:`lsn.merging.fit.folds`) it trains without the group and prints the rule's
and the CNN's D1 (KITTI's rule) on it, the choice alone (no margin): compare with the
"learned d1" of ``lsn/weights/merge-learned.json``'s ``versions`` (the MLP's choice alone, the
same folds). Reads the maps ``examples/train_merge.py`` cached (``--cache``).

    python examples/merge_cnn.py --kinds drive
"""

from __future__ import annotations

import argparse
import pickle
import time
from pathlib import Path

import numpy as np
import torch

from lsn.merging.fit import d1, folds, rights

CROP = 64


class ChoiceCNN(torch.nn.Module):
    """(B, F, H, W) evidence -> (B, 1, H, W) logit of the choice; the inputs standardised."""

    def __init__(self, features: int, mean: torch.Tensor, std: torch.Tensor, width: int = 16):
        super().__init__()
        self.register_buffer("mean", mean.view(1, -1, 1, 1))
        self.register_buffer("std", std.view(1, -1, 1, 1))
        layers: list[torch.nn.Module] = [torch.nn.Conv2d(features, width, 1), torch.nn.ReLU()]
        for dilation in (1, 2, 4):
            layers += [torch.nn.Conv2d(width, width, 3, padding=dilation, dilation=dilation),
                       torch.nn.ReLU()]
        self.body = torch.nn.Sequential(*layers, torch.nn.Conv2d(width, 1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.body((x - self.mean) / self.std)


def crops(m, rng: np.random.Generator, count: int) -> list[tuple[np.ndarray, ...]]:
    """``count`` random (F, 64, 64) crops of a version's evidence, with the choice's label
    and where it counts."""
    height, width = m.gt.shape
    right = rights(m)
    other = np.where(m.classical.valid, right[..., 1], right[..., 2])
    counts = (right[..., 0] != other) & (m.gt > 0)
    out = []
    for _ in range(count):
        y, x = rng.integers(0, height - CROP + 1), rng.integers(0, width - CROP + 1)
        window = (slice(y, y + CROP), slice(x, x + CROP))
        out.append((m.features[window].transpose(2, 0, 1).astype(np.float16),
                    right[..., 0][window], counts[window]))
    return out


def train(data: list[tuple[np.ndarray, ...]], steps: int, seed: int = 0) -> ChoiceCNN:
    x = torch.from_numpy(np.stack([d[0] for d in data]).astype(np.float32))
    y = torch.from_numpy(np.stack([d[1] for d in data])).float()
    w = torch.from_numpy(np.stack([d[2] for d in data])).float()
    flat = x.permute(1, 0, 2, 3).reshape(x.shape[1], -1)
    torch.manual_seed(seed)
    net = ChoiceCNN(x.shape[1], flat.mean(1), flat.std(1).clamp_min(1e-3))
    optimiser = torch.optim.Adam(net.parameters(), lr=3e-3)
    loss_fn = torch.nn.BCEWithLogitsLoss(reduction="none")
    generator = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        batch = torch.randint(0, len(x), (32,), generator=generator)
        optimiser.zero_grad()
        loss = (loss_fn(net(x[batch])[:, 0], y[batch]) * w[batch]).sum() / w[batch].sum().clamp_min(1)
        loss.backward()
        optimiser.step()
    return net.eval()


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cache", default="runs/merge-cache-tune")
    parser.add_argument("--kinds", nargs="+", default=["drive"],
                        choices=("drive", "scene", "error model"))
    parser.add_argument("--crops", type=int, default=6)
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    paths = sorted(Path(args.cache).glob("*.pkl"))
    rng = np.random.default_rng(0)
    maps, data = [], []
    for path in paths:
        m = pickle.loads(path.read_bytes())
        data.append(crops(m, rng, args.crops))
        m.features = m.left = m.right = None  # kept: the names and groups for the folds
        maps.append(m)
    rows = []
    for kind, group, held in folds(maps):
        if kind not in args.kinds:
            continue
        started = time.perf_counter()
        net = train([c for m, d in zip(maps, data) if not held(m) for c in d], args.steps)
        judged = []
        for path, m in zip(paths, maps):
            if not held(m):
                continue
            full = pickle.loads(path.read_bytes())
            with torch.no_grad():
                logit = net(torch.from_numpy(full.features.transpose(2, 0, 1)[None].copy()))
            other = np.where(full.classical.valid, full.classical.disparity, full.fill)
            pred = np.where(logit[0, 0].numpy() > 0, full.network, other)
            judged.append({"fold": f"{kind}/{group}", "version": m.name,
                           "rule d1": d1(full.rule, full.gt), "cnn d1": d1(pred, full.gt)})
        rows += judged
        print(f"{kind}/{group}: {len(judged)} versions, D1 rule "
              f"{np.mean([r['rule d1'] for r in judged]):.4f}, CNN choice "
              f"{np.mean([r['cnn d1'] for r in judged]):.4f} "
              f"({time.perf_counter() - started:.0f} s)", flush=True)
    return rows


if __name__ == "__main__":
    main()
