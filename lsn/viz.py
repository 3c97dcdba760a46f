"""Pictures for people to look at: colour-coded maps, Lidar points, titles and colour bars.

Colour coding (uint8 ``(H, W, 3)``, pixel-aligned with the input):

- :func:`colorize_disparity`: disparity through a colour map (``turbo``), invalid pixels black.
- :func:`colorize_error`: disparity error under the KITTI bad-pixel rule (``seismic``).

Lidar points over a dimmed grey copy of the image (:data:`DIM`), each point spread to a
``(2 radius + 1)`` px square so that it can be seen:

- :func:`overlay_lidar`: points coloured by their disparity; nearer points over farther ones.
- :func:`overlay_points`: kept points :data:`KEPT_COLOUR`, removed ones :data:`REMOVED_COLOUR`.
- :func:`inspection_panel` / :func:`save_inspection`: the Lidar filter's picture (the paper's
  Fig. 7), 2 x 2 titled tiles separated by :data:`GAP` white pixels, over one disparity bar::

      kept (green) and removed (red) | raw Lidar D^s
      cleaned Lidar D^sc              | removed points (D^s where M is False)

  The three Lidar tiles share one disparity scale, so a point has the same colour in each.

Captions, appended around a picture (the picture's own pixels are kept):

- :func:`add_title`: a white strip of :data:`TITLE_HEIGHT` px above, with the text.
- :func:`add_disparity_bar` / :func:`add_error_bar`: a white strip of :data:`BAR_HEIGHT` px
  below, with the colour map as a bar, tick labels and the unit.

Inputs are one frame: NumPy in the file layout (``(H, W, 3)`` images, ``(H, W)`` maps) or
torch tensors in lsn's layout, ``(3, H, W)`` / ``(B, 3, H, W)`` images and ``(H, W)`` /
``(1, H, W)`` / ``(B, 1, H, W)`` maps, of which batch element ``index`` is drawn. Images are
uint8 or floats in [0, 1]; disparities are px, 0 (or non-finite) = no value.

Plots on white, with axes, round ticks, a title and a legend (drawn with OpenCV alone):

- :func:`line_plot`: one line per series over categorical x positions.
- :func:`stacked_bars`: one bar per x position, stacked from its segments.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from lsn.errors import InputError, InputIndexError
from lsn.filters.base import FilterOutput
from lsn.io import PathLike, to_uint8, write_image

KEPT_COLOUR = (0, 255, 0)
"""RGB of a kept Lidar point in :func:`overlay_points` (green)."""

REMOVED_COLOUR = (255, 0, 0)
"""RGB of a removed Lidar point in :func:`overlay_points` (red); drawn over kept ones."""

GAP = 2
"""White pixels between the tiles of :func:`inspection_panel`."""

DIM = 0.5
"""Brightness of the grey image under Lidar points (1 = the image's own luminance)."""

TITLE_HEIGHT = 22
"""Rows added above a picture by :func:`add_title`."""

BAR_HEIGHT = 50
"""Rows added below a picture by :func:`add_disparity_bar` and :func:`add_error_bar`."""

BAR_MARGIN = 8
"""Columns left white on either side of a colour bar (room for the end tick labels); a
quarter of the width under pictures narrower than 32 px."""

_PAPER, _INK = 255, (0, 0, 0)
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_TITLE_SCALE, _LABEL_SCALE = 0.5, 0.42
# rows of a colour bar's strip: the ramp, its tick marks, the tick labels' and the unit's baselines
_RAMP, _TICK_END, _TICK_BASELINE, _UNIT_BASELINE = (4, 16), 20, 33, 46
_LUMA = np.array([0.299, 0.587, 0.114])  # ITU-R BT.601 luminance of RGB


# -- inputs --------------------------------------------------------------------------------------
def _frame(x: object, name: str, channels: int, index: int) -> np.ndarray:
    """Batch element ``index`` as NumPy: ``(H, W)`` for maps, ``(H, W, 3)`` for images."""
    if isinstance(x, torch.Tensor):
        t = x.detach().cpu()
        if t.dim() == 4:
            if not 0 <= index < t.shape[0]:
                raise InputIndexError(f"index: expected a batch element of {name} in "
                                 f"[0, {t.shape[0]}), got {index}")
            t = t[index]
        if t.dim() == 2 and channels == 1:
            t = t[None]
        if t.dim() != 3 or t.shape[0] != channels:
            raise InputError(f"{name}: expected a tensor of shape ({channels}, H, W) or "
                             f"(B, {channels}, H, W), got {tuple(x.shape)}")
        array = t.permute(1, 2, 0).numpy()
        return array[..., 0] if channels == 1 else array
    array = np.asarray(x)
    if array.ndim != (2 if channels == 1 else 3) or (channels == 3 and array.shape[2] != 3):
        shape = "(H, W)" if channels == 1 else "(H, W, 3)"
        raise InputError(f"{name}: expected an array of shape {shape}, got {tuple(array.shape)}")
    return array


def _disparity(x: object, name: str, index: int) -> np.ndarray:
    """A disparity map as float64 ``(H, W)`` px, 0 where it has no (finite, positive) value."""
    d = np.asarray(_frame(x, name, 1, index), dtype=np.float64)
    return np.where(np.isfinite(d) & (d > 0), d, 0.0)


def _picture(picture: object, name: str = "picture") -> np.ndarray:
    """An RGB picture as a uint8 ``(H, W, 3)`` array (a copy)."""
    array = to_uint8(picture, name)
    if array.ndim != 3 or array.shape[2] != 3:
        raise InputError(f"{name}: expected an RGB picture of shape (H, W, 3), got "
                         f"{tuple(array.shape)}")
    return array.copy()


def _image_and_lidar(image: object, lidar: object, kept: object | None, index: int
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The uint8 image ``(H, W, 3)``, the Lidar ``(H, W)`` px (0 = no point) and, when ``kept``
    is given, the kept points ``(H, W)`` bool (True only at points), each of the image's size."""
    picture = to_uint8(_frame(image, "image", 3, index), "image")
    d = _disparity(lidar, "lidar", index)
    keep = None if kept is None else np.asarray(_frame(kept, "kept", 1, index)).astype(bool)
    for name, m in (("lidar", d), ("kept", keep)):
        if m is not None and m.shape != picture.shape[:2]:
            raise InputError(f"{name}: expected the image's size {picture.shape[:2]}, got "
                             f"{m.shape}")
    return picture, d, None if keep is None else keep & (d > 0)


# -- colour coding -------------------------------------------------------------------------------
def _colormap(values: np.ndarray, colormap: str) -> np.ndarray:
    """``values`` in [0, 1], (H, W), through a kornia colour map: uint8 (H, W, 3)."""
    from kornia.color import ColorMap, apply_colormap

    palette = ColorMap(base=colormap, num_colors=256)
    t = torch.from_numpy(np.clip(values, 0.0, 1.0).astype(np.float32))[None, None]
    rgb = apply_colormap(t, palette)[0].permute(1, 2, 0).numpy()
    return np.round(np.clip(rgb, 0.0, 1.0) * 255.0).astype(np.uint8)


def _positive(max_disparity: object) -> float:
    """``max_disparity`` as a float, checked to be a positive finite number of px."""
    if not (isinstance(max_disparity, (int, float, np.number)) and np.isfinite(max_disparity)
            and max_disparity > 0):
        raise InputError(f"max_disparity: expected a positive number of px, got "
                         f"{max_disparity!r}")
    return float(max_disparity)


def _max_disparity(d: np.ndarray, max_disparity: float | None) -> float:
    """``max_disparity``, checked, or by default the largest value of ``d`` (1 when empty)."""
    if max_disparity is None:
        return float(d.max()) if d.any() else 1.0
    return _positive(max_disparity)


def colorize_disparity(disparity: object, max_disparity: float | None = None,
                       colormap: str = "turbo", *, index: int = 0) -> np.ndarray:
    """A disparity map for people to look at: uint8 ``(H, W, 3)``, invalid pixels black.

    Args:
        disparity: px, 0 (or non-finite) = no value; ``(H, W)`` or a tensor ``(1, H, W)`` /
            ``(B, 1, H, W)``.
        max_disparity: the disparity shown with the last colour, px; by default the largest
            valid value. Use one value for several maps to compare them.
        colormap: a kornia colour map name (``turbo``, ``plasma``, ``viridis``, ``jet``...).
        index: the batch element drawn from a 4-D tensor.
    """
    d = _disparity(disparity, "disparity", index)
    rgb = _colormap(d / _max_disparity(d, max_disparity), colormap)
    rgb[d == 0] = 0
    return rgb


def colorize_error(prediction: object, ground_truth: object, *, tau: float = 3.0,
                   relative: float = 0.05, colormap: str = "seismic",
                   index: int = 0) -> np.ndarray:
    """A disparity error image: uint8 ``(H, W, 3)``, blue = good, red = bad, black = not evaluated.

    The error of each pixel is measured against the KITTI bad-pixel rule,
    ``r = |e| / max(tau, relative * gt)``, so ``r > 1`` is exactly a bad pixel (error over
    ``tau`` px and over ``relative`` of the true disparity). Colours follow ``log2 r`` from
    1/16 (first colour) to 16 (last colour), ``r = 1`` in the middle, as in KITTI's error
    images (:func:`add_error_bar` draws that scale). Pixels without ground truth or without a
    prediction are black.

    Args:
        prediction, ground_truth: px, maps of one size as for :func:`colorize_disparity`.
        tau: px; relative: a fraction of the true disparity.
    """
    pred = _disparity(prediction, "prediction", index)
    gt = _disparity(ground_truth, "ground_truth", index)
    if pred.shape != gt.shape:
        raise InputError(f"prediction: expected the shape of ground_truth {gt.shape}, got "
                         f"{pred.shape}")
    if not (tau > 0 and relative > 0):
        raise InputError(f"tau, relative: expected positive numbers, got {tau}, {relative}")
    valid = (gt > 0) & (pred > 0)
    ratio = np.abs(pred - gt) / np.maximum(tau, relative * gt)
    level = (np.log2(np.maximum(ratio, 2.0 ** -4)) + 4.0) / 8.0
    rgb = _colormap(level, colormap)
    rgb[~valid] = 0
    return rgb


# -- Lidar points --------------------------------------------------------------------------------
def _backdrop(image: np.ndarray) -> np.ndarray:
    """A uint8 ``(H, W, 3)`` image as its grey luminance times :data:`DIM`, three channels."""
    grey = np.rint(image.astype(np.float64) @ _LUMA * DIM).astype(np.uint8)
    return np.repeat(grey[..., None], 3, axis=2)


def _spread(values: np.ndarray, radius: int) -> np.ndarray:
    """``values`` (H, W) dilated by a ``(2 radius + 1)`` px square: each pixel takes the largest
    value around it, so a point becomes a square and the nearer of two points wins."""
    if not (isinstance(radius, (int, np.integer)) and radius >= 0):
        raise InputError(f"radius: expected an integer >= 0 (px), got {radius!r}")
    if radius == 0:
        return values
    kernel = np.ones((2 * radius + 1, 2 * radius + 1), dtype=np.uint8)
    return cv2.dilate(values.astype(np.float32), kernel).astype(values.dtype)


def _draw_lidar(backdrop: np.ndarray, d: np.ndarray, max_disparity: float, radius: int,
                colormap: str) -> np.ndarray:
    """A copy of ``backdrop`` with the points of ``d`` (px, 0 = none) spread and colour coded."""
    spread = _spread(d, radius)
    picture = backdrop.copy()
    drawn = spread > 0
    picture[drawn] = _colormap(spread / max_disparity, colormap)[drawn]
    return picture


def _draw_points(backdrop: np.ndarray, keep: np.ndarray, removed: np.ndarray,
                 radius: int) -> np.ndarray:
    """A copy of ``backdrop`` with the kept, then the removed points (bool masks) spread."""
    picture = backdrop.copy()
    picture[_spread(keep, radius)] = KEPT_COLOUR
    picture[_spread(removed, radius)] = REMOVED_COLOUR
    return picture


def overlay_lidar(image: object, lidar: object, *, max_disparity: float | None = None,
                  radius: int = 1, colormap: str = "turbo", index: int = 0) -> np.ndarray:
    """Lidar points coloured by disparity (as :func:`colorize_disparity`) over the dimmed image.

    Args:
        image: ``(H, W, 3)`` uint8 or floats in [0, 1], or a tensor ``(3, H, W)`` /
            ``(B, 3, H, W)`` in [0, 1].
        lidar: px, 0 = no point: ``(H, W)`` or ``(1, H, W)`` / ``(B, 1, H, W)``.
        max_disparity: px shown with the last colour; by default the largest Lidar value.
        radius: each point is drawn as a ``(2 radius + 1)`` px square (0: one pixel).
        colormap, index: as for :func:`colorize_disparity`.

    Returns:
        uint8 ``(H, W, 3)``: the image's grey times :data:`DIM` where no point is drawn.
    """
    picture, d, _ = _image_and_lidar(image, lidar, None, index)
    return _draw_lidar(_backdrop(picture), d, _max_disparity(d, max_disparity), radius,
                       colormap)


def overlay_points(image: object, lidar: object, kept: object, *, radius: int = 1,
                   index: int = 0) -> np.ndarray:
    """Kept points in :data:`KEPT_COLOUR`, removed ones in :data:`REMOVED_COLOUR` (drawn over
    kept ones where their squares overlap), over the dimmed image.

    Args:
        image, lidar, radius, index: as for :func:`overlay_lidar`; ``lidar`` is the raw
            Lidar D^s.
        kept: bool, True at kept points (the filter's mask M), the layout of ``lidar``.

    Returns:
        uint8 ``(H, W, 3)``: the image's grey times :data:`DIM` where no point is drawn.
    """
    picture, d, keep = _image_and_lidar(image, lidar, kept, index)
    return _draw_points(_backdrop(picture), keep, (d > 0) & ~keep, radius)


# -- captions ------------------------------------------------------------------------------------
def _put_text(canvas: np.ndarray, text: str, x: int, baseline: int, scale: float,
              centre: bool = False) -> None:
    """Draw ``text`` on ``canvas`` (in place), shrunk to fit its width; ``x`` is the left end,
    or the centre when ``centre``, kept inside the canvas."""
    width = canvas.shape[1]
    (w, _), _ = cv2.getTextSize(text, _FONT, scale, 1)
    if w > width - 2:
        scale *= (width - 2) / w
        (w, _), _ = cv2.getTextSize(text, _FONT, scale, 1)
    left = x - w // 2 if centre else x
    left = int(min(max(left, 1), max(width - 1 - w, 1)))
    cv2.putText(canvas, text, (left, baseline), _FONT, scale, _INK, 1, cv2.LINE_AA)


def add_title(picture: object, text: str) -> np.ndarray:
    """``picture`` under a white strip of :data:`TITLE_HEIGHT` rows holding ``text``.

    Args:
        picture: RGB, uint8 or floats in [0, 1], ``(H, W, 3)`` (or a ``(3, H, W)`` tensor).
        text: one line of ASCII; shrunk to fit the width.

    Returns:
        uint8 ``(TITLE_HEIGHT + H, W, 3)``; rows ``TITLE_HEIGHT:`` are ``picture``.
    """
    body = _picture(picture)
    strip = np.full((TITLE_HEIGHT, body.shape[1], 3), _PAPER, dtype=np.uint8)
    (_, h), _ = cv2.getTextSize(text, _FONT, _TITLE_SCALE, 1)
    _put_text(strip, text, 4, (TITLE_HEIGHT + h) // 2, _TITLE_SCALE)
    return np.concatenate([strip, body])


def _bar_span(width: int) -> tuple[int, int]:
    """(first column, length) of the colour bar under a picture ``width`` px wide."""
    margin = min(BAR_MARGIN, width // 4)
    return margin, width - 2 * margin


def _add_colour_bar(body: np.ndarray, ticks: Sequence[tuple[float, str]], unit: str,
                    colormap: str) -> np.ndarray:
    """``body`` (uint8 RGB) over a strip of :data:`BAR_HEIGHT` rows: ``colormap`` from its
    first colour (left) to its last (right), tick labels at ``(fraction of the bar, text)``,
    and the unit."""
    width = body.shape[1]
    strip = np.full((BAR_HEIGHT, width, 3), _PAPER, dtype=np.uint8)
    first, length = _bar_span(width)
    ramp = _colormap(np.linspace(0.0, 1.0, length)[None], colormap)
    strip[_RAMP[0]:_RAMP[1], first:first + length] = ramp
    for fraction, label in ticks:
        x = first + round(fraction * (length - 1))
        strip[_RAMP[1]:_TICK_END, x] = _INK
        _put_text(strip, label, x, _TICK_BASELINE, _LABEL_SCALE, centre=True)
    _put_text(strip, unit, width // 2, _UNIT_BASELINE, _LABEL_SCALE, centre=True)
    return np.concatenate([body, strip])


def _nice_ticks(top: float, most: int) -> list[tuple[float, str]]:
    """Ticks ``(fraction of the bar, label)`` of a bar from 0 to ``top``: round values
    ``0, s, 2 s, ... <= top`` with a step of 1, 2 or 5 x 10^k giving at most ``most``
    intervals, and ``top`` itself when the last of them is half a step short of it."""
    exponent = int(np.floor(np.log10(top / most)))
    step = next(m * 10.0 ** e for e in (exponent, exponent + 1) for m in (1, 2, 5)
                if top / (m * 10.0 ** e) <= most)
    values = [i * step for i in range(int(np.floor(top / step + 1e-9)) + 1)]
    ticks = [(v / top, f"{v:g}") for v in values]
    return ticks + [(1.0, f"{top:.3g}")] if top - values[-1] >= step / 2 else ticks


def add_disparity_bar(picture: object, max_disparity: float, colormap: str = "turbo"
                      ) -> np.ndarray:
    """``picture`` over the disparity colour bar of :func:`colorize_disparity`, 0 to
    ``max_disparity`` px, ticks at round values (at most one every 60 px) and at
    ``max_disparity`` unless one is near it, unit "disparity, px".

    Args:
        picture: RGB, uint8 or floats in [0, 1], ``(H, W, 3)`` (or a ``(3, H, W)`` tensor).
        max_disparity: px, the value of the bar's last colour (the one given to
            :func:`colorize_disparity` or :func:`overlay_lidar`).
        colormap: as for :func:`colorize_disparity`.

    Returns:
        uint8 ``(H + BAR_HEIGHT, W, 3)``; rows ``:H`` are ``picture``.
    """
    body, top = _picture(picture), _positive(max_disparity)
    most = max(1, min(8, _bar_span(body.shape[1])[1] // 60))
    return _add_colour_bar(body, _nice_ticks(top, most), "disparity, px", colormap)


def add_error_bar(picture: object, *, tau: float = 3.0, relative: float = 0.05,
                  colormap: str = "seismic") -> np.ndarray:
    """``picture`` over the colour bar of :func:`colorize_error` (the same ``tau``, ``relative``
    and ``colormap``): error as a multiple of the bad-pixel threshold, 1/16 to 16.

    Args:
        picture: as for :func:`add_disparity_bar`.

    Returns:
        uint8 ``(H + BAR_HEIGHT, W, 3)``; rows ``:H`` are ``picture``.
    """
    if not (tau > 0 and relative > 0):
        raise InputError(f"tau, relative: expected positive numbers, got {tau}, {relative}")
    ticks = [(0.0, "1/16"), (0.25, "1/4"), (0.5, "1"), (0.75, "4"), (1.0, "16")]
    unit = f"error / max({tau:g} px, {100 * relative:g}% of truth); over 1 = bad pixel"
    return _add_colour_bar(_picture(picture), ticks, unit, colormap)


# -- the Lidar filter's picture ------------------------------------------------------------------
def inspection_panel(image: object, lidar: object, kept: object, *,
                     max_disparity: float | None = None, radius: int = 1,
                     filter_name: str = "the filter", index: int = 0) -> np.ndarray:
    """Fig. 7's 2 x 2 titled panel over a disparity bar (see the module docstring).

    Args:
        image, lidar, kept, radius, index: as for :func:`overlay_points`.
        max_disparity: px shown with the last colour of the Lidar tiles; by default the
            largest raw Lidar disparity.
        filter_name: who kept and removed the points, for the titles (``Verify``...).

    Returns:
        uint8 ``(2 (TITLE_HEIGHT + H) + GAP + BAR_HEIGHT, 2 W + GAP, 3)``.
    """
    picture, d, keep = _image_and_lidar(image, lidar, kept, index)
    removed = (d > 0) & ~keep
    top = _max_disparity(d, max_disparity)
    backdrop = _backdrop(picture)
    counts = f"{int(keep.sum()):,} kept (green), {int(removed.sum()):,} removed (red)"
    tiles = [add_title(_draw_points(backdrop, keep, removed, radius), f"image: {counts}"),
             add_title(_draw_lidar(backdrop, d, top, radius, "turbo"),
                       f"input Lidar ({int((d > 0).sum()):,} points)")]
    tiles += [add_title(_draw_lidar(backdrop, np.where(m, d, 0.0), top, radius, "turbo"),
                        f"{what} by {filter_name} ({int(m.sum()):,})")
              for what, m in (("kept", keep), ("removed", removed))]
    height, width = tiles[0].shape[:2]
    panel = np.full((2 * height + GAP, 2 * width + GAP, 3), _PAPER, dtype=np.uint8)
    for i, tile in enumerate(tiles):
        row, col = divmod(i, 2)
        panel[row * (height + GAP):row * (height + GAP) + height,
              col * (width + GAP):col * (width + GAP) + width] = tile
    return add_disparity_bar(panel, top)


def save_inspection(path: PathLike, image: object, lidar: object,
                    kept: object | FilterOutput, *, view: str = "left",
                    max_disparity: float | None = None, radius: int = 1,
                    filter_name: str = "the filter", index: int = 0) -> None:
    """Write :func:`inspection_panel` to ``path`` (PNG or any format of the suffix), atomically.

    Args:
        path: the file to write, with :func:`lsn.io.write_image`.
        image, lidar, max_disparity, radius, filter_name, index: as for
            :func:`inspection_panel`; ``lidar`` is the raw Lidar of ``view`` (the filter's
            output no longer holds the removed points).
        kept: the mask M, or a :class:`~lsn.filters.FilterOutput` whose ``mask_<view>`` is
            used.
        view: ``left`` or ``right``, the view of ``kept`` when it is a FilterOutput.
    """
    if isinstance(kept, FilterOutput):
        if view not in ("left", "right"):
            raise InputError(f"view: expected 'left' or 'right', got {view!r}")
        mask = kept.mask_left if view == "left" else kept.mask_right
        if mask is None:
            raise InputError(f"kept: expected a FilterOutput with a {view} mask, got "
                             f"mask_{view}=None")
        kept = mask
    write_image(path, inspection_panel(image, lidar, kept, max_disparity=max_disparity,
                                       radius=radius, filter_name=filter_name, index=index))


# -- plots ---------------------------------------------------------------------------------------
PLOT_COLOURS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
                (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))
"""RGB of the series of :func:`line_plot` and of the segments of :func:`stacked_bars`, in
order (matplotlib's ``tab10``); a series past the tenth takes the colours again."""

PLOT_MARKER = 3
"""Radius, px, of the disc drawn at every value of :func:`line_plot`."""

BAR_FILL = 0.6
"""Width of a bar of :func:`stacked_bars`, as a share of the spacing of the x positions."""

_TITLE_SPACE = 20
"""Rows a title of a plot takes (the plot's, the x axis' or the y axis')."""

_GRID = (225, 225, 225)  # RGB of a plot's grid lines


@dataclass(frozen=True)
class _Axes:
    """Where a plot's axes lie on its canvas: the y axis in column ``left``, the x axis
    (value 0) in row ``bottom``, ``y_max`` at row ``top``; the legend right of ``right``; px.
    ``text_h`` is the height of a label, px."""

    left: int
    right: int
    top: int
    bottom: int
    y_max: float
    text_h: int

    def row(self, value: float) -> int:
        """The row of ``value`` on the y axis, clipped to [0, ``y_max``]."""
        return self.bottom - round(min(max(value, 0.0), self.y_max) / self.y_max
                                   * (self.bottom - self.top))


def _plot_colour(i: int) -> tuple[int, int, int]:
    """RGB of the ``i``-th series or segment (:data:`PLOT_COLOURS`, again after the tenth)."""
    return tuple(int(c) for c in PLOT_COLOURS[i % len(PLOT_COLOURS)])


def _plot_canvas(size: tuple[int, int]) -> np.ndarray:
    """A white uint8 ``(H, W, 3)`` canvas of ``size = (H, W)``, checked to be a plot's size."""
    height, width = (int(s) for s in size)
    if height < 160 or width < 240:
        raise InputError(f"size: expected (H, W) of at least (160, 240), got {tuple(size)}")
    return np.full((height, width, 3), _PAPER, dtype=np.uint8)


def _draw_axes(canvas: np.ndarray, y_max: float, names: Sequence[str], *, title: str,
               x_title: str, y_title: str) -> _Axes:
    """Draw a plot's frame on ``canvas`` (in place): the title, the y axis' title, both axes,
    and the y axis from 0 to ``y_max`` with round ticks, their labels and grid lines; room is
    left below the axes for two rows of x labels (and ``x_title``: see :func:`_draw_x_labels`)
    and right of them for a legend naming ``names`` (see :func:`_draw_legend`)."""
    height, width = canvas.shape[:2]
    (_, text_h), _ = cv2.getTextSize("0", _FONT, _LABEL_SCALE, 1)
    ticks = _nice_ticks(y_max, 5)
    tick_width = max(cv2.getTextSize(t, _FONT, _LABEL_SCALE, 1)[0][0] for _, t in ticks)
    legend_width = min(max(cv2.getTextSize(n, _FONT, _LABEL_SCALE, 1)[0][0]
                           for n in names) + 34, width // 3)
    left, right = tick_width + 12, width - legend_width - 12
    top = 12 + (_TITLE_SPACE if title else 0) + (_TITLE_SPACE if y_title else 0)
    bottom = height - 10 - 2 * text_h - (_TITLE_SPACE if x_title else 0)
    if title:
        _put_text(canvas, title, width // 2, 12 + text_h + 4, _TITLE_SCALE, centre=True)
    if y_title:
        _put_text(canvas[:, :right], y_title, 4, top - 8, _LABEL_SCALE)
    black = np.array(_INK, dtype=np.uint8)
    canvas[top:bottom + 1, left] = black
    canvas[bottom, left:right + 1] = black
    for fraction, text in ticks:
        y = bottom - round(fraction * (bottom - top))
        if fraction > 0:
            canvas[y, left + 1:right + 1] = _GRID
        canvas[y, left - 4:left] = black
        (w, _), _ = cv2.getTextSize(text, _FONT, _LABEL_SCALE, 1)
        cv2.putText(canvas, text, (left - 6 - w, y + text_h // 2), _FONT, _LABEL_SCALE, _INK,
                    1, cv2.LINE_AA)
    return _Axes(left, right, top, bottom, y_max, text_h)


def _draw_x_labels(canvas: np.ndarray, axes: _Axes, labels: Sequence[str],
                   x_title: str) -> tuple[list[int], float]:
    """Draw evenly spaced x positions under ``axes`` (in place): a tick and ``labels`` (each
    shrunk to fit its spacing), then ``x_title`` centred below them. Returns the column of
    each position and their spacing, px."""
    width = canvas.shape[1]
    text_h = axes.text_h
    step = (axes.right - axes.left) / len(labels)
    xs = [round(axes.left + step * (i + 0.5)) for i in range(len(labels))]
    for x, text in zip(xs, labels):
        canvas[axes.bottom + 1:axes.bottom + 5, x] = _INK
        cell = np.full((2 * text_h + 4, max(int(step) - 4, 8), 3), _PAPER, dtype=np.uint8)
        _put_text(cell, text, cell.shape[1] // 2, text_h + 2, _LABEL_SCALE, centre=True)
        x0 = max(x - cell.shape[1] // 2, 0)
        x1 = min(x0 + cell.shape[1], width)
        canvas[axes.bottom + 6:axes.bottom + 6 + cell.shape[0], x0:x1] = cell[:, :x1 - x0]
    if x_title:
        _put_text(canvas[:, :axes.right + 1], x_title, (axes.left + axes.right) // 2,
                  canvas.shape[0] - 8, _LABEL_SCALE, centre=True)
    return xs, step


def _draw_legend(canvas: np.ndarray, axes: _Axes, names: Sequence[str], swatch: str) -> None:
    """Draw the legend right of ``axes`` (in place): one row per name, top down, in
    :data:`PLOT_COLOURS` order, its swatch a short line (``swatch="line"``) or a filled
    square (``"box"``) before the name."""
    for i, name in enumerate(names):
        colour = _plot_colour(i)
        y = axes.top + 8 + i * (axes.text_h + 10)
        x = axes.right + 12
        if swatch == "line":
            cv2.line(canvas, (x, y), (x + 16, y), colour, 2, cv2.LINE_AA)
        else:
            canvas[y - 5:y + 6, x + 3:x + 14] = colour
        _put_text(canvas[:, x + 20:], name, 0, y + axes.text_h // 2, _LABEL_SCALE)


def line_plot(series: dict[str, Sequence[float]], x_labels: Sequence[str], *,
              title: str = "", x_title: str = "", y_title: str = "",
              y_max: float | None = None, size: tuple[int, int] = (420, 720)) -> np.ndarray:
    """A line plot for people to look at (no plotting library): one line per series over
    categorical x positions, on white, with axes, ticks, a title and a legend.

    The x positions are evenly spaced, labelled ``x_labels``; the y axis runs from 0 to
    ``y_max`` (by default the largest value, or 1 when there is none), with round ticks. A
    series ``i`` is drawn in :data:`PLOT_COLOURS` ``[i]``: segments between consecutive
    finite values and a disc of :data:`PLOT_MARKER` px at each (a non-finite value leaves a
    gap). The legend, right of the axes, names the series in order.

    Args:
        series: name -> values, one per x label (plain ASCII names).
        x_labels: the label of each x position (ASCII; shrunk to fit their spacing).
        title, x_title, y_title: the plot's title (above), the x axis' (below its labels)
            and the y axis' (above the axis); "" for none.
        y_max: the top of the y axis, > 0; values above it are clipped to it.
        size: ``(H, W)`` of the picture, at least 160 x 240.

    Returns:
        uint8 ``(H, W, 3)`` RGB.

    Example:
        >>> line_plot({"a": [0.1, 0.2, 0.4]}, ["0", "1", "2"]).shape
        (420, 720, 3)
    """
    canvas = _plot_canvas(size)
    labels = [str(x) for x in x_labels]
    if not labels:
        raise InputError("x_labels: expected at least one x position, got none")
    if not series:
        raise InputError("series: expected at least one series, got none")
    values = {}
    for name, ys in series.items():
        ys = np.asarray(ys, dtype=np.float64).reshape(-1)
        if len(ys) != len(labels):
            raise InputError(f"series: expected {len(labels)} values (one per x label) for "
                             f"{name!r}, got {len(ys)}")
        values[str(name)] = ys
    finite = np.concatenate([ys[np.isfinite(ys)] for ys in values.values()])
    if y_max is None:
        top = float(finite.max()) if finite.size and finite.max() > 0 else 1.0
    elif not (isinstance(y_max, (int, float, np.number)) and np.isfinite(y_max) and y_max > 0):
        raise InputError(f"y_max: expected a positive number, got {y_max!r}")
    else:
        top = float(y_max)
    axes = _draw_axes(canvas, top, list(values), title=title, x_title=x_title,
                      y_title=y_title)
    xs, _ = _draw_x_labels(canvas, axes, labels, x_title)
    for i, ys in enumerate(values.values()):
        colour = _plot_colour(i)
        points = [None if not np.isfinite(y) else (x, axes.row(y)) for x, y in zip(xs, ys)]
        for a, b in zip(points, points[1:]):
            if a is not None and b is not None:
                cv2.line(canvas, a, b, colour, 2, cv2.LINE_AA)
        for p in points:
            if p is not None:
                cv2.circle(canvas, p, PLOT_MARKER, colour, -1, cv2.LINE_AA)
    _draw_legend(canvas, axes, list(values), "line")
    return canvas


def stacked_bars(bars: dict[str, dict[str, float]], *, title: str = "", y_title: str = "",
                 size: tuple[int, int] = (420, 720)) -> np.ndarray:
    """A stacked bar chart for people to look at (no plotting library): one vertical bar per
    entry of ``bars``, each a stack of its segments, on white, with axes, ticks, a title and
    a legend.

    The bars stand at evenly spaced x positions, labelled with their keys, each
    :data:`BAR_FILL` of the spacing wide. A bar stacks its segments bottom up in the order of
    the first bar's, segment ``i`` filled with :data:`PLOT_COLOURS` ``[i]`` and as tall as
    its value (a segment of 0 takes no pixel), so the bar is as tall as its total. The y axis
    runs from 0 to the tallest total (1 when every value is 0), with round ticks. The
    legend, right of the axes, names the segments top down in that order.

    Args:
        bars: x label -> (segment name -> value), finite values >= 0 in the y axis' unit;
            every bar has the same segment names (plain ASCII).
        title, y_title: the plot's title (above) and the y axis' (above the axis); "" for
            none.
        size: ``(H, W)`` of the picture, at least 160 x 240.

    Returns:
        uint8 ``(H, W, 3)`` RGB.

    Example:
        >>> stacked_bars({"kitti": {"network": 2.0, "merge": 0.5},
        ...               "cones": {"network": 1.2, "merge": 0.3}}).shape
        (420, 720, 3)
    """
    canvas = _plot_canvas(size)
    if not bars:
        raise InputError("bars: expected at least one bar, got none")
    stacks = {}
    for label, segments in bars.items():
        if not isinstance(segments, Mapping):
            raise InputError(f"bars: expected a dict of segment name -> value for bar "
                             f"{label!r}, got {type(segments).__name__}")
        stacks[str(label)] = {str(name): value for name, value in segments.items()}
    names = list(next(iter(stacks.values())))
    if not names:
        raise InputError(f"bars: expected at least one segment in bar "
                         f"{next(iter(stacks))!r}, got none")
    for label, segments in stacks.items():
        if set(segments) != set(names):
            raise InputError(f"bars: expected the segments of the first bar {names} in bar "
                             f"{label!r}, got {list(segments)}")
        for name, value in segments.items():
            if not (isinstance(value, (int, float, np.number)) and np.isfinite(value)
                    and value >= 0):
                raise InputError(f"bars: expected a finite number >= 0 for segment {name!r} "
                                 f"of bar {label!r}, got {value!r}")
    totals = [sum(float(segments[n]) for n in names) for segments in stacks.values()]
    axes = _draw_axes(canvas, max(totals) if max(totals) > 0 else 1.0, names, title=title,
                      x_title="", y_title=y_title)
    xs, step = _draw_x_labels(canvas, axes, list(stacks), "")
    bar_width = max(round(step * BAR_FILL), 1)
    for x, segments in zip(xs, stacks.values()):
        x0, below = x - bar_width // 2, 0.0
        for i, name in enumerate(names):
            above = below + float(segments[name])
            canvas[axes.row(above):axes.row(below), x0:x0 + bar_width] = _plot_colour(i)
            below = above
    _draw_legend(canvas, axes, names, "box")
    return canvas
