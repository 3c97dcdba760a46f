"""The concatenation cost volume (Section 4.1: "a 4D feature volume"), built without a loop.

For the left view, plane ``d`` pairs each left feature with the right feature ``d`` pixels
to its left; for the right view, each right feature with the left feature ``d`` pixels to
its right. Cells whose partner falls outside the image are zero in both halves, as in the
released code:

    left:  V[:, :C, y, x, d] = F_l(y, x) [x >= d],      V[:, C:, y, x, d] = F_r(y, x - d)
    right: V[:, :C, y, x, d] = F_r(y, x) [x + d < w],   V[:, C:, y, x, d] = F_l(y, x + d)

Layout: the volume is ``(B, 2C, h, w, D)`` (disparity last) and channels-last in memory,
i.e. stored as ``(B, h, w, D, 2C)``. On CPU this keeps every 3D convolution of the
hourglasses on oneDNN's fast path (PyTorch sends a ``(B, C, D, H, W)`` volume with
``B * C * D * H <= 20480`` to a path about 8x slower, which the 1/16-resolution layers
hit) and lets oneDNN skip its layout reorders; the 3x3x3 kernels are indifferent to the
order of the axes (:mod:`lsn.matching.layers` permutes them).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lsn.checks import check_shape
from lsn.errors import InputError
from lsn.sides import Side



def concat_volume(reference: Tensor, other: Tensor, planes: int, view: Side = "left",
                  extra: Tensor | None = None) -> Tensor:
    """The concatenation volume of two feature maps, vectorised over disparity planes.

    Args:
        reference: features of the view whose disparity is sought, (B, C, h, w).
        other: features of the other view, (B, C, h, w).
        planes: number of disparity planes D (max disparity / feature stride).
        view: ``"left"`` (``other`` is the right view) or ``"right"``.
        extra: optional channels appended after the two halves, (B, E, h, w, D)
            (a Lidar hint plane, say).

    Returns:
        (B, 2C + E, h, w, D), channels-last in memory.

    Example:
        >>> f = torch.arange(4.0).view(1, 1, 1, 4)
        >>> v = concat_volume(f, f + 10, planes=2)
        >>> v[0, :, 0, :, 1]   # plane 1: F_l(x) and F_r(x - 1), zero at x = 0
        tensor([[ 0.,  1.,  2.,  3.],
                [ 0., 10., 11., 12.]])
    """
    check_shape(reference, "reference", "B, C, h, w")
    if other.shape != reference.shape:
        raise InputError(f"other: expected shape {tuple(reference.shape)} like reference, "
                         f"got {tuple(other.shape)}")
    if view not in ("left", "right"):
        raise InputError(f"view: expected 'left' or 'right', got {view!r}")
    b, c, h, w = reference.shape
    e = 0 if extra is None else extra.shape[1]
    if extra is not None and tuple(extra.shape) != (b, e, h, w, planes):
        raise InputError(f"extra: expected shape (B={b}, E, h={h}, w={w}, D={planes}), "
                         f"got {tuple(extra.shape)}")
    x = torch.arange(w, device=reference.device)
    d = torch.arange(planes, device=reference.device)
    ref = reference.permute(0, 2, 3, 1)                        # (B, h, w, C)
    oth = other.permute(0, 2, 3, 1)
    if view == "left":
        valid = x[:, None] >= d[None, :]                       # (w, D)
        windows = F.pad(oth, (0, 0, planes - 1, 0)).unfold(2, planes, 1).flip(-1)
    else:
        valid = x[:, None] + d[None, :] < w
        windows = F.pad(oth, (0, 0, 0, planes - 1)).unfold(2, planes, 1)
    # windows: (B, h, w, C, D) with windows[..., x, :, d] = other at x -/+ d (0 outside)
    volume = reference.new_empty(b, h, w, planes, 2 * c + e)
    volume[..., :c] = ref[:, :, :, None, :] * valid[:, :, None].to(ref.dtype)
    volume[..., c:2 * c] = windows.transpose(-1, -2)
    if extra is not None:
        volume[..., 2 * c:] = extra.permute(0, 2, 3, 4, 1)
    return volume.permute(0, 4, 1, 2, 3)


class ConcatVolume(nn.Module):
    """Module form of :func:`concat_volume` with a fixed number of planes."""

    def __init__(self, planes: int):
        super().__init__()
        self.planes = planes

    def forward(self, reference: Tensor, other: Tensor, view: Side = "left",
                extra: Tensor | None = None) -> Tensor:
        return concat_volume(reference, other, self.planes, view, extra)

    def extra_repr(self) -> str:
        return f"planes={self.planes}"


def concat_volume_conv(reference: Tensor, other: Tensor, weight: Tensor, planes: int,
                       view: Side = "left", extra: Tensor | None = None,
                       bias: Tensor | None = None) -> Tensor:
    """The first 3x3x3 convolution of the concatenation volume, without building the volume.

    Equals ``conv(concat_volume(reference, other, planes, view, extra))`` for the 3D
    convolution ``conv`` of :mod:`lsn.matching.layers` (stride 1, padding 1) with this
    ``weight`` and ``bias``, but never stores the ``2C``-channel volume (552 MB for the
    paper's model at 384x1248); only the ``C_out``-channel output. The volume is linear in
    the features and each half is a function of two image coordinates only: the reference
    half is ``F_ref(y, x)`` masked by ``x >= d`` and the other half is ``F_oth(y, x - d)``
    (left view). So the convolution of the reference half at ``(y, x, d)`` is one of five
    2D convolutions of ``F_ref``, chosen by ``x - d`` (how many taps the mask cuts), and
    that of the other half is one 2D convolution of ``F_oth`` (its taps summed along the
    diagonals ``j - k``), read at column ``x - d``. Both are 2D work at 1/4 resolution plus
    one gather. Where the zero padding of the volume's borders breaks this: at the first and
    last disparity planes the taps that read past them (the planes -1 and D, which the 2D
    convolutions see as if the volume went on) are taken off again, a 2D convolution of each
    of those two virtual planes; the column where the other view leaves the image is
    recomputed by a true 3D convolution of a thin slab of the volume. The right view is the
    left one mirrored (features and kernel flipped along x).

    Args:
        reference, other: features (B, C, h, w), as for :func:`concat_volume`.
        weight: (C_out, 2C + E, 3, 3, 3) in PyTorch's ``(k_D, k_H, k_W)`` kernel layout.
        planes: D, the number of disparity planes.
        view: ``"left"`` or ``"right"``.
        extra: optional (B, E, h, w, D) channels after the two halves (a hint plane).
        bias: optional (C_out,).

    Returns:
        (B, C_out, h, w, D), channels-last in memory (the layout of :func:`concat_volume`).
    """
    check_shape(reference, "reference", "B, C, h, w")
    b, c, h, w = reference.shape
    e = 0 if extra is None else extra.shape[1]
    if other.shape != reference.shape:
        raise InputError(f"other: expected shape {tuple(reference.shape)} like reference, "
                         f"got {tuple(other.shape)}")
    if view not in ("left", "right"):
        raise InputError(f"view: expected 'left' or 'right', got {view!r}")
    if weight.shape[1:] != (2 * c + e, 3, 3, 3):
        raise InputError(f"weight: expected shape (C_out, {2 * c + e}, 3, 3, 3), "
                         f"got {tuple(weight.shape)}")
    if extra is not None and tuple(extra.shape) != (b, e, h, w, planes):
        raise InputError(f"extra: expected shape (B={b}, E, h={h}, w={w}, D={planes}), "
                         f"got {tuple(extra.shape)}")
    # kernel taps in the volume's (y, x, d) order: W[o, c, i, j, k]
    kernel = weight.permute(0, 1, 3, 4, 2)
    ref, oth, k_feat = reference, other, kernel[:, :2 * c]
    if view == "right":  # mirrored: x -> w - 1 - x turns the right view into the left one
        ref, oth, k_feat = ref.flip(-1), oth.flip(-1), k_feat.flip(3)
    out_c = weight.shape[0]
    taps = torch.arange(3, device=weight.device)
    # reference half: tap (j, k) reads F_ref(x + j - 1) where x - d >= k - j; the five maps
    # t = -2..2 hold the taps with k - j <= t (t >= 2: all of them)
    cut = (taps[None, None, :] - taps[None, :, None]                      # (t, j, k): k - j
           <= torch.arange(-2, 3, device=weight.device)[:, None, None]).to(weight.dtype)
    k_ref = torch.einsum("ocijk,tjk->tocij", k_feat[:, :c], cut).reshape(5 * out_c, c, 3, 3)
    maps = F.conv2d(ref, k_ref, padding=1).view(b, 5, out_c, h, w)
    maps = torch.cat([maps.new_zeros(b, 1, out_c, h, w), maps], 1)      # t <= -3: no tap
    maps = maps.permute(0, 3, 4, 1, 2).reshape(b, h, w * 6, out_c)
    # other half: tap (j, k) reads F_oth(x - d + j - k): one 2D kernel over (i, s = j - k)
    diagonal = (taps[None, :, None] - taps[None, None, :]                 # (s, j, k): j - k
                == torch.arange(-2, 3, device=weight.device)[:, None, None]).to(weight.dtype)
    k_oth = torch.einsum("ocijk,sjk->ocis", k_feat[:, c:], diagonal)
    shifted = F.conv2d(F.pad(oth, (5, 2)), k_oth, padding=(1, 0))        # u = x - d = -3..w-1
    shifted = shifted.permute(0, 2, 3, 1)                                  # (B, h, w + 3, C_out)
    # gather both at every (x, d) of the output (x of the mirrored frame for the right view)
    x = torch.arange(w, device=reference.device)
    if view == "right":
        x = x.flip(0)
    d = torch.arange(planes, device=reference.device)
    t = (x[:, None] - d[None, :]).clamp(-3, 2)
    out = maps.index_select(2, (x[:, None] * 6 + t + 3).flatten())
    u = (x[:, None] - d[None, :]).clamp(min=-3)                            # u < -2: zero
    out = out.add_(shifted.index_select(2, (u + 3).flatten())).view(b, h, w, planes, out_c)
    # borders: the maps above read the volume as if it went on past its first and last
    # planes (its zero padding along D is not in them): the taps that read the planes -1 and
    # D are taken off again, a 2D convolution of each of those two virtual planes
    for plane, virtual, tap in ((0, -1, 0), (planes - 1, planes, 2)):
        beyond = F.conv2d(_virtual_plane(ref, oth, virtual), k_feat[..., tap],
                          padding=(1, 0))
        out[:, :, :, plane] -= _mirrored(beyond.permute(0, 2, 3, 1), view)
    # and the column x = w - 1 (mirrored frame), where the other view leaves the image,
    # exactly: a 2D convolution of a three-column slab of the volume
    dev = x.device
    step = torch.arange(-1, 2, device=dev)
    exact = _slab_conv(_slab(ref, oth, w - 1 + step, torch.arange(-1, planes + 1, device=dev),
                             planes), k_feat)
    out[:, :, 0 if view == "right" else w - 1] = exact.permute(0, 2, 3, 1)
    out = out.permute(0, 4, 1, 2, 3)
    if extra is not None:
        out = out.add_(F.conv3d(extra, kernel[:, 2 * c:], padding=1))
    if bias is not None:
        out = out.add_(bias.view(1, -1, 1, 1, 1))
    return out


def _slab(ref: Tensor, oth: Tensor, xs: Tensor, ds: Tensor, planes: int) -> Tensor:
    """The left view's volume at columns ``xs`` and planes ``ds`` (zero outside the volume),
    (B, 2C, h, len(xs), len(ds))."""
    w = ref.shape[-1]
    col, plane = xs[:, None], ds[None, :]
    inside = (col >= 0) & (col < w) & (plane >= 0) & (plane < planes)
    mask_ref = (inside & (col >= plane)).to(ref.dtype)
    mask_oth = (inside & (col - plane >= 0)).to(ref.dtype)
    return torch.cat([ref[..., col.clamp(0, w - 1).expand_as(mask_ref)] * mask_ref,
                      oth[..., (col - plane).clamp(0, w - 1)] * mask_oth], 1)


def _virtual_plane(ref: Tensor, oth: Tensor, plane: int) -> Tensor:
    """The left view's volume at ``plane`` as the maps of :func:`concat_volume_conv` read it
    past the volume's planes (``plane`` -1 or D), over the columns -1 .. w (the 3D
    convolution's padding columns included), (B, 2C, h, w + 2): ``F_ref(x) [x >= plane]``
    (0 on the padding columns) and ``F_oth(x - plane)`` (0 outside the image; plane -1 reads
    ``F_oth(0)`` at column -1)."""
    w = ref.shape[-1]
    if plane < 0:
        return torch.cat([F.pad(ref, (1, 1)), F.pad(oth, (0, 2))], 1)
    masked = F.pad(ref[..., plane:], (1 + min(plane, w), 1))
    shifted = F.pad(oth[..., :max(w - plane, 0)], (1 + min(plane, w), 1))
    return torch.cat([masked, shifted], 1)


def _slab_conv(slab: Tensor, kernel: Tensor) -> Tensor:
    """The 3x3x3 convolution (kernel (C_out, C, 3, 3, 3) in (y, x, d) tap order) at the
    middle of a slab three columns thick ((B, C, h, 3, D + 2) -> (B, C_out, h, D)), as one
    2D convolution with the slab's three columns stacked as channels."""
    b, c, h = slab.shape[:3]
    o = kernel.shape[0]
    columns = slab.permute(0, 1, 3, 2, 4).reshape(b, 3 * c, h, slab.shape[4])
    return F.conv2d(columns, kernel.permute(0, 1, 3, 2, 4).reshape(o, 3 * c, 3, 3),
                    padding=(1, 0))


def _mirrored(plane: Tensor, view: Side) -> Tensor:
    """A (B, h, w, C) map of the mirrored frame back in the view's own x order."""
    return plane.flip(2) if view == "right" else plane
