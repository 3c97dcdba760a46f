"""Prediction: one disparity map of a pair and its Lidar, without gradients.

The building blocks of :func:`lsn.fuse`, ``lsn infer`` and ``lsn eval``:

- :func:`predict`: the left-view disparity of a pair over the range the data needs,
  optionally under bfloat16 autocast and with the Lidar cleaned by a Verify pass first
  (the model spec's ``feedback.at_test`` by default);
- :func:`working_range`: that range (:mod:`lsn.pipeline.disparity_range`);
- :func:`right_lidar_from_left`: the right Lidar map when only the left one is known.

Inputs are checked at this door (:mod:`lsn.pipeline.inputs`); models come from
:func:`lsn.create_model`.

Example:
    >>> import numpy as np, lsn
    >>> net = lsn.create_model("lidarstereonet-lite")                  # random weights
    >>> left = right = np.zeros((40, 64, 3), np.uint8)
    >>> lsn.predict(net, left, right).shape
    torch.Size([1, 1, 40, 64])
"""

from __future__ import annotations

import warnings
from contextlib import nullcontext
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from lsn.pipeline.confidence import LIDAR_WEIGHT, Scores, blend, capture_scores, network_confidence
from lsn.pipeline.disparity_range import DisparityRange, choose_range, using_range
from lsn.errors import InputError, InputTypeError
from lsn.pipeline.inputs import as_disparity, prepare_pair
from lsn.io import to_uint8
from lsn.pipeline.resize import resize_map, upsample_disparity

__all__ = ["PredictResult", "default_device", "predict", "right_lidar_from_left", "working_range"]


def right_lidar_from_left(lidar_left: Any) -> Tensor:
    """The right view's Lidar disparity from the left one: each point moved to ``u - D``.

    A z-buffered forward warp (:func:`lsn.data.geometry.forward_warp_disparity`): where
    several points land on one pixel the nearest (largest disparity) wins, so occluded
    points vanish. Pixels no point reaches are 0.

    Args:
        lidar_left: a tensor ``(..., H, W)`` in pixels (e.g. ``(1, 1, H, W)``), or anything
            :func:`as_disparity` accepts (then the result is ``(1, 1, H, W)``).

    Returns:
        The right map: same shape, dtype and device as a tensor input.
    """
    from lsn.data.geometry import forward_warp_disparity

    if not isinstance(lidar_left, Tensor) or not lidar_left.is_floating_point():
        lidar_left = as_disparity(lidar_left, "lidar_left")
    return forward_warp_disparity(lidar_left, "left_to_right")


