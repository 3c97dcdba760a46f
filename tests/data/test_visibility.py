"""Occlusion-aware projection (lsn.data.visibility): see-through Lidar points are removed."""

import warnings

import numpy as np
import pytest
import torch

from lsn.data.calibration import Calibration
from lsn.data.geometry import (lidar_disparity_maps, lidar_offset, lidar_to_disparity,
                               project_lidar, project_points, splat_index)
from lsn.data.kitti_constants import HDL64_AZIMUTH_STEP
from lsn.data.visibility import hidden_points, remove_hidden_points, scan_radius
from lsn.errors import InputError, InputTypeError
from shared_data import DATA, needs_shared_data

H, W, F, B = 375, 1242, 721.5, 0.54
CX, CY = 609.5, 172.8
# The Lidar in the left camera's frame: 6 cm right, 8 cm up, 27 cm behind (KITTI's rig).
LIDAR = np.array([0.06, -0.08, -0.27])


def rig(focal=F, baseline=B, centre=(CX, CY), lidar=LIDAR):
    """A rig (KITTI-like by default) whose Lidar frame has the camera's axes, offset by
    ``lidar`` (m, in the left camera's frame)."""
    cx, cy = centre
    T = np.hstack([np.eye(3), np.asarray(lidar)[:, None]])  # camera = lidar + offset
    return Calibration(P_left=[[focal, 0, cx, 0], [0, focal, cy, 0], [0, 0, 1, 0]],
                       P_right=[[focal, 0, cx, -focal * baseline], [0, focal, cy, 0],
                                [0, 0, 1, 0]],
                       T_velo_to_cam=T)


