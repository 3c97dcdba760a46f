"""``lsn.fuse``: one stereo pair and its Lidar in, a dense disparity out.

    disparity = lsn.fuse(left, right, lidar_left)
    result = lsn.fuse(left, right, lidar_left, return_details=True)   # a FuseResult

The network is the lite preset with the shipped weights, trained on synthetic scenes only
(``docs/weights.md``): 400 steps of the paper's self-supervised losses, then 1,400 steps
that add an L1 term on the scene generator's ground truth. No real image and no real
ground truth trained it. :func:`fuse` runs it over the disparity range the input needs,
merges it with a census SGM guided by the same Lidar where that is sure (see :func:`fuse`
for the steps), and returns a dense disparity at the input's size, in the input's pixels.
Optionally (``adapt_steps``) it first adapts the weights to this very pair by the paper's
self-supervised training (the feedback loop and Eq. 2's losses, no ground truth) at
``adapt_scale`` times the input size; that is off by default, since it did not pay for its time
on the validation scenes.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
import torch
from torch import Tensor
from torch.utils.data import Dataset

from lsn.build import build_filter
from lsn.classical.base import ClassicalDisparity, match
from lsn.pipeline.confidence import (CLASSICAL_WEIGHT, LIDAR_WEIGHT, blend, capture_scores,
                            network_confidence)
from lsn.pipeline.confidence_domain import is_measuring, setting, withheld
from lsn.pipeline.disparity_range import DisparityRange, round_up16, using_range
from lsn.errors import ConfidenceWithheld, InputError
from lsn.factory import create_model
from lsn.pipeline.inference import (default_device, predict, right_lidar_from_left,
                                    usable_device, working_range)
from lsn.pipeline.inputs import as_disparity, as_image, lidar_maps_from_points, prepare_pair
from lsn.pipeline.resize import resize_map, resize_nearest, upsample_disparity
from lsn.io import to_uint8
from lsn.data.segments import superpixels
from lsn.random_state import seeded
from lsn.config.registries import CLASSICAL, MERGES
from lsn.config.spec import resolve_spec
from lsn.classical.sgbm import SGBM

if TYPE_CHECKING:
    from lsn.training.trainer import Trainer

ADAPT_STEPS = 0
"""Default adaptation steps of :func:`fuse`: none. Measured on the real validation scenes
(``docs/accuracy.md``): 8 steps cost ~90 s on a KITTI frame and moved bad-3 by 0.001, and
made the demo pair worse; adaptation stays available (``adapt_steps=``)."""

ADAPT_SCALE = 0.75
"""Default working scale of :func:`fuse`'s adaptation (when it runs)."""

LR = 1e-4
"""Default learning rate of :func:`fuse`'s adaptation: fine-tuning trained weights on one
pair for a few steps, a tenth of the paper's training rate (1e-3 made the shipped weights
worse on the demo pair, see docs/weights.md)."""

MERGE = "learned"
"""The merge :func:`fuse` uses by default (:data:`lsn.MERGES`): the learned merge
(:mod:`lsn.merging.learned`), which keeps the hand-written rule's choice
(:mod:`lsn.merging.confidence_merge`, ``merge="confidence"``) but where its model is sure
(the network where the rule did not take it above a choice of 0.95, the other candidate where
the rule took the network below 0.1). Chosen on the tune split, leave-one-group-out over its
4 drives, 10 other scenes and 6 simulated Lidar error models (``docs/accuracy.md``, issue 37):
of the margins worse than the rule on none of the 20 groups, the best overall (the choice
alone, or smaller margins, gained more on the drives but lost on some indoor scenes)."""

CLASSICAL_MATCHER = "census-sgm"
"""The classical matcher :func:`fuse` merges with by default (:mod:`lsn.classical`): census +
SGM guided by the Lidar. On the validation scenes the merge with it has mean bad-3 0.0384
against 0.0408 with the left-right checked SGBM, and 0.0392 with census SGM unguided
(``docs/accuracy.md``)."""


