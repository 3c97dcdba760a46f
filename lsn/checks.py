"""Input checks: one clear error per mistake, naming the argument.

The messages read the same everywhere: ``left: expected shape (B, 3, H, W), got (3, 32, 64)``.
There are two kinds:

- layout checks (type, shape, dtype) read no tensor values: they cost nothing on a GPU and
  trace under ``torch.compile``, so every ``forward`` and loss runs them;
- value checks (:func:`check_finite`, :func:`check_values`, :func:`check_image`) read the
  values, which on a GPU waits for the device (a host sync) and breaks a compiled graph.
  They belong at the public doors only: :func:`lsn.predict`, :func:`lsn.fuse` (through
  :mod:`lsn.pipeline.inference`), the datasets (:func:`lsn.data.sample.check_sample`) and the CLI.
"""

from __future__ import annotations

from typing import Sequence

import torch
from torch import Tensor

from lsn.errors import InputError, InputTypeError


def check_tensor(x: object, name: str) -> Tensor:
    if not isinstance(x, Tensor):
        raise InputTypeError(f"{name}: expected a torch.Tensor, got {type(x).__name__}")
    return x


def check_shape(x: Tensor, name: str, pattern: str, channels: int | None = None) -> Tensor:
    """``x`` has ``pattern``'s number of dimensions (e.g. ``"B, 1, H, W"``) and channels."""
    check_tensor(x, name)
    ndim = len(pattern.split(","))
    if x.dim() != ndim or (channels is not None and x.shape[1] != channels):
        want = pattern if channels is None else pattern.replace("C", str(channels), 1)
        raise InputError(f"{name}: expected shape ({want}), got {tuple(x.shape)}")
    return x


def check_floating(x: Tensor, name: str) -> Tensor:
    if not x.is_floating_point():
        raise InputTypeError(f"{name}: expected a floating-point tensor, got {x.dtype}")
    return x


def check_image_layout(x: object, name: str) -> Tensor:
    """An image batch ``(B, 3, H, W)``, floating point; its values are not read."""
    return check_floating(check_shape(check_tensor(x, name), name, "B, C, H, W", channels=3),
                          name)


def check_disparity_layout(x: object, name: str) -> Tensor:
    """A disparity batch ``(B, 1, H, W)`` (pixels), floating point; its values are not read."""
    return check_floating(check_shape(check_tensor(x, name), name, "B, C, H, W", channels=1),
                          name)


def check_finite(x: Tensor, name: str) -> Tensor:
    """No NaN or inf in ``x``. Reads the values: for the public doors only."""
    if not bool(torch.isfinite(x).all()):
        bad = int((~torch.isfinite(x)).sum())
        raise InputError(f"{name}: expected finite values, got {bad} non-finite (nan or inf)")
    return x


def check_values(x: Tensor, name: str, low: float, high: float | None = None,
                 hint: str = "") -> Tensor:
    """``x`` is finite and within ``[low, high]`` (``high`` None: only ``>= low``); ``hint``,
    if given, is added to the message in parentheses. Reads the values: for the public
    doors only."""
    check_finite(x, name)
    if x.numel() == 0:
        return x
    lo, hi = float(x.min()), float(x.max())
    note = f" ({hint})" if hint else ""
    if high is None and lo < low:
        raise InputError(f"{name}: expected values >= {low:g}{note}, got a minimum of {lo:.4g}")
    if high is not None and (lo < low or hi > high):
        raise InputError(f"{name}: expected values in [{low:g}, {high:g}]{note}, got "
                         f"[{lo:.4g}, {hi:.4g}]")
    return x


def check_image(x: object, name: str) -> Tensor:
    """An image batch ``(B, 3, H, W)``, floating point, finite, in [0, 1]. Reads the
    values: for the public doors only (:func:`check_image_layout` elsewhere)."""
    return check_values(check_image_layout(x, name), name, 0.0, 1.0,
                        hint="divide uint8 images by 255")


def check_same_size(tensors: Sequence[tuple[str, Tensor | None]]) -> None:
    """All given tensors share batch size, height and width."""
    present = [(n, t) for n, t in tensors if t is not None]
    if not present:
        return
    ref_name, ref = present[0]
    for n, t in present[1:]:
        if (t.shape[0], *t.shape[-2:]) != (ref.shape[0], *ref.shape[-2:]):
            raise InputError(
                f"{n}: expected batch and size (B={ref.shape[0]}, H={ref.shape[-2]}, "
                f"W={ref.shape[-1]}) like {ref_name}, got "
                f"(B={t.shape[0]}, H={t.shape[-2]}, W={t.shape[-1]})"
            )
