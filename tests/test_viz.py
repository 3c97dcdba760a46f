"""lsn.viz: colour coding, Lidar points over the dimmed image, titles, colour bars, Fig. 7,
line plots and stacked bars."""

import hashlib

import cv2
import numpy as np
import pytest
import torch

from lsn.filters import feedback_filter
from lsn.io import read_image
from lsn.viz import (BAR_HEIGHT, BAR_MARGIN, DIM, GAP, KEPT_COLOUR, REMOVED_COLOUR, TITLE_HEIGHT,
                     add_disparity_bar, add_error_bar, add_title, colorize_disparity,
                     colorize_error, inspection_panel, overlay_lidar, overlay_points,
                     save_inspection)

WHITE = (255, 255, 255)


def random_picture(height, width, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8)


def grey_image(height, width, level=100):
    return np.full((height, width, 3), level, dtype=np.uint8)


# -- colour coding ------------------------------------------------------------------------------
def test_colorize_disparity():
    disparity = np.array([[0.0, 1.0, 2.0, 4.0]])
    rgb = colorize_disparity(disparity)
    assert rgb.dtype == np.uint8 and rgb.shape == (1, 4, 3)
    assert rgb[0, 0].tolist() == [0, 0, 0]  # no value: black
    assert len({tuple(c) for c in rgb[0, 1:]}) == 3  # distinct colours
    same_scale = colorize_disparity(disparity * 2, max_disparity=8.0)
    np.testing.assert_array_equal(same_scale, colorize_disparity(disparity, max_disparity=4.0))
    assert colorize_disparity(torch.from_numpy(disparity)[None]).shape == (1, 4, 3)
    batch = torch.stack([torch.zeros(1, 1, 4), torch.from_numpy(disparity)[None]])
    np.testing.assert_array_equal(colorize_disparity(batch, index=1), rgb)


def test_colorize_error_follows_the_kitti_rule():
    gt = np.array([[10.0, 10.0, 100.0, 0.0]])
    pred = np.array([[10.1, 20.0, 104.0, 5.0]])  # good, bad, 4 px but < 5 %: good, no gt
    rgb = colorize_error(pred, gt).astype(int)
    assert rgb[0, 0, 2] > rgb[0, 0, 0]  # blue: good
    assert rgb[0, 1, 0] > rgb[0, 1, 2]  # red: bad
    assert rgb[0, 2, 2] >= rgb[0, 2, 0]  # under the KITTI rule, not bad
    assert rgb[0, 3].tolist() == [0, 0, 0]
    with pytest.raises(ValueError, match="prediction: expected the shape of ground_truth"):
        colorize_error(pred[:, :2], gt)


# -- titles -------------------------------------------------------------------------------------
def test_a_title_is_a_strip_above_and_changes_only_it():
    picture = random_picture(10, 120)
    titled = add_title(picture, "left image")
    assert titled.dtype == np.uint8 and titled.shape == (TITLE_HEIGHT + 10, 120, 3)
    np.testing.assert_array_equal(titled[TITLE_HEIGHT:], picture)  # the picture untouched
    blank = add_title(picture, "")
    assert (blank[:TITLE_HEIGHT] == 255).all()  # the strip is white ...
    np.testing.assert_array_equal(blank[TITLE_HEIGHT:], picture)
    ink = (titled[:TITLE_HEIGHT] < 128).all(axis=2)
    assert ink.sum() > 20  # ... and the text is dark on it
    assert not (add_title(picture, "right image")[:TITLE_HEIGHT] == titled[:TITLE_HEIGHT]).all()
    # floats in [0, 1] and tensors in lsn's layout give the same picture
    np.testing.assert_array_equal(add_title(picture / 255.0, "left image"), titled)
    chw = torch.from_numpy(picture).permute(2, 0, 1) / 255.0
    np.testing.assert_array_equal(add_title(chw, "left image"), titled)


