"""Training and judging the learned merge on scenes with ground truth (issue 30).

:func:`scene_maps` runs :func:`lsn.fuse` once on a scene (the rule's merge, every detail kept)
and keeps what a merge sees and the truth; :func:`samples` draws pixels of those maps with
their labels ("the network is within 3 px", "the classical matcher is", "its fill is");
:func:`train` fits a :class:`~lsn.merging.merge_model.MergeNet` to them (full-batch Adam, binary
cross-entropy, the classical label only where the matcher has a value);
:func:`leave_one_group_out` trains once per held-out group (:func:`folds`: a drive, a scene,
a simulated Lidar error model) on the others and judges that group, so that no group judges a
model it trained, and keeps the held-out probabilities of what each merge took, from which
:func:`calibration` fits the curves of :mod:`lsn.merging.calibration`.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np
import torch

from lsn.classical.base import ClassicalDisparity
from lsn.errors import InputError
from lsn.merging.base import Merged
from lsn.merging.calibration import WITHIN, Table, isotonic
from lsn.merging.evidence import evidence
from lsn.merging.merge_model import SOURCES, Margin, MergeModel, MergeNet, choose, margins
from lsn.pipeline.confidence import CLASSICAL_WEIGHT, LIDAR_WEIGHT, blend
from lsn.config.registries import MERGES
from lsn.pipeline.fusion import GUIDE_LIDAR, checked_lidar
from lsn.random_state import seeded


@dataclass
class SceneMaps:
    """One scene version as a merge sees it, with its truth; every array (H, W), px.

    ``features`` and ``fill`` (:func:`~lsn.merging.evidence.evidence`) are computed from the
    stored inputs, and again after unpickling (they are not pickled), so that a cache of maps
    outlives a change of :data:`~lsn.merging.evidence.FEATURES`.
    """

    name: str
    scene: str
    network: np.ndarray
    network_confidence: np.ndarray
    classical: ClassicalDisparity
    left: np.ndarray   # uint8, the pair at the merge's size
    right: np.ndarray
    lidar: np.ndarray | None  # the (checked) Lidar that guided, 0 = no point
    rule: np.ndarray    # lsn.fuse's own merge
    source: np.ndarray  # what the rule took (Merged.source)
    blend: np.ndarray   # the rule's confidence before issue 30 (lsn.pipeline.confidence.blend)
    gt: np.ndarray      # 0 = unknown
    features: np.ndarray | None = None  # (H, W, F)
    fill: np.ndarray | None = None
    group: str | None = None            # what a leave-one-out holds out together
    objects: np.ndarray | None = None   # KITTI's object map, where the scene has one

    def __post_init__(self) -> None:
        if self.features is None:
            self.features, self.fill = evidence(self.network, self.classical, self.left,
                                                self.right, self.network_confidence, self.lidar)

    def __getstate__(self) -> dict:
        return {**self.__dict__, "features": None, "fill": None}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.__post_init__()


RULE = "confidence"
"""The merge a learned one competes with and falls back to (:data:`lsn.MERGES`: the rule of
:mod:`lsn.merging.confidence_merge`), whatever lsn.fuse's default is: the maps' ``rule`` and
``source``."""


def _unscored_rule(*args: Any, **kwargs: Any) -> Merged:
    """The rule (:data:`RULE`), not asked to score (a function: no ``takes_score``), with a
    placeholder confidence (zeros): the maps a merge model trains on must not depend on the
    shipped merge model, which scores the rule and is lsn.fuse's default merge."""
    merged = MERGES.build(RULE)(*args, **kwargs)
    merged.confidence = np.zeros(merged.disparity.shape, np.float32)
    return merged