class _Pair(Dataset):
    """A one-item dataset: the sample dict of the pair being adapted to."""

    def __init__(self, sample: dict[str, Tensor]):
        self.sample = sample

    def __len__(self) -> int:
        return 1

    def __getitem__(self, index: int) -> dict[str, Tensor]:
        return self.sample


MODEL = "lidarstereonet-lite"
"""The model :func:`fuse` runs by default, with its shipped weights."""


@dataclass
class FuseResult:
    """What :func:`fuse` returns with ``return_details=True``: every map at the input's
    size H x W, disparities in px of the input, whatever ``scale`` the pipeline ran at.

    Attributes:
        disparity: (H, W) float32 dense left disparity: the merge.
        confidence: (H, W) float32 in [0, 1], of ``disparity``: the probability that the
            pixel is within 3 px of the truth, calibrated on the tune split's held-out scenes
            (:mod:`lsn.merging.calibration`): the merge's own (``Merged.confidence``; a
            merge whose ``takes_score`` is True is asked for it with ``score=True``): the
            learned merge's (the default: where it kept the rule's choice through the rule's
            calibration, where it overruled it through its own), or for the rule that of
            the estimate it took by the shipped :class:`~lsn.merging.merge_model.MergeModel`
            through the rule's calibration
            (:func:`~lsn.merging.confidence_merge.rule_confidence`); with no
            classical matcher (``classical=None``), or a merge that gives none,
            :mod:`lsn.pipeline.confidence`'s blend of the network's spread and the kept
            Lidar points' and the classical matcher's agreement. None (with a warning)
            where the call leaves the settings in which its calibration was measured and
            held (:mod:`lsn.pipeline.confidence_domain`: another network's weights, another
            matcher or merge, another scale, ``bf16``...): ``confidence_withheld`` says why.
        network: (H, W) float32, the network's own disparity before the merge.
        network_confidence: (H, W) float32 in [0, 1], the network's own confidence c_net
            (the spread of its distribution alone, :mod:`lsn.pipeline.confidence`).
        lidar_left: (H, W) float32, the Lidar in the left view (0 = no point; projected
            from the scan with ``calibration``); None without Lidar.
        kept_left: (H, W) bool, the Lidar points the Verify test keeps (the model's
            filter, e.g. ``|D - D^s| <= max(3 px, 5 %)``) against the network's prediction
            from the raw Lidar, which is the Verify pass's left view (with ``clean_lidar``:
            against the prediction from the cleaned Lidar); None without Lidar.
        classical: the classical matcher's result (H, W) (resized by the nearest pixel
            from the working scale), or None when off.
        source: (H, W) uint8, what each pixel of the merge took
            (:data:`lsn.merging.base.NETWORK`, ``CLASSICAL`` or ``FILL``).
        range: the disparity range the network ran with (:mod:`lsn.pipeline.disparity_range`).
        records: the adaptation's per-step log records (loss terms, kept/removed counts).
        lidar_contradicted: with ``guide_lidar="checked"``, the share of the Lidar's points
            that stereo alone contradicts (more than 3 px off SGBM where it is sure,
            :func:`checked_lidar`, px of the working ``scale``): 0.02-0.13 on real KITTI
            frames with their calibration at scale 1, 0.26 with 3 deg of yaw, 0.40 with 5;
            far more says the extrinsic may be off (:func:`lsn.check_calibration`). Else None.
        confidence_withheld: why ``confidence`` is None
            (:func:`lsn.pipeline.confidence_domain.withheld`); None where it is given.
    """

    disparity: np.ndarray
    confidence: np.ndarray | None
    network: np.ndarray
    network_confidence: np.ndarray
    lidar_left: np.ndarray | None
    kept_left: np.ndarray | None
    classical: ClassicalDisparity | None
    source: np.ndarray
    range: DisparityRange
    records: list[dict[str, Any]]
    lidar_contradicted: float | None = None
    confidence_withheld: str | None = None