def test_a_long_title_stays_inside_the_strip():
    picture = random_picture(4, 40)
    titled = add_title(picture, "a title much longer than forty pixels of picture")
    np.testing.assert_array_equal(titled[TITLE_HEIGHT:], picture)
    assert (titled[:TITLE_HEIGHT, 0] == 255).all() and (titled[:TITLE_HEIGHT, -1] == 255).all()


# -- colour bars --------------------------------------------------------------------------------
def bar_rows(strip):
    """Rows of the ramp: no white pixel between the margins."""
    inner = strip[:, BAR_MARGIN:-BAR_MARGIN]
    return np.flatnonzero(~(inner == 255).all(axis=2).any(axis=1))


def test_disparity_bar_is_appended_with_the_colour_map_in_order():
    picture = random_picture(20, 200)
    out = add_disparity_bar(picture, 40.0)
    assert out.dtype == np.uint8 and out.shape == (20 + BAR_HEIGHT, 200, 3)
    np.testing.assert_array_equal(out[:20], picture)
    strip = out[20:]
    rows = bar_rows(strip)
    assert len(rows) >= 8 and np.all(np.diff(rows) == 1)
    ramp = strip[rows[len(rows) // 2], BAR_MARGIN:-BAR_MARGIN].astype(int)
    assert (strip[rows, :BAR_MARGIN] == 255).all() and (strip[rows, -BAR_MARGIN:] == 255).all()
    # each colour of the bar is the colour map's colour of a disparity, increasing to the right
    palette = colorize_disparity(np.linspace(40 / 256, 40.0, 256)[None], 40.0)[0].astype(int)
    nearest = np.abs(ramp[:, None, :] - palette[None]).sum(axis=2).argmin(axis=1)
    assert np.all(np.diff(nearest) >= 0) and nearest[0] <= 1 and nearest[-1] >= 254
    np.testing.assert_array_equal(ramp[-1], colorize_disparity(np.array([[40.0]]), 40.0)[0, 0])
    # tick marks under the bar at 0, 20 and 40 px (0, 1/2 and all of its length)
    below = strip[rows[-1] + 1]
    length = 200 - 2 * BAR_MARGIN
    want = [BAR_MARGIN + round(f * (length - 1)) for f in (0.0, 0.5, 1.0)]
    assert np.flatnonzero((below == 0).all(axis=1)).tolist() == want
    labels = strip[rows[-1] + 2:]
    assert ((labels < 128).all(axis=2)).sum() > 50  # tick labels and the unit
    # a scale ending between round values gets a tick at its end too: 0, 20, 40 and 59.9
    other = add_disparity_bar(picture, 59.9)[20:]
    marks = np.flatnonzero((other[rows[-1] + 1] == 0).all(axis=1))
    ends = [BAR_MARGIN + round(v / 59.9 * (length - 1)) for v in (0, 20, 40, 59.9)]
    assert marks.tolist() == ends


def test_a_monotonic_colour_map_gives_a_monotonic_bar():
    out = add_disparity_bar(random_picture(3, 100), 10.0, colormap="viridis")
    strip = out[3:]
    ramp = strip[bar_rows(strip)[0], BAR_MARGIN:-BAR_MARGIN].astype(float)
    luma = ramp @ np.array([0.299, 0.587, 0.114])
    assert np.all(np.diff(luma) >= -1.0) and luma[-1] - luma[0] > 150


def test_error_bar_runs_from_a_sixteenth_to_sixteen_times_the_threshold():
    picture = random_picture(6, 120)
    out = add_error_bar(picture)
    assert out.shape == (6 + BAR_HEIGHT, 120, 3)
    np.testing.assert_array_equal(out[:6], picture)
    strip = out[6:]
    ramp = strip[bar_rows(strip)[0], BAR_MARGIN:-BAR_MARGIN]
    gt = np.array([[10.0, 10.0, 10.0]])
    best, bad, worst = colorize_error(gt + np.array([[0.01, 3.0, 48.0]]), gt)[0]
    np.testing.assert_array_equal(ramp[0], best)   # error <= 3 px / 16
    np.testing.assert_array_equal(ramp[-1], worst)  # error >= 16 x 3 px
    middle = ramp[(len(ramp) - 1) // 2:len(ramp) // 2 + 1].astype(int)
    assert np.abs(middle - bad.astype(int)).max() <= 8  # the bad-pixel threshold in the middle


# -- Lidar points -------------------------------------------------------------------------------
def test_a_lidar_point_becomes_a_square_of_its_colour_over_the_dimmed_image():
    image = grey_image(9, 11)
    lidar = np.zeros((9, 11))
    lidar[4, 5] = 20.0
    colour = colorize_disparity(np.array([[20.0]]), 40.0)[0, 0]
    grey = round(100 * DIM)
    for radius in (0, 1, 2):
        picture = overlay_lidar(image, lidar, max_disparity=40.0, radius=radius)
        blob = np.zeros((9, 11), dtype=bool)
        blob[4 - radius:5 + radius, 5 - radius:6 + radius] = True
        assert (picture[blob] == colour).all()
        assert (picture[~blob] == grey).all()
    corner = np.zeros((9, 11))
    corner[0, 0] = 20.0  # clipped at the border: 2 x 2
    drawn = (overlay_lidar(image, corner, max_disparity=40.0) != grey).any(axis=2)
    assert np.argwhere(drawn).tolist() == [[0, 0], [0, 1], [1, 0], [1, 1]]


def test_the_nearer_of_two_points_is_drawn_over_the_farther():
    lidar = np.zeros((5, 9))
    lidar[2, 3], lidar[2, 5] = 10.0, 30.0
    picture = overlay_lidar(grey_image(5, 9), lidar, max_disparity=30.0)
    far, near = colorize_disparity(np.array([[10.0, 30.0]]), 30.0)[0]
    np.testing.assert_array_equal(picture[2, 2], far)
    np.testing.assert_array_equal(picture[2, 4], near)  # both squares cover it
    np.testing.assert_array_equal(picture[2, 6], near)


def test_points_are_drawn_over_a_dimmed_grey_copy_of_the_image():
    image = random_picture(6, 8)
    picture = overlay_lidar(image, np.zeros((6, 8)))
    assert (picture[..., 0] == picture[..., 1]).all() and (picture[..., 1] == picture[..., 2]).all()
    luma = image.astype(float) @ np.array([0.299, 0.587, 0.114])
    np.testing.assert_allclose(picture[..., 0], luma * DIM, atol=0.5)


def inspection_inputs():
    image = random_picture(12, 16, seed=3)
    lidar = np.zeros((12, 16))
    lidar[2, 2], lidar[5, 9], lidar[8, 12], lidar[10, 3] = 10.0, 20.0, 30.0, 5.0
    kept = np.zeros((12, 16), dtype=bool)
    kept[2, 2] = kept[8, 12] = True
    kept[0, 0] = True  # no point there: neither kept nor removed
    return image, lidar, kept


def test_kept_points_are_green_and_removed_points_red():
    image, lidar, kept = inspection_inputs()
    picture = overlay_points(image, lidar, kept)
    assert picture.dtype == np.uint8 and picture.shape == (12, 16, 3)
    for (row, col), colour in (((2, 2), KEPT_COLOUR), ((8, 12), KEPT_COLOUR),
                               ((5, 9), REMOVED_COLOUR), ((10, 3), REMOVED_COLOUR)):
        assert (picture[row - 1:row + 2, col - 1:col + 2] == colour).all()
    drawn = (picture != overlay_lidar(image, np.zeros_like(lidar))).any(axis=2)
    assert drawn.sum() == 4 * 9  # four 3 x 3 squares; nothing where kept has no point
    one_pixel = overlay_points(image, lidar, kept, radius=0)
    assert tuple(one_pixel[2, 2]) == KEPT_COLOUR and tuple(one_pixel[2, 3]) != KEPT_COLOUR
    # removed over kept where the squares overlap
    near, near_kept = np.zeros((5, 5)), np.zeros((5, 5), dtype=bool)
    near[2, 1] = near[2, 3] = 10.0
    near_kept[2, 1] = True
    both = overlay_points(grey_image(5, 5), near, near_kept)
    assert tuple(both[2, 2]) == REMOVED_COLOUR and tuple(both[2, 0]) == KEPT_COLOUR
    # the same picture from tensors in lsn's layout, batch element 1
    batch = torch.stack([torch.zeros(3, 12, 16), torch.from_numpy(image).permute(2, 0, 1) / 255])
    maps = torch.stack([torch.zeros(1, 12, 16), torch.from_numpy(lidar)[None]])
    masks = torch.stack([torch.zeros(1, 12, 16, dtype=torch.bool), torch.from_numpy(kept)[None]])
    np.testing.assert_array_equal(overlay_points(batch, maps, masks, index=1), picture)


# -- the Lidar filter's picture (Fig. 7) --------------------------------------------------------
def test_panel_is_four_titled_tiles_over_a_disparity_bar():
    image, lidar, kept = inspection_inputs()
    panel = inspection_panel(image, lidar, kept, filter_name="Verify")
    h, w = TITLE_HEIGHT + 12, 16
    assert panel.dtype == np.uint8 and panel.shape == (2 * h + GAP + BAR_HEIGHT, 2 * w + GAP, 3)
    tile = {(r, c): panel[r * (h + GAP):r * (h + GAP) + h, c * (w + GAP):c * (w + GAP) + w]
            for r in (0, 1) for c in (0, 1)}
    want = {(0, 0): add_title(overlay_points(image, lidar, kept),
                              "image: 2 kept (green), 2 removed (red)"),
            (0, 1): add_title(overlay_lidar(image, lidar, max_disparity=30.0),
                              "input Lidar (4 points)"),
            (1, 0): add_title(overlay_lidar(image, lidar * kept, max_disparity=30.0),
                              "kept by Verify (2)"),
            (1, 1): add_title(overlay_lidar(image, lidar * ~kept, max_disparity=30.0),
                              "removed by Verify (2)")}
    for key, picture in want.items():
        np.testing.assert_array_equal(tile[key], picture, err_msg=str(key))
    assert (panel[h:h + GAP, :] == 255).all() and (panel[:2 * h + GAP, w:w + GAP] == 255).all()
    np.testing.assert_array_equal(panel, add_disparity_bar(panel[:-BAR_HEIGHT], 30.0))


def test_save_inspection_round_trips(tmp_path):
    image = torch.rand(1, 3, 6, 8, generator=torch.Generator().manual_seed(1))
    raw = torch.zeros(1, 1, 6, 8)
    raw[..., ::2] = 10.0
    raw[..., 3, 6] = 35.0  # 25 px off the Verify disparity: removed
    filtered = feedback_filter(torch.full_like(raw, 20.0), raw * 2, torch.full_like(raw, 10.0),
                               raw)
    path = tmp_path / "inspection.png"
    save_inspection(path, image, raw, filtered, view="right")
    want = inspection_panel(image, raw, filtered.mask_right)
    np.testing.assert_array_equal(np.round(read_image(path) * 255).astype(np.uint8), want)
    assert [p.name for p in tmp_path.iterdir()] == ["inspection.png"]
    removed = np.argwhere(~filtered.mask_right[0, 0].numpy() & (raw[0, 0] > 0).numpy())
    assert [tuple(r) for r in removed] == [(3, 6)]
    assert tuple(want[TITLE_HEIGHT + 3, 6]) == REMOVED_COLOUR


# -- errors name the argument -------------------------------------------------------------------
def test_errors_name_the_argument():
    image, lidar, kept = (x[:5, :7] for x in inspection_inputs())
    with pytest.raises(ValueError, match=r"kept: expected the image's size \(5, 7\), got \(5, 6\)"):
        overlay_points(image, lidar, kept[:, :6])
    with pytest.raises(ValueError, match=r"lidar: expected the image's size \(5, 7\), got \(4,"):
        overlay_lidar(image, lidar[:4])
    with pytest.raises(ValueError, match=r"image: expected an array of shape \(H, W, 3\), got"):
        overlay_points(image[..., 0], lidar, kept)
    with pytest.raises(ValueError, match=r"image: expected floats in \[0, 1\], got \[2, 2\]"):
        overlay_points(np.full((5, 7, 3), 2.0), lidar, kept)
    with pytest.raises(ValueError, match=r"lidar: expected a tensor of shape \(1, H, W\)"):
        overlay_lidar(torch.rand(3, 5, 7), torch.rand(2, 5, 7))
    with pytest.raises(IndexError, match=r"index: expected a batch element of image in \[0, 1\)"):
        overlay_points(torch.rand(1, 3, 5, 7), lidar, kept, index=1)
    with pytest.raises(ValueError, match="radius: expected an integer >= 0 \\(px\\), got -1"):
        overlay_lidar(image, lidar, radius=-1)
    with pytest.raises(ValueError, match="max_disparity: expected a positive number of px, got 0"):
        add_disparity_bar(image, 0)
    with pytest.raises(ValueError, match="max_disparity: expected a positive number of px, got -2"):
        colorize_disparity(lidar, -2.0)
    with pytest.raises(ValueError, match="tau, relative: expected positive numbers, got 0, 0.05"):
        add_error_bar(image, tau=0)
    with pytest.raises(ValueError, match=r"picture: expected an RGB picture of shape \(H, W, 3\), "
                                         r"got \(5, 7\)"):
        add_title(np.zeros((5, 7)), "grey")
    filtered = feedback_filter(torch.from_numpy(lidar)[None, None].float(),
                               torch.from_numpy(lidar)[None, None].float())
    with pytest.raises(ValueError, match="kept: expected a FilterOutput with a right mask"):
        save_inspection("unused.png", image, lidar, filtered, view="right")
    with pytest.raises(ValueError, match="view: expected 'left' or 'right', got 'up'"):
        save_inspection("unused.png", image, lidar, filtered, view="up")


def _pixels_of(picture, colour):
    """(rows, cols) of the pixels of exactly ``colour``."""
    return np.nonzero((picture == np.array(colour, dtype=np.uint8)).all(axis=-1))


def test_line_plot_draws_each_series_in_its_colour_where_its_values_are():
    from lsn.viz import PLOT_COLOURS, line_plot

    picture = line_plot({"low": [0.2, 0.2, 0.2], "high": [0.8, 0.8, 0.8],
                         "rising": [0.0, 0.5, 1.0]}, ["a", "b", "c"], title="t",
                        x_title="x", y_title="y", y_max=1.0, size=(300, 480))
    assert picture.shape == (300, 480, 3) and picture.dtype == np.uint8
    assert (picture == 255).all(axis=-1).mean() > 0.7  # mostly white paper
    low, high, rising = (_pixels_of(picture, c) for c in PLOT_COLOURS[:3])
    assert len(low[0]) > 50 and len(high[0]) > 50 and len(rising[0]) > 50
    legend = picture.shape[1] * 2 // 3  # the legend sits right of the axes
    low_rows, high_rows = low[0][low[1] < legend], high[0][high[1] < legend]
    assert low_rows.min() > high_rows.max()  # higher values are drawn higher
    assert np.ptp(low_rows) <= 8 and np.ptp(high_rows) <= 8  # flat lines (discs included)
    rows, cols = rising[0][rising[1] < legend], rising[1][rising[1] < legend]
    assert rows[cols < np.median(cols)].mean() > rows[cols > np.median(cols)].mean()
    for pixels in (low, high, rising):  # each series has its legend entry
        assert (pixels[1] >= legend).any()


def test_line_plot_leaves_a_gap_at_missing_values_and_defaults_its_axis():
    from lsn.viz import PLOT_COLOURS, line_plot

    whole = line_plot({"a": [0.5, 0.5, 0.5, 0.5]}, ["1", "2", "3", "4"])
    gap = line_plot({"a": [0.5, np.nan, np.nan, 0.5]}, ["1", "2", "3", "4"])
    assert whole.shape == (420, 720, 3)
    assert len(_pixels_of(gap, PLOT_COLOURS[0])[0]) < 0.5 * len(_pixels_of(whole,
                                                                             PLOT_COLOURS[0])[0])
    empty = line_plot({"a": [np.nan, np.nan]}, ["1", "2"])  # no value: an axis from 0 to 1
    assert empty.shape == (420, 720, 3)
    clipped = line_plot({"a": [5.0, 0.1]}, ["1", "2"], y_max=1.0)  # clipped to the top
    assert len(_pixels_of(clipped, PLOT_COLOURS[0])[0]) > 0


def test_line_plot_errors_name_the_argument():
    from lsn.viz import line_plot

    with pytest.raises(ValueError, match=r"series: expected 2 values \(one per x label\) for "
                                         r"'a', got 3"):
        line_plot({"a": [1, 2, 3]}, ["1", "2"])
    with pytest.raises(ValueError, match="series: expected at least one series"):
        line_plot({}, ["1"])
    with pytest.raises(ValueError, match="x_labels: expected at least one x position"):
        line_plot({"a": []}, [])
    with pytest.raises(ValueError, match=r"size: expected \(H, W\) of at least \(160, 240\)"):
        line_plot({"a": [1]}, ["1"], size=(100, 400))
    with pytest.raises(ValueError, match="y_max: expected a positive number, got 0"):
        line_plot({"a": [1]}, ["1"], y_max=0)


# line_plot's pictures before its axes, labels and legend were shared with stacked_bars
# (sha256 of the uint8 arrays, drawn by OpenCV 5.1.0: another version may draw its text and
# anti-aliased lines differently)
LINE_PLOT_SHA256 = {
    "titled": "a6351d979422d053a480270a94b4b12470460f2f6b637492f8b1701c5620c235",
    "defaults_gap": "2efe011f94317653c289702deb4d364e596173ca4b1227286b43ac9f416a96a6",
    "many": "43fdc8bf78201fc6cf120ed323b98bfef1ad55983b29e1566d1cc474de774336",
    "empty": "4df6b05dfc428c2d8bac6ab83a9648bf815861f2776b1eee5d6f898dc6aa933e",
}


@pytest.mark.skipif(cv2.__version__ != "5.1.0", reason="the hashes are of OpenCV 5.1.0's "
                    f"drawing, this is {cv2.__version__}")
def test_line_plot_pictures_are_unchanged():
    from lsn.viz import line_plot

    pictures = {
        "titled": line_plot({"low": [0.2, 0.2, 0.2], "high": [0.8, 0.8, 0.8],
                             "rising": [0.0, 0.5, 1.0]}, ["a", "b", "c"], title="t",
                            x_title="x", y_title="y", y_max=1.0, size=(300, 480)),
        "defaults_gap": line_plot({"a": [0.5, np.nan, np.nan, 0.5]}, ["1", "2", "3", "4"]),
        "many": line_plot({f"series number {i}": [i * 0.37 + j for j in range(6)]
                           for i in range(12)}, [f"a long label {j}" for j in range(6)],
                          title="a long title " * 8, y_title="seconds", x_title="frame",
                          size=(200, 260)),
        "empty": line_plot({"a": [np.nan, np.nan]}, ["1", "2"], y_title="y"),
    }
    for name, picture in pictures.items():
        assert hashlib.sha256(picture.tobytes()).hexdigest() == LINE_PLOT_SHA256[name], name


def _bar_columns(picture, colours):
    """The centre column of each bar (left to right): runs of columns, left of the legend,
    holding any of ``colours``."""
    legend = picture.shape[1] * 2 // 3
    filled = np.zeros(picture.shape[:2], bool)
    for colour in colours:
        filled |= (picture == np.array(colour, dtype=np.uint8)).all(axis=-1)
    cols = np.flatnonzero(filled[:, :legend].any(axis=0))
    if not cols.size:
        return [], filled
    runs = np.split(cols, np.flatnonzero(np.diff(cols) > 1) + 1)
    return [int(run[len(run) // 2]) for run in runs], filled


def test_stacked_bars_are_as_tall_as_their_totals():
    from lsn.viz import PLOT_COLOURS, stacked_bars

    picture = stacked_bars({"a": {"x": 1.0, "y": 1.0}, "b": {"x": 1.0, "y": 0.0},
                            "c": {"x": 3.0, "y": 1.0}}, title="t", y_title="seconds",
                           size=(300, 480))
    assert picture.shape == (300, 480, 3) and picture.dtype == np.uint8
    centres, filled = _bar_columns(picture, PLOT_COLOURS[:2])
    assert len(centres) == 3 and centres == sorted(centres)
    heights = np.array([filled[:, c].sum() for c in centres])
    assert np.abs(heights - heights[2] * np.array([2, 1, 4]) / 4).max() <= 1
    for c in centres:  # each bar a solid column of colour standing on the black x axis
        rows = np.flatnonzero(filled[:, c])
        black = np.flatnonzero((picture[:, c] == 0).all(axis=-1))
        assert np.ptp(rows) + 1 == len(rows) and black[black > rows.max()].min() == rows.max() + 1


def test_stacked_bars_stack_the_segments_bottom_up_in_their_colours():
    from lsn.viz import PLOT_COLOURS, stacked_bars

    picture = stacked_bars({"one": {"p": 2.0, "q": 1.0, "r": 3.0},
                            "two": {"r": 1.0, "p": 1.0, "q": 0.0}})  # the first bar's order
    centres, _ = _bar_columns(picture, PLOT_COLOURS[:3])
    for centre, values in zip(centres, ((2, 1, 3), (1, 0, 1))):
        column = picture[:, centre]
        rows = [np.flatnonzero((column == np.array(c, dtype=np.uint8)).all(axis=-1))
                for c in PLOT_COLOURS[:3]]
        assert [len(r) > 0 for r in rows] == [v > 0 for v in values]  # 0 takes no pixel
        present = [r for r in rows if len(r)]
        for lower, upper in zip(present, present[1:]):
            assert lower.min() == upper.max() + 1  # touching, the first segment lowest
    legend = picture.shape[1] * 2 // 3
    tops = [_pixels_of(picture[:, legend:], c)[0].min() for c in PLOT_COLOURS[:3]]
    assert tops == sorted(tops)  # the legend names them top down, in order


def test_stacked_bars_of_zeros_draw_axes_without_bars():
    from lsn.viz import PLOT_COLOURS, stacked_bars

    picture = stacked_bars({"a": {"x": 0.0}, "b": {"x": 0}})
    assert _bar_columns(picture, PLOT_COLOURS[:1])[0] == []
    assert (picture == 0).all(axis=-1).any()  # the axes are there


def test_stacked_bars_errors_name_the_argument():
    from lsn.viz import stacked_bars

    with pytest.raises(ValueError, match="bars: expected at least one bar, got none"):
        stacked_bars({})
    with pytest.raises(ValueError, match="bars: expected at least one segment in bar 'a'"):
        stacked_bars({"a": {}})
    with pytest.raises(ValueError, match=r"bars: expected a dict of segment name -> value for "
                                         r"bar 'a', got list"):
        stacked_bars({"a": [1.0, 2.0]})
    with pytest.raises(ValueError, match=r"bars: expected the segments of the first bar "
                                         r"\['x', 'y'\] in bar 'b', got \['x', 'z'\]"):
        stacked_bars({"a": {"x": 1, "y": 2}, "b": {"x": 1, "z": 2}})
    with pytest.raises(ValueError, match="bars: expected a finite number >= 0 for segment 'y' "
                                         "of bar 'a', got -1"):
        stacked_bars({"a": {"x": 1, "y": -1}})
    with pytest.raises(ValueError, match="for segment 'x' of bar 'b', got nan"):
        stacked_bars({"a": {"x": 1}, "b": {"x": float("nan")}})
    with pytest.raises(ValueError, match=r"size: expected \(H, W\) of at least \(160, 240\), "
                                         r"got \(420, 200\)"):
        stacked_bars({"a": {"x": 1}}, size=(420, 200))