def scene_maps(scene: Any, **fuse_options: Any) -> SceneMaps:
    """:class:`SceneMaps` of a validation scene (``left``, ``right`` uint8, ``lidar_left``,
    ``gt``, ``name``) from one :func:`lsn.fuse` call with ``fuse_options`` (at scale 1: the
    maps are those its merge sees)."""
    import lsn

    fuse_options.setdefault("merge", _unscored_rule)
    lidar = scene.lidar_input() if hasattr(scene, "lidar_input") else {
        "lidar_left": scene.lidar_left}
    result = lsn.fuse(scene.left, scene.right, **lidar, return_details=True, progress=False,
                      **fuse_options)
    lidar = result.lidar_left  # as lsn.fuse hands it to its merge: the Lidar that guided
    if lidar is not None and fuse_options.get("guide_lidar", GUIDE_LIDAR) == "checked":
        lidar = checked_lidar(scene.left, scene.right, result.range.max_disparity, lidar)
    gt = np.nan_to_num(np.asarray(scene.gt, np.float32), nan=0.0, posinf=0.0)
    kept = None if result.kept_left is None else np.where(result.kept_left, result.lidar_left, 0)
    sure = np.where(result.classical.valid, result.classical.disparity, 0.0)
    old = blend(result.network_confidence, result.disparity, (kept, LIDAR_WEIGHT),
                (sure, CLASSICAL_WEIGHT))
    return SceneMaps(scene.name, scene.name.partition("@")[0], result.network,
                     result.network_confidence, result.classical, scene.left, scene.right,
                     lidar, result.disparity, result.source, old, np.maximum(gt, 0.0),
                     group=getattr(scene, "group", scene.name.partition("@")[0]),
                     objects=getattr(scene, "objects", None))


def cached(cache: str | Path, key: str, make: Callable[[], SceneMaps]) -> SceneMaps:
    """``make()``, kept as ``cache/KEY.pkl`` (written atomically) and read from there next
    time: the maps of one version are computed once."""
    from lsn.files import atomic_write_bytes

    path = Path(cache) / (key.replace("/", "_") + ".pkl")
    if path.is_file():
        return pickle.loads(path.read_bytes())
    found = make()
    atomic_write_bytes(path, pickle.dumps(found))
    print(f"{key}: mapped", flush=True)
    return found


def maps_stamp() -> dict[str, str]:
    """What :func:`scene_maps` depends on beyond the scene: the shipped network's weights
    (their sha256), the classical matcher and the Lidar that guides it (lsn.fuse's
    defaults), and the rule whose merge the maps hold (:data:`RULE`; a cache without it was
    made when lsn.fuse's default merge stood in for the rule). The evidence is recomputed
    from the maps, so it is not part of it."""
    import hashlib

    from lsn.pipeline.fusion import CLASSICAL_MATCHER, MODEL

    weights = Path(__file__).resolve().parents[1] / "weights" / f"{MODEL}.safetensors"
    return {"network": f"{MODEL} sha256 {hashlib.sha256(weights.read_bytes()).hexdigest()}",
            "classical": CLASSICAL_MATCHER, "guide_lidar": GUIDE_LIDAR, "rule": RULE}


def check_cache(cache: str | Path) -> None:
    """Refuse a cache of maps made with another network or matcher (``cache/stamp.json``,
    :func:`maps_stamp`; written on first use): stale maps would train a merge for a
    network that no longer runs."""
    import json

    from lsn.files import atomic_write_bytes

    path = Path(cache) / "stamp.json"
    stamp = maps_stamp()
    if not path.is_file():
        atomic_write_bytes(path, (json.dumps(stamp, indent=1) + "\n").encode())
        return
    found = json.loads(path.read_text())
    if found != stamp:
        changed = sorted(k for k in set(found) | set(stamp) if found.get(k) != stamp.get(k))
        raise InputError(f"cache: {str(cache)!r} holds maps of another {', '.join(changed)} "
                         f"({found}; now {stamp}); pass another cache folder or empty it")