GUIDE_LIDARS = ("checked", "verified", "raw")
GUIDE_LIDAR = "checked"
"""The Lidar that guides :func:`fuse`'s classical matcher (its ``guide_lidar``). Chosen on the
tune split (``docs/accuracy.md``, issue 29): lsn.fuse's mean bad-3 there with the raw Lidar
0.0384 (noc 0.0196), the Verify-kept points 0.0385 (0.0196), the points the unguided census
SGM does not contradict 0.0379 (0.0187, one more census SGM run, ~0.9 s on KITTI), those
OpenCV's SGBM does not contradict 0.0379 (0.0187, ~0.25 s in grey): the last."""

CHECK_THRESHOLD = 3.0
"""``guide_lidar="checked"``: a point off the checking matcher's valid disparity by more than
this many px is dropped."""


def checked_lidar(left: np.ndarray, right: np.ndarray, max_disparity: float, lidar: np.ndarray,
                  threshold: float = CHECK_THRESHOLD) -> np.ndarray:
    """``lidar`` (H, W) px without the points stereo alone contradicts: where OpenCV's SGBM
    (:meth:`lsn.classical.sgbm.SGBM.left_disparity`: the left view with OpenCV's own
    left-right check, one run, no Lidar) is valid and more than ``threshold`` px away from
    the point. Points where it is not valid stay. ``left``, ``right``: the pair, uint8
    (H, W, 3) or (H, W); matched in grey (0.06-0.13 s on a KITTI frame on two cores; in
    colour 2.4x that, for the same figures on the tune split)."""
    grey = [cv2.cvtColor(x, cv2.COLOR_RGB2GRAY) if x.ndim == 3 else x for x in (left, right)]
    found = SGBM().left_disparity(*grey, max_disparity)  # NaN where not valid: never wrong
    wrong = (lidar > 0) & (np.abs(lidar - found) > threshold)
    return np.where(wrong, 0.0, lidar).astype(lidar.dtype)


