"""Does the learned merge's choice carry further with a wider net, longer training or spatial
context? Leave-one-group-out on the tune split (issue 37), the choice alone (no margin).

For each ``--hidden`` x ``--steps``, each ``--context`` (box windows, px: the mean of
:data:`CONTEXT` channels of the evidence over each window, appended to today's channels; none:
today's evidence) and each ``--cross`` (which of the :data:`CROSS` channels, each candidate
cross-examined by the other's model, are appended; none: today's evidence), one
:class:`~lsn.merging.merge_model.MergeNet` is trained without each held-out group of
``--kinds`` (:func:`lsn.merging.fit.leave_one_group_out`, every other tune version in
training) and judged on it; a line per setting gives the mean over the groups of
the rule's, the choice's and its ceiling's (``oracle3``, the nearer of the network and the
other candidate) D1 (KITTI's rule) for each kind of group (``train_merge.group_lines``), and
the choice's D1 per group. Reads the maps
``examples/train_merge.py`` cached (``--cache``). Session 23's figures are in
``docs/accuracy.md`` ("how far the choice is from its ceiling"), session 24's (``--cross``)
under "each candidate cross-examined".

    python examples/merge_probe.py --hidden 32 64 --steps 300 1000
    python examples/merge_probe.py --context 15,41 41,101
    python examples/merge_probe.py --cross none 0,1,2,3 0,1 2,3
"""

from __future__ import annotations

import argparse
import io
import json
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator
from unittest import mock

import numpy as np
import torch

from lsn.classical import census_sgm_numba
from lsn.data.noise import ERROR_MODELS
from lsn.data.validation import validation_scenes
from lsn.files import atomic_write_bytes
from lsn.matching.regression import _rows_softmax, _width_interpolated
from lsn.merging import fit
from lsn.merging.base import box_mean
from lsn.merging.evidence import FEATURES
from lsn.pipeline import fusion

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


CROSS = ("network sgm ratio", "other sgm ratio", "network mass at other",
         "network mass at own")
"""Each candidate judged by the other's model (``--cross``, by index): ``1 - S_min / S(d)``
of the census SGM's aggregate ``S`` at the network's and at the other candidate's disparity
(0: the matcher's own winner), and the network's probability within :data:`WITHIN` px of the
other candidate and of its own estimate."""

WITHIN = 3.0
"""px: the window of the network's probability mass (KITTI's 3 px)."""


def sgm_ratio(aggregate: np.ndarray, disparity: np.ndarray) -> np.ndarray:
    """(H, W) ``1 - S_min / S(d)`` of an (H, W, D) aggregate at the (H, W) disparities ``d``,
    px (``S`` linearly interpolated between planes, ``d`` clamped to the range, NaN as 0)."""
    total = aggregate.astype(np.float32)
    d = np.clip(np.nan_to_num(disparity, nan=0.0), 0, total.shape[-1] - 1)
    low = np.floor(d).astype(np.int64)
    high = np.minimum(low + 1, total.shape[-1] - 1)
    t = (d - low).astype(np.float32)
    at = (np.take_along_axis(total, low[..., None], -1)[..., 0] * (1 - t)
          + np.take_along_axis(total, high[..., None], -1)[..., 0] * t)
    return 1 - total.min(-1) / np.maximum(at, 1.0)


def mass_within(scores: Any, targets: list[np.ndarray], shape: tuple[int, int]
                ) -> np.ndarray:
    """(len(targets), H, W): the network's probability (the soft-argmin's distribution of
    ``scores``, :class:`lsn.pipeline.confidence.Scores`, cropped to ``shape``) within
    :data:`WITHIN` px of each (H, W) map of ``targets``, px, a row at a time."""
    z, rows, values = _width_interpolated(scores.cost, scores.size, scores.max_disparity)
    height, width = shape
    out = np.zeros((len(targets), height, width), np.float32)
    with torch.no_grad():
        for y in range(height):
            p = _rows_softmax(z, [rows[y]])[0, 0, :width]  # (W, D)
            for i, target in enumerate(targets):
                near = (values[None] - torch.from_numpy(target[y, :, None]).to(values)).abs()
                out[i, y] = (p * (near <= WITHIN)).sum(-1).numpy()
    return out