def version_maps(scenes: Callable[[int], Iterable[Any]], cache: str | Path,
                 seeds: Sequence[int] = (0,)) -> list[SceneMaps]:
    """:class:`SceneMaps` of every scene version ``scenes(seed)`` gives for each of ``seeds``
    (e.g. ``lambda seed: validation_scenes(split="tune", seed=seed)``; a real scan's
    versions, ``seed`` None, once), named ``scene@version#seed``, cached in ``cache`` (made
    with the network and matcher of :func:`maps_stamp`, :func:`check_cache`)."""
    check_cache(cache)
    maps = []
    for i, seed in enumerate(seeds):
        for scene in scenes(seed):
            if scene.seed is None and i > 0:
                continue  # a real scan has one version

            def make(scene: Any = scene, seed: int = seed) -> SceneMaps:
                found = scene_maps(scene)
                if scene.seed is not None:
                    found.name = f"{scene.name}#{seed}"
                return found

            maps.append(cached(cache, f"{scene.name}_{seed}", make))
    return maps


def candidates(m: SceneMaps) -> np.ndarray:
    """(H, W, 3) the three candidates' disparities, in the order of :data:`SOURCES` (the
    classical one 0 where it has no value)."""
    return np.stack([m.network, np.where(m.classical.valid, m.classical.disparity, 0.0),
                     m.fill], -1)


def rights(m: SceneMaps) -> np.ndarray:
    """(H, W, 3) whether each candidate is within 3 px of the truth (False where it has no
    value; meaningful where ``gt > 0``)."""
    right = np.abs(candidates(m) - m.gt[..., None]) <= WITHIN
    right[..., 1] &= m.classical.valid
    return right