def default_device() -> torch.device:
    """``cuda`` when a CUDA device is available, else ``cpu``."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def usable_device(value: Any, name: str = "device") -> torch.device:
    """``value`` (a ``torch.device`` or its name) as a device this torch can compute on, or
    an :class:`~lsn.errors.InputError` naming ``name``: an unknown name, ``meta`` (no data),
    a CUDA index beyond the devices present, or a backend (``mps``, ``xpu``, ...) this
    machine or build lacks."""
    try:
        device = torch.device(value)
    except (RuntimeError, TypeError) as error:
        raise InputError(f"{name}: expected a torch device such as 'cpu' or 'cuda:0', got "
                         f"{value!r} ({error})") from None
    if device.type == "cpu":
        return device
    if device.type == "meta":
        raise InputError(f"{name}: expected a device that holds data ('cpu', 'cuda'), got "
                         "'meta' (shapes only)")
    if device.type == "cuda" and device.index is not None and torch.cuda.is_available() and \
            device.index >= torch.cuda.device_count():
        raise InputError(f"{name}: {str(device)!r} asked for, but this machine has "
                         f"{torch.cuda.device_count()} CUDA device(s)")
    try:
        torch.zeros(1, device=device)
    except (RuntimeError, AssertionError, AttributeError) as error:
        reason = " ".join(str(error).split())[:160]
        raise InputError(f"{name}: {str(device)!r} asked for, but this machine or torch build "
                         f"cannot use it ({reason}); 'cpu' always works") from None
    return device


# -- prediction -----------------------------------------------------------------------------
def _model_device_dtype(net: torch.nn.Module) -> tuple[torch.device, torch.dtype]:
    parameter = next(net.parameters(), None)
    if parameter is None:
        return torch.device("cpu"), torch.float32
    return parameter.device, parameter.dtype


def _clean(net: torch.nn.Module, left: Tensor, right: Tensor, lidar_left: Tensor,
           lidar_right: Tensor | None) -> tuple[Tensor, Tensor | None]:
    """The Verify pass of the feedback loop at test time (:func:`lsn.filters.loop.clean_lidar`):
    points that disagree with the network's own prediction are removed, by the model spec's
    filter (``feedback`` for a model without a spec)."""
    from lsn.build import build_filter
    from lsn.filters.loop import clean_lidar

    spec = getattr(net, "spec", None)
    lidar_filter = build_filter(spec.filter if spec is not None else "feedback").to(left.device)
    out = clean_lidar(net, lidar_filter, left, right, lidar_left, lidar_right)
    return out.lidar_left, out.lidar_right


@dataclass
class PredictResult:
    """What :func:`predict` returns with ``return_details=True``: maps at the input's size.

    Attributes:
        disparity: ``(1, 1, H, W)`` float32 left disparity, px of the input, on the model's
            device.
        confidence: ``(1, 1, H, W)`` float32 in [0, 1] (:mod:`lsn.pipeline.confidence`: the
            spread of the network's distribution over disparities, blended with the agreement
            of the Lidar points it was given, the cleaned ones with ``clean_lidar``),
            bilinearly resized from the working scale.
        range: the disparity range the network ran with
            (:mod:`lsn.pipeline.disparity_range`), px of the working scale.
    """

    disparity: Tensor
    confidence: Tensor
    range: DisparityRange


def cleans_at_test(net: torch.nn.Module) -> bool:
    """Whether ``net`` takes a Verify pass at test time by default (its spec's
    ``feedback.at_test``; a network without a spec: no)."""
    spec = getattr(net, "spec", None)
    return bool(spec is not None and spec.feedback.at_test)


def predict(model: torch.nn.Module, left: Any, right: Any, lidar_left: Any = None,
            lidar_right: Any = None, *, scale: float = 1.0,
            max_disparity: int | str | None = "auto", bf16: bool = False,
            clean_lidar: bool | None = None, return_details: bool = False,
            return_confidence: bool | None = None
            ) -> Tensor | PredictResult | tuple[Tensor, Tensor]:
    """The left view's dense disparity of one stereo pair, without gradients.

    :func:`predict` and :func:`lsn.fuse` are one family: the same names for the same things
    (``left, right, lidar_left, lidar_right``, ``scale``, ``max_disparity``, ``bf16``,
    ``clean_lidar``, ``return_details``). Where they differ: :func:`predict` runs the
    network it is given (``model``, its first argument) alone, and returns a ``(1, 1, H, W)``
    tensor on the model's device (a network's output, for more torch code);
    :func:`lsn.fuse` builds its network (``model=``, a keyword, the shipped lite weights
    by default), merges it with a classical matcher, and returns NumPy ``(H, W)``.

    Args:
        model: a :class:`~lsn.model.LidarStereoNet` (:func:`lsn.create_model` gives one in
            eval mode; its mode and device are used as they are).
        left, right: the rectified pair, anything :func:`lsn.pipeline.inputs.as_image` takes,
            the same size.
        lidar_left, lidar_right: Lidar disparity maps in pixels (0 = no point), anything
            :func:`lsn.pipeline.inputs.as_disparity` takes, or None. A missing right map is
            derived from the left one (:func:`right_lidar_from_left`); no Lidar at all is
            pure stereo.
        scale: run the network at ``scale`` times the input size (images resized with
            antialiasing, Lidar points moved with
            :func:`lsn.pipeline.resize.resize_sparse_disparity`), then upsample the disparity
            bilinearly to the input size and multiply it by ``1 / scale``: faster on a CPU
            (``0.5``: about 0.4x the time of lsn.fuse), coarser.
        max_disparity: the range searched, px of the input: ``"auto"`` chooses it from the
            Lidar's range, or SGBM's without a Lidar
            (:func:`lsn.pipeline.disparity_range.choose_range`: never below the network's
            own); a number is used as it is (a warning when the
            Lidar needs more); None keeps the network's own range.
        bf16: run under bfloat16 autocast (CPU or GPU); the output is float32 anyway.
        clean_lidar: first a Verify pass (the feedback loop at test time) removes the Lidar
            points that disagree with the network, then the prediction uses the rest; None:
            the model spec's ``feedback.at_test`` (False in the paper, which feeds the raw
            Lidar at test time).
        return_details: return a :class:`PredictResult` (the disparity, its per-pixel
            confidence, the range) instead of the disparity alone.
        return_confidence: the old form of ``return_details`` (a DeprecationWarning): a
            ``(disparity, confidence)`` tuple.

    Returns:
        ``(1, 1, H, W)`` float32 disparity in pixels, on the model's device (or a
        :class:`PredictResult` holding it).
    """
    if not isinstance(model, torch.nn.Module):
        what = (f"a {model.dtype} array of shape {model.shape}" if hasattr(model, "shape")
                else type(model).__name__)
        raise InputTypeError(f"model: expected the network as predict's first argument "
                             f"(lsn.create_model gives one), got {what}; to give the pair "
                             f"first, lsn.fuse(left, right, lidar) builds its own network")
    net = model
    if return_confidence is not None:
        warnings.warn("predict(return_confidence=True) is now predict(return_details=True), "
                      "which returns a PredictResult (.disparity, .confidence, .range)",
                      DeprecationWarning, stacklevel=2)
    details = bool(return_details or return_confidence)
    if clean_lidar is None:
        clean_lidar = cleans_at_test(net)
    device, dtype = _model_device_dtype(net)
    images, lidars, size = prepare_pair(left, right, lidar_left, lidar_right, scale)
    left_t, right_t = (x.to(device=device, dtype=dtype) for x in images)
    lidar_l, lidar_r = (None if x is None else x.to(device=device, dtype=dtype) for x in lidars)
    chosen = working_range(net, images, lidars, max_disparity, scale)
    catch = capture_scores(net) if details else nullcontext()
    with torch.no_grad(), torch.autocast(device_type=device.type, dtype=torch.bfloat16,
                                         enabled=bool(bf16)), \
            using_range(net, chosen.max_disparity), catch as scores:
        if lidar_l is not None and lidar_r is None:
            lidar_r = right_lidar_from_left(lidar_l)
        if clean_lidar and lidar_l is not None:
            lidar_l, lidar_r = _clean(net, left_t, right_t, lidar_l, lidar_r)
            lidar_l = lidar_l.to(dtype)
            lidar_r = None if lidar_r is None else lidar_r.to(dtype)
        out = net(left_t, right_t, lidar_l, lidar_r, both_views=False)
    disparity = out.left.detach().to(torch.float32)
    if not details:
        return upsample_disparity(disparity, size)
    result = PredictResult(upsample_disparity(disparity, size),
                           _confidence(scores, disparity, lidar_l, size), chosen)
    if return_confidence and not return_details:
        return result.disparity, result.confidence
    return result


def _confidence(scores: Scores, disparity: Tensor, lidar: Tensor | None,
                size: tuple[int, int]) -> Tensor:
    """:func:`predict`'s confidence (1, 1, H, W) at the input's ``size``, of ``disparity``
    (1, 1, h, w) at the working scale, whose scores ``scores`` holds; ``lidar`` the
    network's Lidar input there, or None."""
    height, width = disparity.shape[-2:]
    own = network_confidence(scores, height, width)
    measured = None if lidar is None else lidar[0, 0].float().cpu().numpy()
    confidence = blend(own[0, 0].cpu().numpy(), disparity[0, 0].cpu().numpy(),
                       (measured, LIDAR_WEIGHT))
    return resize_map(torch.from_numpy(confidence)[None, None], size).to(disparity.device)


def working_range(net: torch.nn.Module, images: list[Tensor], lidars: list[Tensor | None],
                  max_disparity: int | str | None, scale: float = 1.0) -> DisparityRange:
    """The range that :func:`predict` runs ``net`` with, for inputs already at the working
    scale (:func:`lsn.pipeline.inputs.prepare_pair`); ``max_disparity`` as for :func:`predict`
    (a number is px of the input, so it is multiplied by ``scale``)."""
    if max_disparity is None:
        return DisparityRange(net.max_disparity, 0.0, "model", True)
    size = tuple(images[0].shape[-2:])
    lidar = lidars[0] if lidars[0] is not None and bool((lidars[0] > 0).any()) else None
    if isinstance(max_disparity, str):
        if max_disparity != "auto":
            raise InputError(f"max_disparity: expected 'auto', a number of px or None, got "
                             f"{max_disparity!r}")
        pair = [None, None] if lidar is not None else [to_uint8(x) for x in images]
        return choose_range(net.max_disparity, size, lidar=lidar, left=pair[0], right=pair[1])
    return choose_range(net.max_disparity, size, lidar=lidar,
                        max_disparity=max_disparity * scale)