def _box_hit(origin, rays, low, high):
    """Ray parameter t of the first hit of origin + t ray with the box [low, high], inf if none."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (low - origin) / rays, (high - origin) / rays
    near = np.nanmax(np.minimum(t1, t2), axis=1)
    far = np.nanmin(np.maximum(t1, t2), axis=1)
    return np.where((far >= near) & (far > 0), np.maximum(near, 0), np.inf)


POLE = (np.array([1.9, -2.0, 5.0]), np.array([2.1, 1.5, 5.2]))  # 20 cm wide, 5 m away
WALL_Z = 20.0


def box_scene(box, wall_z, lidar, elevation, step_deg, camera=(0.0, 0.0, 0.0)):
    """A spinning Lidar's scan (camera axes) of a box before a wall at ``wall_z`` m.

    The Lidar sits at ``lidar`` (m, left camera frame); its beams are at ``elevation``
    (degrees), each firing every ``step_deg`` degrees from -40 to 40 degrees of azimuth.
    Returns ``(points, seen_through)``: (N, 3) Lidar-frame points and (N,) bool, True for
    the wall points the camera (centre ``camera``, left camera frame) cannot see because the
    box is in the way.
    """
    elevation = np.deg2rad(np.asarray(elevation, dtype=np.float64))
    azimuth = np.deg2rad(np.arange(-40.0, 40.0, step_deg))
    el, az = np.meshgrid(elevation, azimuth, indexing="ij")
    rays = np.stack([np.cos(el) * np.sin(az), -np.sin(el), np.cos(el) * np.cos(az)], -1)
    rays = rays.reshape(-1, 3)
    origin = np.asarray(lidar, dtype=np.float64)  # camera frame
    t_wall = (wall_z - origin[2]) / rays[:, 2]
    t_box = _box_hit(origin, rays, *box)
    t = np.minimum(t_wall, t_box)
    hit = origin + t[:, None] * rays  # camera frame
    on_wall = t_box > t_wall
    # the camera's ray to a wall point crosses the box before it: hidden from the camera
    centre = np.asarray(camera, dtype=np.float64)
    sight = hit - centre
    to_cam = _box_hit(centre, sight / np.linalg.norm(sight, axis=1, keepdims=True), *box)
    seen_through = on_wall & (to_cam < np.linalg.norm(sight, axis=1))
    return hit - origin, seen_through


def pole_scene(beams=64, step_deg=HDL64_AZIMUTH_STEP, camera=(0.0, 0.0, 0.0)):
    """KITTI's Velodyne (``beams`` from 2 to -24.8 degrees, from KITTI's Lidar offset) before
    a pole and a wall: :func:`box_scene`."""
    return box_scene(POLE, WALL_Z, LIDAR, np.linspace(2.0, -24.8, beams), step_deg, camera)


def removal_scores(points, truth, calib, size, view="left", **kwargs):
    """Precision and recall of the removal on a scene (``truth``: the points seen through),
    per map pixel (one point each), and the count of seen-through pixels."""
    height, width = size
    t = torch.from_numpy(points)
    kept = project_lidar(t, calib, height, width, view, remove_hidden=False).disparity[0]
    cleaned = project_lidar(t, calib, height, width, view, **kwargs).disparity[0]
    uv, depth = project_points(t, calib.lidar_projection(view))
    rows = torch.floor(uv[:, 1] + 0.5).clamp(-1, height).long()
    cols = torch.floor(uv[:, 0] + 0.5).clamp(-1, width).long()
    winner = splat_index(1.0 / depth, rows, cols, (height, width))
    drawn = kept > 0
    assert torch.equal(drawn, winner >= 0)
    wrong = torch.zeros_like(drawn)
    wrong[drawn] = torch.from_numpy(truth)[winner[drawn]]
    removed = drawn & (cleaned == 0)
    tp = int((removed & wrong).sum())
    return tp / max(int(removed.sum()), 1), tp / max(int(wrong.sum()), 1), int(wrong.sum())


def pole_scores(view="left", step_deg=HDL64_AZIMUTH_STEP, **kwargs):
    """:func:`removal_scores` of the pole scene on the KITTI-like rig."""
    scene = pole_scene(step_deg=step_deg, camera=(0.0, 0.0, 0.0) if view == "left" else
                       (B, 0.0, 0.0))
    return removal_scores(*scene, rig(), (H, W), view, **kwargs)


# A small stereo camera (f = 380 px, B = 0.12 m, 640 x 480) under KITTI's Lidar and its mount
SMALL = dict(focal=380.0, baseline=0.12, centre=(319.5, 239.5))
SMALL_SIZE = (480, 640)
CAR = (np.array([-1.5, -0.3, 8.0]), np.array([0.3, 1.2, 8.05]))  # a car's back, 8 m away
CAR_WALL_Z = 15.0


def test_pole_scene_has_see_through_points():
    points, truth = pole_scene()
    assert 50 < truth.sum() < 0.05 * len(points)


@pytest.mark.parametrize("view", ["left", "right"])
def test_removal_finds_the_points_seen_through_the_pole(view):
    precision, recall, count = pole_scores(view)
    print(f"{view}: precision {precision:.3f}, recall {recall:.3f} of {count}")
    # the scan's own radius, 3 px (its points 2.5 px apart): left 1.000 / 1.000 of 275, right
    # 0.935 / 0.998 of 573 (2 px: left 1.000 / 0.691, right 0.935 / 0.798, the misses the
    # middle of the see-through strip); the false alarms are visible wall points beside the
    # pole's edge on its other side
    assert precision >= 0.85 and recall >= 0.6


def test_a_wider_window_finds_the_whole_strip_of_a_dense_scan():
    # points 1 px apart (0.08 degrees): the scan's radius, 1 px, finds a quarter of the strip
    # (docs/lidar-projection.md: the misses are > 1 px from any pole point); 3 px all of it
    precision, recall, _ = pole_scores("left", step_deg=0.08)
    assert 0.2 <= recall <= 0.3 and precision >= 0.85
    precision, recall, _ = pole_scores("left", step_deg=0.08, radius=3)
    assert recall == 1.0 and precision >= 0.8


@pytest.mark.parametrize("view", ["left", "right"])
def test_a_small_rig_removes_the_wall_seen_through_a_car(view):
    # issue 38: the car at 8 m and the wall at 15 m differ by 2.7 px of disparity on this rig,
    # under a fixed 3 px margin (KITTI's, where they differ by 22 px): every point seen
    # through the car was kept. In depth they differ by a ratio of 1.9 on any rig.
    calib = rig(**SMALL)
    assert calib.focal * calib.baseline * (1 / 8.0 - 1 / CAR_WALL_Z) == pytest.approx(2.66,
                                                                                      abs=0.01)
    points, truth = box_scene(CAR, CAR_WALL_Z, LIDAR, np.linspace(2.0, -24.8, 64),
                              HDL64_AZIMUTH_STEP,
                              (0.0, 0.0, 0.0) if view == "left" else (SMALL["baseline"], 0, 0))
    precision, recall, count = removal_scores(points, truth, calib, SMALL_SIZE, view)
    print(f"{view}: precision {precision:.3f}, recall {recall:.3f} of {count}")
    # left 0.646 / 1.000 of 93, right 0.983 / 1.000 of 116 (the points are 1.4 px apart: a
    # 1 px window); the false alarms are visible wall points beside the car's other edge
    assert count > 80 and recall >= 0.95 and precision >= 0.6


def test_switch_off_keeps_every_point():
    points, truth = pole_scene()
    calib = rig()
    off = lidar_to_disparity(torch.from_numpy(points), calib, H, W, remove_hidden=False)
    uv, depth = project_points(torch.from_numpy(points), calib.lidar_projection())
    rows = torch.floor(uv[:, 1] + 0.5).long()
    cols = torch.floor(uv[:, 0] + 0.5).long()
    inside = (rows >= 0) & (rows < H) & (cols >= 0) & (cols < W) & (depth > 0)
    pixels = torch.unique(rows[inside] * W + cols[inside])
    assert int((off > 0).sum()) == len(pixels)  # one point on every pixel a point lands on
    stats = project_lidar(torch.from_numpy(points), calib, H, W, remove_hidden=False)
    assert stats.hidden == 0
    on = project_lidar(torch.from_numpy(points), calib, H, W)
    assert on.hidden > 0 and on.hidden + on.drawn == stats.drawn


def plane_points(slope_u=0.0, slope_v=0.0, z0=10.0):
    """A dense grid of points on a plane 1/z = (1/z0) (1 + slope_u x + slope_v y), camera frame,
    given in the Lidar frame of rig()."""
    el = np.deg2rad(np.linspace(2.0, -24.8, 64))
    az = np.deg2rad(np.arange(-40.0, 40.0, 0.08))
    el, az = np.meshgrid(el, az, indexing="ij")
    x, y = np.tan(az).ravel(), (-np.tan(el) / np.cos(az)).ravel()  # normalised camera coords
    inverse = (1.0 / z0) * (1.0 + slope_u * x + slope_v * y)
    z = 1.0 / inverse
    cam = np.stack([x * z, y * z, z], 1)
    return cam[(z > 0.5) & (z < 200)] - LIDAR


@pytest.mark.parametrize("slopes", [(0.0, 0.0, 10.0), (0.0, 0.0, 3.0), (1.5, 0.0, 8.0),
                                    (0.0, 2.5, 6.0), (-1.2, 1.0, 5.0)])
@pytest.mark.parametrize("camera", ["kitti", "small"])
def test_no_point_is_removed_on_a_plane(slopes, camera):
    su, sv, z0 = slopes
    calib, size = (rig(), (H, W)) if camera == "kitti" else (rig(**SMALL), SMALL_SIZE)
    stats = project_lidar(plane_points(su, sv, z0), calib, *size)
    assert stats.drawn > 1000 and stats.hidden == 0


def test_numpy_in_equals_tensor_in():
    points, _ = pole_scene()
    calib = rig()
    from_numpy = lidar_to_disparity(points, calib, H, W)
    from_torch = lidar_to_disparity(torch.from_numpy(points), calib, H, W)
    assert isinstance(from_numpy, np.ndarray)
    np.testing.assert_array_equal(from_numpy, from_torch.numpy())
    left, right = lidar_disparity_maps(points.astype(np.float32), calib, H, W)
    t_left, t_right = lidar_disparity_maps(torch.from_numpy(points).float(), calib, H, W)
    np.testing.assert_array_equal(left, t_left.numpy())
    np.testing.assert_array_equal(right, t_right.numpy())
    mask, count = hidden_points(from_torch.numpy()), remove_hidden_points(from_torch)[1]
    assert isinstance(mask, np.ndarray) and count == int(mask.sum()) == 0


def test_hidden_points_on_a_small_map():
    d = np.zeros((5, 9))
    d[2, 2], d[2, 4], d[2, 7] = 10.0, 40.0, 10.0  # (2, 2) is 2 px from the near point
    np.testing.assert_array_equal(np.argwhere(hidden_points(d)), [[2, 2]])
    out, count = remove_hidden_points(torch.from_numpy(d))
    assert count == 1 and out[2, 2] == 0 and out[2, 4] == 40.0 and out[2, 7] == 10.0
    d[2, 2] = 37.5  # a depth ratio of 40 / 37.5 = 1.07 < 1.1: kept
    assert not hidden_points(d).any()
    # 1.05 alone is not enough: the 2.5 px jump opens a strip of 2.5 x 0.53 = 1.3 px from
    # KITTI's left view, under 0.8 of the 2 px window; from a Lidar a baseline away, 2.5 px
    assert not hidden_points(d, depth_ratio=1.05).any()
    assert hidden_points(d, depth_ratio=1.05, offset_ratio=1.0)[2, 2]
    with pytest.raises(ValueError, match="radius"):
        hidden_points(d, radius=-1)


def test_a_neighbour_must_open_a_strip_of_most_of_the_window():
    d = np.zeros((5, 9))
    d[2, 2], d[2, 4] = 10.0, 12.0  # 1.2 times nearer, 2 px of disparity
    # KITTI's left view (its Lidar 0.29 m away over B = 0.54 m): a 1.1 px strip, under 0.8 of
    # the 2 px window: kept; its right view (0.55 m away): 2.1 px: hidden
    assert not hidden_points(d).any()
    assert hidden_points(d, offset_ratio=0.55 / 0.54)[2, 2]
    assert not hidden_points(d, offset_ratio=0.55 / 0.54, min_strip=1.1).any()
    # a Lidar at the camera's centre hides nothing, unless the strip is not asked for
    assert not hidden_points(d, offset_ratio=0.0).any()
    assert hidden_points(d, offset_ratio=0.0, min_strip=0.0)[2, 2]
    batch = torch.from_numpy(np.stack([d, d]))  # (..., H, W): each map on its own
    assert remove_hidden_points(batch, offset_ratio=1.0)[1] == 2


def test_each_view_uses_its_own_lidar_offset():
    calib = rig()
    assert lidar_offset(calib, "left") == pytest.approx(np.linalg.norm(LIDAR))
    assert lidar_offset(calib, "right") == pytest.approx(np.linalg.norm(LIDAR - [B, 0, 0]))
    # the Lidar at the left camera's centre: it sees nothing the left camera does not, and
    # the test removes nothing there; the right camera, a baseline away, still sees through
    centred = rig(lidar=(0.0, 0.0, 0.0))
    assert lidar_offset(centred, "left") == 0.0
    elevation = np.linspace(2.0, -24.8, 64)
    points, truth = box_scene(POLE, WALL_Z, (0.0, 0.0, 0.0), elevation, HDL64_AZIMUTH_STEP)
    assert not truth.any() and project_lidar(points, centred, H, W).hidden == 0
    points, truth = box_scene(POLE, WALL_Z, (0.0, 0.0, 0.0), elevation, HDL64_AZIMUTH_STEP,
                              (B, 0.0, 0.0))
    precision, recall, count = removal_scores(points, truth, centred, (H, W), "right")
    assert count > 100 and precision >= 0.9 and recall >= 0.8  # 0.930 / 0.849 of 549


def test_the_depth_ratio_counts_the_rigs_doffs():
    # Middlebury-like: D = B f / z - doffs. 20 px beside 10 px with doffs = 20 px is a depth
    # ratio of (20 + 20) / (10 + 20) = 1.33, not 2
    doffs = 20.0
    d = np.zeros((5, 9))
    d[2, 2], d[2, 3] = 10.0, 20.0
    assert hidden_points(d, depth_ratio=1.5)[2, 2]
    assert not hidden_points(d, depth_ratio=1.5, doffs=doffs).any()
    assert hidden_points(d, depth_ratio=1.3, doffs=doffs)[2, 2]
    # the same depths on a rig without the offset: the same answer
    np.testing.assert_array_equal(hidden_points(np.where(d > 0, d + doffs, 0.0)),
                                  hidden_points(d, doffs=doffs))


def test_scan_radius_is_the_spacing_along_a_beam():
    columns = np.arange(0.0, 600.0, 2.37)  # KITTI's points along a beam, 2.4 px apart
    beams = np.arange(0.0, 60.0, 5.0)  # beams 5 px apart
    kitti = np.stack(np.meshgrid(columns, beams), -1).reshape(-1, 2)
    assert scan_radius(kitti) == 2 == scan_radius(torch.from_numpy(kitti))
    assert scan_radius(kitti * 380.0 / 721.5) == 1  # the same Lidar at f = 380 px: 1.2 px
    assert scan_radius(kitti * 2) == 5
    assert scan_radius(kitti * 0.2) == 1  # denser than the pixels: the next pixel
    assert scan_radius(np.zeros((1, 2))) == scan_radius(np.zeros((0, 2))) == 1


def test_bad_arguments_are_named():
    d = np.zeros((5, 9))
    with pytest.raises(InputError, match=r"depth_ratio: expected a finite ratio of depths >= 1"
                                         r", got 0.9"):
        hidden_points(d, depth_ratio=0.9)
    with pytest.raises(InputError, match="doffs: expected a finite offset in px, got nan"):
        remove_hidden_points(d, doffs=float("nan"))
    with pytest.raises(InputError, match=r"radius: expected a whole number of pixels >= 0"):
        hidden_points(d, radius=1.5)
    with pytest.raises(InputError, match=r"min_strip: expected a finite number of window "
                                         r"radii >= 0, got -1"):
        hidden_points(d, min_strip=-1)
    with pytest.raises(InputError, match=r"offset_ratio: expected a finite ratio >= 0 \(the "
                                         r"Lidar's distance from the camera over the baseline"
                                         r"\), got inf"):
        remove_hidden_points(d, offset_ratio=float("inf"))
    with pytest.raises(InputTypeError, match="disparity: expected floating point"):
        hidden_points(torch.zeros(5, 9, dtype=torch.int64))
    with pytest.raises(InputError, match=r"positions: expected shape \(N, 2\) \(px\), got "
                                         r"\(4, 3\)"):
        scan_radius(np.zeros((4, 3)))
    with pytest.raises(InputError, match="positions: expected finite pixel positions, got 1 "
                                         "rows with NaN or inf"):
        scan_radius(np.array([[0.0, 1.0], [np.nan, 2.0]]))
    with pytest.raises(InputTypeError, match="positions: expected a NumPy array or a "
                                             "torch.Tensor, got list"):
        scan_radius([[0.0, 1.0]])


def test_near_and_beyond_returns_are_dropped_with_a_warning():
    points, _ = pole_scene()
    calib = rig()
    ray = np.array([0.01, 0.02, 1.0])  # in the image, in the camera frame
    near = np.stack([ray * 0.2, ray * 0.3, ray * 0.45]) - LIDAR  # 3 returns nearer than 0.5 m
    with pytest.warns(UserWarning, match=r"dropped 3 nearer than min_depth=0.5 m \(depths 0.2 "
                                         r"to 0.45 m\)"):
        maps = lidar_disparity_maps(np.concatenate([points, near]), calib, H, W)
    clean = lidar_disparity_maps(points, calib, H, W)
    np.testing.assert_array_equal(maps[0], clean[0])
    np.testing.assert_array_equal(maps[1], clean[1])
    # min_depth=0: 0.2 m is 1948 px of disparity, beyond the 1242 px image: still dropped
    stats = project_lidar(near, calib, H, W, min_depth=0.0)
    assert (stats.near, stats.beyond, stats.drawn) == (0, 2, 1)
    assert stats.dropped_range == pytest.approx((0.2, 0.3))
    with pytest.warns(UserWarning, match="2 with a disparity of at least the image's width"):
        lidar_to_disparity(near, calib, H, W, min_depth=0.0)


def test_a_frame_without_near_returns_does_not_warn():
    points, _ = pole_scene()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        left, right = lidar_disparity_maps(points, rig(), H, W)
    assert [str(w.message) for w in caught] == []
    stats = project_lidar(points, rig(), H, W)
    assert stats.near == stats.beyond == 0 and stats.warning(0.5) is None
    assert (left > 0).sum() > 100 and (right > 0).sum() > 100  # the frame was projected


def test_fuse_inputs_accept_a_frame_with_a_near_return():
    from lsn.pipeline.inputs import lidar_maps_from_points, prepare_pair

    points, _ = pole_scene()
    near = (np.array([0.0, 0.0, 0.2]) - LIDAR)[None]
    with pytest.warns(UserWarning, match="dropped 1 nearer"):
        left, right = lidar_maps_from_points(np.concatenate([points, near]), rig(), (H, W))
    image = np.zeros((H, W, 3), dtype=np.uint8)
    prepare_pair(image, image, left, right)  # refused before: a disparity of 1948 px


@needs_shared_data("kitti_object")
@pytest.mark.parametrize("frame", ["000000", "000001"])
def test_real_frames_lose_a_plausible_share(frame):
    from lsn.data.kitti import KittiObject

    data = KittiObject(DATA / "kitti_object")
    index = data.names.index(frame)
    calib = data.calibration(index)
    points = data.points(index)
    for view in ("left", "right"):
        stats = project_lidar(points, calib, 375, 1242, view)
        share = stats.hidden / (stats.hidden + stats.drawn)
        print(f"{frame} {view}: {stats.hidden} of {stats.hidden + stats.drawn} ({share:.1%})")
        assert 0.01 <= share <= 0.08 and stats.near == 0 and stats.beyond == 0
        # KITTI's points are 2.4 px apart along a beam: the 2 px window of before
        assert project_lidar(points, calib, 375, 1242, view, radius=2).hidden == stats.hidden