def samples(maps: Sequence[SceneMaps], pixels: int = 20000, seed: int = 0
            ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(x, labels, mask)``: up to ``pixels`` judged pixels of each version, (N, F) evidence,
    (N, 4) labels of :data:`~lsn.merging.merge_model.OUTPUTS` (each of :data:`SOURCES` within 3
    px; the network within 3 px where the other candidate is not) and (N, 4) which labels
    count (the classical one only where the matcher has a value, the choice only where
    exactly one of the network and the other candidate is within 3 px)."""
    rng = np.random.default_rng(seed)
    xs, ys, ms = [], [], []
    for m in maps:
        judged = np.flatnonzero(m.gt.ravel() > 0)
        pick = rng.choice(judged, min(pixels, judged.size), replace=False)
        valid = m.classical.valid.ravel()[pick]
        right = rights(m).reshape(-1, len(SOURCES))[pick]
        other = np.where(valid, right[:, 1], right[:, 2])
        xs.append(m.features.reshape(-1, m.features.shape[-1])[pick])
        ys.append(np.concatenate([right, right[:, :1]], 1))
        ms.append(np.stack([np.ones_like(valid), valid, np.ones_like(valid),
                            right[:, 0] != other], 1))
    return tuple(torch.from_numpy(np.concatenate(v).astype(np.float32)) for v in (xs, ys, ms))


def train(x: torch.Tensor, labels: torch.Tensor, mask: torch.Tensor, *, hidden: int = 32,
          steps: int = 300, lr: float = 1e-2, seed: int = 0) -> MergeNet:
    """A :class:`MergeNet` fitted to the samples of :func:`samples` (standardised by their
    own mean and spread): full-batch Adam on the binary cross-entropy of each output over the
    samples where it counts, the outputs weighted alike."""
    with seeded(seed):
        net = MergeNet(x.shape[1], hidden, labels.shape[1])
    net.mean.copy_(x.mean(0))
    net.std.copy_(x.std(0).clamp_min(1e-3))
    optimiser = torch.optim.Adam(net.parameters(), lr=lr)
    loss_fn = torch.nn.BCEWithLogitsLoss(reduction="none")
    counts = mask.sum(0).clamp_min(1.0)
    for _ in range(steps):
        optimiser.zero_grad()
        loss = ((loss_fn(net(x), labels) * mask).sum(0) / counts).mean()
        loss.backward()
        optimiser.step()
    return net.eval()


def train_members(maps: Sequence[SceneMaps], pixels: int = 20000, members: int = 1,
                  **train_options: Any) -> list[MergeNet]:
    """``members`` :class:`MergeNet` of :func:`train`, member ``k`` on the samples
    :func:`samples` draws with seed ``k`` and from the initial weights of seed ``k`` (member
    0 is the single net of seed 0): an ensemble whose averaged probabilities
    (:class:`~lsn.merging.merge_model.MergeModel`) vary less with the draw than one net's."""
    if members < 1:
        raise InputError(f"members: expected at least 1, got {members}")
    return [train(*samples(maps, pixels, seed=k), seed=k, **train_options)
            for k in range(members)]


def bad3(pred: np.ndarray, gt: np.ndarray) -> float:
    """Share of the judged pixels (``gt > 0``) off by more than 3 px."""
    judged = gt > 0
    return float((np.abs(pred - gt)[judged] > WITHIN).mean()) if judged.any() else float("nan")


def oracle(network: np.ndarray, classical: ClassicalDisparity | None, gt: np.ndarray
           ) -> np.ndarray:
    """The per-pixel best of the two estimates: the classical disparity where it is valid and
    nearer the truth ``gt`` than the network's, the network's elsewhere. The ceiling of any
    choice between the two (it reads the truth: a bound, not a method)."""
    if classical is None:
        return network
    better = classical.valid & (np.abs(classical.disparity - gt) < np.abs(network - gt))
    return np.where(better, classical.disparity, network)


def oracle3(m: SceneMaps) -> np.ndarray:
    """The per-pixel best of the three candidates (the network, the classical disparity where
    valid, its fill where not): the ceiling of :func:`~lsn.merging.merge_model.choose`."""
    error = np.abs(candidates(m) - m.gt[..., None])
    error[..., 1][~m.classical.valid] = np.inf
    error[..., 2][m.classical.valid] = np.inf
    return np.take_along_axis(candidates(m), error.argmin(-1)[..., None], -1)[..., 0]


def d1(pred: np.ndarray, gt: np.ndarray) -> float:
    """KITTI's D1: share of the judged pixels (``gt > 0``) off by more than 3 px and 5%."""
    judged = gt > 0
    error = np.abs(pred - gt)[judged]
    return (float(((error > WITHIN) & (error > 0.05 * gt[judged])).mean()) if judged.any()
            else float("nan"))


def error_model(name: str) -> str:
    """The Lidar error model of a version's name: the preset after ``~``
    (``cones@64~scanner-outliers``), ``"scanner"`` (the protocol's, no ``~``), or ``"real"``
    (a real scan: ``@holdout``, ``@scan``)."""
    version = name.partition("@")[2].partition("#")[0]
    if version.startswith(("holdout", "scan")):
        return "real"
    return version.partition("~")[2] or "scanner"


Fold = tuple[str, str, Callable[[SceneMaps], bool]]
"""``(kind, name, held out?)``: ``"drive"``, ``"scene"`` or ``"error model"``."""


def folds(maps: Sequence[SceneMaps]) -> list[Fold]:
    """The held-out groups a learned merge is chosen by (issue 37): each drive of the driving
    frames with real scans (their frames are near-copies), each other scene (all its
    versions), and each simulated Lidar error model (its versions of every scene; real scans
    stay in training)."""
    out: list[Fold] = []
    groups = dict.fromkeys(m.group or m.scene for m in maps)
    for group in groups:
        kind = "drive" if group.startswith("kitti2015_scans/") else "scene"
        out.append((kind, group, lambda m, g=group: (m.group or m.scene) == g))
    for model in dict.fromkeys(error_model(m.name) for m in maps):
        if model != "real":
            out.append(("error model", model, lambda m, e=model: error_model(m.name) == e))
    return out


@dataclass
class HeldOut:
    """What :func:`leave_one_group_out` found: ``rows`` (``kind/group`` -> version ->
    {"rule", "learned", "oracle", "oracle3", "network"}: bad-3, and the same with ``" d1"``:
    KITTI's D1) and ``taken`` (merge -> source -> (raw p, right) of judged pixels, each
    version's scored by the model that did not train on its drive or scene)."""

    rows: dict[str, dict[str, dict[str, float]]]
    taken: dict[str, dict[str, tuple[list[np.ndarray], list[np.ndarray]]]]


def margin_key(margin: Margin | None) -> str:
    """The name of the learned merge with ``margin`` (:func:`leave_one_group_out`'s rows):
    ``"learned"`` (None: the choice alone), ``"learned@0.45"``, ``"learned@0.3/0.2"`` (towards
    the network / towards the other candidate)."""
    if margin is None:
        return "learned"
    up, down = margins(margin)
    return f"learned@{up:g}" if up == down else f"learned@{up:g}/{down:g}"


def leave_one_group_out(maps: Sequence[SceneMaps], pixels: int = 20000,
                        extra: Sequence[SceneMaps] = (), *, kinds: Sequence[str] = (
                            "drive", "scene", "error model"), margins: Sequence[Margin] = (),
                        members: int = 1, **train_options: Any) -> HeldOut:
    """The learned merge trained without each fold of :func:`folds` (and on ``extra``:
    training frames, never judged; ``pixels`` samples of each version), judged on the fold,
    with the rule beside it (:class:`HeldOut`; the calibration pixels from the drive and
    scene folds, where each version is held out once); each of ``margins`` adds the learned
    choice overruling the rule only where it is that sure (:func:`margin_key`:
    ``"learned@0.2"``, ``"learned@0.3/0.2"``); ``members``: an ensemble of that many nets
    (:func:`train_members`)."""
    rows: dict[str, dict[str, dict[str, float]]] = {}
    taken = {merge: {s: ([], []) for s in SOURCES} for merge in ("rule", "learned")}
    rng = np.random.default_rng(0)
    for kind, group, held in folds(maps):
        if kind not in kinds:
            continue
        kept = [m for m in maps if not held(m)] + list(extra)
        model = MergeModel(train_members(kept, pixels, members, **train_options))
        judged_rows = rows.setdefault(f"{kind}/{group}", {})
        for m in (m for m in maps if held(m)):
            p = model.probabilities(m.features)
            learned = choose(m.network, m.classical, m.fill, p)
            maps_of = {"rule": m.rule, "learned": learned.disparity, "network": m.network,
                       "oracle": oracle(m.network, m.classical, m.gt), "oracle3": oracle3(m),
                       **{margin_key(margin): choose(m.network, m.classical, m.fill, p,
                                                     rule=m.source, margin=margin).disparity
                          for margin in margins}}
            judged_rows[m.name] = {**{k: bad3(v, m.gt) for k, v in maps_of.items()},
                                   **{f"{k} d1": d1(v, m.gt) for k, v in maps_of.items()}}
            if kind == "error model":
                continue
            judged = np.flatnonzero(m.gt.ravel() > 0)
            pick = rng.choice(judged, min(pixels, judged.size), replace=False)
            right = rights(m).reshape(-1, len(SOURCES))[pick]
            flat_p = p.reshape(-1, p.shape[-1])[pick]
            for merge, source in (("rule", m.source), ("learned", learned.source)):
                source = source.ravel()[pick]
                for index, name in enumerate(SOURCES):
                    where = source == index
                    taken[merge][name][0].append(flat_p[where, index])
                    taken[merge][name][1].append(right[where, index])
    return HeldOut(rows, taken)


def calibration(held_out: HeldOut, least: int = 200) -> dict[str, Table]:
    """merge -> source -> the isotonic curve of its held-out (p, right) (a source taken on
    fewer than ``least`` sampled pixels keeps its raw p)."""
    out: dict[str, Table] = {}
    for merge, sources in held_out.taken.items():
        out[merge] = {}
        for name, (p, right) in sources.items():
            p, right = np.concatenate(p), np.concatenate(right)
            if p.size >= least:
                out[merge][name] = isotonic(p, right)
    return out