def fuse(left: Any, right: Any, lidar_left: Any = None, lidar_right: Any = None, *,
         calibration: Any = None, model: Any = MODEL, pretrained: bool | str | None = None,
         device: str | torch.device | None = None, scale: float = 1.0,
         max_disparity: float | str | None = "auto", classical: Any = CLASSICAL_MATCHER,
         merge: Any = MERGE,
         bf16: bool = False, clean_lidar: bool | None = None, adapt_steps: int = ADAPT_STEPS,
         adapt_scale: float = ADAPT_SCALE, lr: float = LR, progress: bool = True,
         seed: int = 0, return_details: bool = False, guide_lidar: str = GUIDE_LIDAR,
         predict_scale: float | None = None) -> np.ndarray | FuseResult:
    """Dense disparity of one rectified stereo pair fused with its Lidar.

    The pipeline (each step measured on the real validation scenes, ``docs/accuracy.md``):

    1. the disparity range from the data (:func:`lsn.pipeline.disparity_range.choose_range`: the
       Lidar's robust maximum, or SGBM's without a Lidar; nothing is clipped silently);
    2. the network (the shipped lite weights) on the pair and the Lidar: the paper's Verify
       pass; without a Lidar it takes the classical disparities (step 3, run first) as its
       hints instead;
    3. the classical matcher on the pair (census + SGM, :mod:`lsn.classical.census_sgm`,
       both views left-right checked), its cost guided by the Lidar points stereo alone does
       not contradict (``guide_lidar="checked"``: a point more than 3 px off OpenCV SGBM's
       left-right checked disparity, e.g. one seen through a foreground object, does not
       steer the matcher; ``"verified"``: the points the network's Verify test keeps;
       ``"raw"``: every point);
    4. the merge (``merge``, a :data:`lsn.MERGES` entry): the confidence-aware rule
       (``"confidence"``, :func:`lsn.merging.confidence_merge.confidence_merge`) takes the
       classical disparity where it is valid and explains the images better than the
       network, the network elsewhere where it is valid; where it is not, the network when
       there is a Lidar and the network is sure of itself (:mod:`lsn.pipeline.confidence`),
       else the classical background fill. By default (``"learned"``, :data:`MERGE`) a small
       per-pixel network overrules the rule's choice where it is sure (:mod:`lsn.merging`).

    The caller's random state (Python, NumPy, torch, CUDA) is left as it was.

    :func:`fuse` and :func:`lsn.predict` are one family: the same names for the same
    things (``left, right, lidar_left, lidar_right``, ``scale``, ``max_disparity``, ``bf16``,
    ``clean_lidar``, ``return_details``). Where they differ: :func:`fuse` builds its network
    (``model=``, a keyword, the shipped lite weights by default) and merges it with a
    classical matcher; :func:`lsn.predict` runs the network it is given (its first argument)
    alone. :func:`fuse` returns NumPy ``(H, W)`` (a pipeline's end); :func:`lsn.predict` a
    ``(1, 1, H, W)`` tensor on the model's device (a network's output, for more torch code).

    Args:
        left, right: the rectified pair, numpy ``(H, W, 3)`` (uint8, or float in [0, 1])
            or tensors ``(3, H, W)`` / ``(1, 3, H, W)`` in [0, 1].
        lidar_left: the Lidar projected into the left view, ``(H, W)`` disparity in
            pixels, 0 where there is no point; or, with ``calibration``, the raw scan:
            points ``(N, 3)`` or ``(N, 4)`` in the Lidar's (Velodyne) frame, metres; None:
            pure stereo.
        lidar_right: the same in the right view; None: derived from the left map by
            z-buffered forward warping (or projected from the scan).
        calibration: with a raw scan, the rig's calibration (an :class:`lsn.data.Calibration`
            or a KITTI / lsn calibration file) that projects it into both views.
        model: a network from :func:`lsn.create_model` (used as it is, on its device:
            ``pretrained`` and ``device`` are then refused), or what :func:`lsn.create_model`
            takes: a preset, spec or spec file (the lite preset by default).
        pretrained: for a ``model`` that is not a network yet: True (the default: its
            shipped weights; an error where none exist), a weights file, or False (random
            weights).
        device: torch device for a network built here; None: cuda when available, else cpu.
        scale: working scale of the prediction and of the classical matcher (1: the input's
            size; 0.5: half its width and height, about 0.4x the time and coarser,
            ``docs/performance.md``); every map returned is at the input's size.
        max_disparity: the range searched, px of the input: ``"auto"`` (from the data), a
            number (a warning when the Lidar needs more), or None (the network's own).
        classical: the classical matcher to merge with: a :data:`lsn.CLASSICAL` name, spec
            or dict (``"census-sgm"``, guided by the Lidar; ``"sgbm"``), or None (the
            network's disparity alone).
        merge: how the two are merged: a :data:`lsn.MERGES` name, spec or dict
            (``"confidence"``, :data:`MERGE`; a plugin's), or a merge object (called as the
            registry's docstring says).
        bf16: run the network under bfloat16 autocast (:func:`lsn.predict`).
        clean_lidar: the network's prediction takes the Lidar after a Verify pass
            (:func:`lsn.predict`); None: the model spec's ``feedback.at_test``.
        adapt_steps: self-supervised optimisation steps on this input before predicting
            (0, the default: predict with the weights as they are; see :data:`ADAPT_STEPS`).
        adapt_scale: working scale of the adaptation (0.5: half the input's width and
            height).
        lr: Adam's learning rate for the adaptation.
        progress: show a progress bar while adapting.
        seed: seeds the adaptation (same inputs and seed, same result on one machine).
        return_details: return a :class:`FuseResult` (the per-pixel confidence, the
            network's own disparity, the classical one, the cleaned Lidar, the range, the
            adaptation's log) instead of the disparity alone.
        guide_lidar: the Lidar that guides the classical matcher: ``"checked"`` (the points
            SGBM's valid pixels do not contradict, :func:`checked_lidar`,
            :data:`GUIDE_LIDAR`), ``"verified"`` (those the network's Verify test keeps) or
            ``"raw"`` (all).
        predict_scale: the old name of ``scale`` (a DeprecationWarning); ``scale`` was the
            adaptation's scale before lsn 0.2, now ``adapt_scale``.

    Returns:
        ``(H, W)`` float32 disparity of the left view, in pixels of the input (or a
        :class:`FuseResult` holding it).

    Example:
        >>> import numpy as np, lsn
        >>> left = right = np.zeros((32, 64, 3), np.uint8)
        >>> lsn.fuse(left, right, progress=False).shape
        (32, 64)
    """
    if predict_scale is not None:
        warnings.warn("fuse(predict_scale=) is now fuse(scale=) (the adaptation's scale, "
                      "scale= before lsn 0.2, is adapt_scale=)", DeprecationWarning,
                      stacklevel=2)
        scale = predict_scale
    if int(adapt_steps) != adapt_steps or adapt_steps < 0:
        raise InputError(f"adapt_steps: expected a whole number >= 0, got {adapt_steps!r}")
    for name, value in (("scale", scale), ("adapt_scale", adapt_scale)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= 1:
            raise InputError(f"{name}: expected 0 < {name} <= 1, got {value!r}")
    if isinstance(model, torch.nn.Module):
        for name, value in (("pretrained", pretrained), ("device", device)):
            if value is not None:
                raise InputError(f"{name}: expected None with a network as model (it runs as "
                                 f"given, on its device: load its weights or move it before "
                                 f"the call), got {value!r}")
    if guide_lidar not in GUIDE_LIDARS:
        raise InputError(f"guide_lidar: expected one of {', '.join(GUIDE_LIDARS)}, got "
                         f"{guide_lidar!r}")
    merger = merge if callable(merge) else MERGES.build(merge)
    if calibration is not None:
        if lidar_left is None or lidar_right is not None:
            raise InputError("lidar_left, lidar_right: with a calibration, expected the raw "
                             "scan as lidar_left (N x 3 or N x 4 points) and no lidar_right")
        lidar_left, lidar_right = lidar_maps_from_points(
            lidar_left, calibration, tuple(as_image(left, "left").shape[-2:]))
    images, lidars, size = _inputs(left, right, lidar_left, lidar_right, scale)
    if isinstance(model, torch.nn.Module):
        dev = next(model.parameters()).device
    else:
        dev = default_device() if device is None else usable_device(device)
    matcher = None if classical is None else _matcher_on(classical, dev)
    with seeded(seed, dev):  # random weights (pretrained=False); the caller's state is kept
        net = model if isinstance(model, torch.nn.Module) else create_model(
            model, pretrained=True if pretrained is None else pretrained).to(dev)
        chosen = working_range(net, images, lidars, max_disparity, scale)
        pair = [to_uint8(x) for x in images]
        lidar_np = None if lidars[0] is None else lidars[0][0, 0].cpu().numpy()
        found = hints = None
        if lidars[0] is None:  # stereo only: the classical disparities are the hints
            found = None if matcher is None else match(matcher, pair[0], pair[1],
                                                       chosen.max_disparity, None)
            if found is not None:
                hints = [torch.from_numpy(found.disparity)[None, None], None]
                hints[1] = right_lidar_from_left(hints[0])
        hints = hints or lidars
        records: list[dict[str, Any]] = []
        if adapt_steps > 0:
            with using_range(net, round_up16(chosen.max_disparity * adapt_scale / scale)):
                trainer = adaptation(net, left, right, lidar_left, lidar_right,
                                     steps=adapt_steps, scale=adapt_scale, lr=lr,
                                     progress=progress, seed=seed)
            records = trainer.fit()
            net = trainer.net.eval()
        with using_range(net, chosen.max_disparity):
            with capture_scores(net) as scores:
                own = predict(net, images[0], images[1], hints[0], hints[1], bf16=bf16,
                              clean_lidar=clean_lidar, max_disparity=None)
            own_confidence = network_confidence(scores, *own.shape[-2:])[0, 0].cpu().numpy()
        guide, contradicted = lidar_np, None
        if lidar_np is not None and matcher is not None:
            if guide_lidar == "verified":
                guide = np.where(build_filter(net.spec.filter)(own.cpu(), lidars[0].cpu())
                                 .mask_left[0, 0].numpy(), lidar_np, 0.0)
            elif guide_lidar == "checked":
                guide = checked_lidar(pair[0], pair[1], chosen.max_disparity, lidar_np)
                drawn = int((lidar_np > 0).sum())
                contradicted = 1.0 - int((guide > 0).sum()) / drawn if drawn else None
            found = match(matcher, pair[0], pair[1], chosen.max_disparity, guide)
    own = own[0, 0].cpu().numpy()
    merged = merger(own, found, pair[0], pair[1], fill_holes=lidars[0] is None,
                    network_confidence=own_confidence, lidar=guide,
                    **_scoring(merger, return_details))
    disparity = _disparity_at(merged.disparity, size)
    if not return_details:
        return disparity
    network = _disparity_at(own, size)
    classical_maps = None if found is None else _classical_at(found, size)
    kept = lidar_input = lidar_kept = None
    if lidar_np is not None:
        # the Verify test on the pass that ran: the prediction from the raw Lidar is the
        # Verify pass's left view (with clean_lidar, the Update pass's), at the input's size
        lidar_full = lidars[0] if size == tuple(lidars[0].shape[-2:]) else as_disparity(
            lidar_left, "lidar_left")
        kept = build_filter(net.spec.filter)(torch.from_numpy(network)[None, None],
                                             lidar_full.cpu()).mask_left[0, 0].numpy()
        lidar_input = lidar_full[0, 0].cpu().numpy()
        lidar_kept = np.where(kept, lidar_input, 0.0)
    own_confidence = _map_at(own_confidence, size)
    sure = None if found is None else np.where(classical_maps.valid,
                                                classical_maps.disparity, 0.0)
    confidence = (_map_at(merged.confidence, size) if merged.confidence is not None else
                  blend(own_confidence, disparity, (lidar_kept, LIDAR_WEIGHT),
                        (sure, CLASSICAL_WEIGHT)))  # no matcher, or a merge that gives none
    reason = None
    if merged.confidence is None or type(merger).__module__.startswith("lsn."):  # lsn's own
        reason = withheld(setting(net, classical, merger, scale=scale, lidar=lidar_np is not None,
                                  guide_lidar=guide_lidar, bf16=bf16, clean_lidar=clean_lidar))
    if reason is not None and not is_measuring():
        warnings.warn(f"lsn.fuse: the confidence is withheld (None): {reason}",
                      ConfidenceWithheld, stacklevel=2)
        confidence = None
    return FuseResult(disparity=disparity, confidence=confidence, network=network,
                      confidence_withheld=reason,
                      network_confidence=own_confidence, lidar_left=lidar_input,
                      kept_left=kept, classical=classical_maps,
                      source=resize_nearest(merged.source, size), range=chosen,
                      records=records, lidar_contradicted=contradicted)


def _matcher_on(classical: Any, device: torch.device) -> Any:
    """The classical matcher of ``classical`` (a :data:`lsn.CLASSICAL` name, spec or dict),
    on the network's ``device`` where its spec has a ``device`` it leaves open (census-sgm:
    None), so that ``fuse(device="cpu")`` matches on the CPU with a GPU present."""
    spec = resolve_spec(CLASSICAL, classical)
    if "device" in type(spec).model_fields and spec.device is None:
        spec = spec.model_copy(update={"device": str(device)})
    return CLASSICAL.build(spec)


def _scoring(merger: Any, score: bool) -> dict[str, bool]:
    """``score=True`` for a merge that takes it (its ``takes_score`` is True, as the rule's),
    when the caller wants the merge's confidence; a merge that does not is called without it."""
    return {"score": True} if score and getattr(merger, "takes_score", False) else {}


def _disparity_at(disparity: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A dense (h, w) disparity of the working scale as float32 (H, W), px of ``size``."""
    out = upsample_disparity(torch.from_numpy(disparity)[None, None], size)
    return out[0, 0].numpy().astype(np.float32)


def _map_at(values: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A dense (h, w) map (a confidence) resized bilinearly to ``size``, float32."""
    return resize_map(torch.from_numpy(values)[None, None], size)[0, 0].numpy().astype(
        np.float32)


def _classical_at(found: ClassicalDisparity, size: tuple[int, int]) -> ClassicalDisparity:
    """The classical matcher's maps at ``size`` (nearest pixel: a valid pixel is never
    blended with an invalid one), disparities in px of ``size``."""
    if tuple(found.disparity.shape) == tuple(size):
        return found
    ratio = size[1] / found.disparity.shape[1]
    return ClassicalDisparity(resize_nearest(found.disparity, size) * np.float32(ratio),
                              resize_nearest(found.confidence, size),
                              resize_nearest(found.valid, size))


def adaptation(net: torch.nn.Module, left: Any, right: Any, lidar_left: Any = None,
               lidar_right: Any = None, *, steps: int, scale: float = ADAPT_SCALE, lr: float = LR,
               progress: bool = True, seed: int = 0) -> Trainer:
    """The :class:`~lsn.training.trainer.Trainer` that adapts ``net`` to one pair (what :func:`fuse`
    runs for ``adapt_steps`` steps): the pair at ``scale`` with its SLIC superpixels as a
    one-item dataset, the feedback loop and the model's loss, Adam at ``lr``, no ground
    truth, no checkpoint files. ``trainer.fit(n)`` trains up to step ``n``; ``trainer.net``
    is the adapted network (a copy: ``net`` itself is left as it was).

    Args: as :func:`fuse`; ``net`` a network (:func:`lsn.create_model`).
    """
    from lsn.training.trainer import Trainer, TrainOptions

    images, lidars, _ = _inputs(left, right, lidar_left, lidar_right, scale)
    sample = {"left": images[0][0], "right": images[1][0]}
    for side, image, lidar in (("left", images[0], lidars[0]), ("right", images[1], lidars[1])):
        if lidar is not None:
            sample[f"lidar_{side}"] = lidar[0]
        sample[f"segments_{side}"] = superpixels(image)[0]
    return Trainer(net.spec, _Pair(sample), options=TrainOptions(
        steps=int(steps), lr=lr, seed=seed, checkpoint_every=int(steps)),
        device=next(net.parameters()).device, init=net.state_dict(), progress=progress)


def _inputs(left: Any, right: Any, lidar_left: Any, lidar_right: Any,
            scale: float) -> tuple[list[Tensor], list[Tensor | None], tuple[int, int]]:
    """:func:`lsn.pipeline.inputs.prepare_pair` with the right Lidar derived when missing, and no
    Lidar at all for an empty scan."""
    images, lidars, size = prepare_pair(left, right, lidar_left, lidar_right, scale)
    if lidars[0] is not None and not bool((lidars[0] > 0).any()):
        lidars = [None, None]  # an empty scan: pure stereo, with a real empty mask
    if lidars[0] is not None and lidars[1] is None:
        lidars[1] = right_lidar_from_left(lidars[0])
    return images, lidars, size