@contextmanager
def _kept(found: dict) -> Iterator[None]:
    """Within the block, lsn.fuse's census SGM aggregate (``found["S"]``) and network scores
    (``found["scores"]``) of the last call are kept."""
    match, capture = census_sgm_numba.match, fusion.capture_scores

    def keep_match(*args: Any, **kwargs: Any) -> tuple:
        out = match(*args, **kwargs)
        found["S"] = out[0]
        return out

    @contextmanager
    def keep_scores(net: torch.nn.Module) -> Iterator[Any]:
        with capture(net) as scores:
            found["scores"] = scores
            yield scores

    with mock.patch.object(census_sgm_numba, "match", keep_match), \
            mock.patch.object(fusion, "capture_scores", keep_scores):
        yield


def cross_channels(scene: Any) -> np.ndarray:
    """(H, W, len(CROSS)) float16: the :data:`CROSS` channels of a tune version, from one
    :func:`lsn.merging.fit.scene_maps` call (the maps of the merge cache, the same call)."""
    found: dict = {}
    with _kept(found):
        m = fit.scene_maps(scene)
    valid = m.classical.valid
    other = np.where(valid, m.classical.disparity, m.fill)  # the evidence's other candidate
    mass = mass_within(found["scores"], [other.astype(np.float32), m.network],
                       m.network.shape)
    return np.stack([sgm_ratio(found["S"], m.network), sgm_ratio(found["S"], other),
                     *mass], -1).astype(np.float16)


def cross_of_tune(folder: Path) -> dict[str, np.ndarray]:
    """Scene name -> its :func:`cross_channels`, of every tune version that
    ``train_merge.tune_maps`` reads (the seed 0, 64 and 16 lines, every error model), each
    made once and kept in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    out: dict[str, np.ndarray] = {}
    for noise in ERROR_MODELS:
        for scene in validation_scenes(split="tune", lines=[64, 16], seed=0, noise=noise):
            if scene.name in out:  # a real scan's versions come with every error model
                continue
            path = folder / (scene.name.replace("/", "_") + ".npy")
            if not path.is_file():
                atomic_write_bytes(path, _npy(cross_channels(scene)))
            out[scene.name] = np.load(path)
    return out


def _npy(array: np.ndarray) -> bytes:
    """``array`` as the bytes of a .npy file."""
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def indices_of(text: str) -> list[int]:
    """``"0,2"`` -> [0, 2]; ``"none"`` -> [] (no :data:`CROSS` channel)."""
    return [] if text == "none" else [int(v) for v in text.split(",")]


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
    parser.add_argument("--cross", nargs="+", default=["none"],
                        help="which CROSS channels to append, e.g. 0,1,2,3; none: today's "
                        "evidence")
    parser.add_argument("--cross-cache", default="runs/merge-cross-tune",
                        help="where the CROSS channels of each tune version are kept")
    parser.add_argument("--pixels", type=int, default=2500, help="samples of each version")
    parser.add_argument("--json", default=None, help="write every figure here")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    maps = train_merge.tune_maps(argparse.Namespace(
        seeds=[0], lines=[64, 16], error_models=list(train_merge.ERROR_MODELS),
        cache=args.cache))
    evidence = {m.name: m.features for m in maps}
    cross = (cross_of_tune(Path(args.cross_cache)) if args.cross != ["none"] else {})
    found: dict = {}
    for text, chosen in ((t, c) for t in args.context for c in args.cross):
        for m in maps:
            m.features = with_context(evidence[m.name], windows_of(text))
            if indices_of(chosen):
                extra = cross[m.name.partition("#")[0]][..., indices_of(chosen)]
                m.features = np.concatenate([m.features, extra.astype(np.float32)], -1)
        for hidden in args.hidden:
            for steps in args.steps:
                started = time.perf_counter()
                held = fit.leave_one_group_out(maps, args.pixels, kinds=args.kinds,
                                               hidden=hidden, steps=steps)
                _, figures = train_merge.group_lines(held.rows, ("rule", "learned", "oracle3"))
                name = f"context {text}, cross {chosen}, {hidden} hidden, {steps} steps"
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
