import math

import numpy as np
import pytest
import torch
from kornia.geometry.depth import depth_from_disparity

from lsn.data.calibration import Calibration
from lsn.data.geometry import (depth_to_disparity, disparity_to_depth, disparity_to_points,
                               forward_warp_disparity, lidar_disparity_maps, lidar_to_disparity,
                               project_points, project_to_depth, reduce_lines, scan_lines,
                               splat, splat_index, zbuffer)
from lsn.io import read_points
from shared_data import DATA, needs_shared_data

needs_data = needs_shared_data()

# KITTI object calibration of 2011-09-26 (P2, P3, R0_rect, Tr_velo_to_cam).
P2 = [[721.5377, 0, 609.5593, 44.85728], [0, 721.5377, 172.854, 0.2163791],
      [0, 0, 1, 0.002745884]]
P3 = [[721.5377, 0, 609.5593, -339.5242], [0, 721.5377, 172.854, 2.199936],
      [0, 0, 1, 0.002729905]]
R0 = [[0.9999239, 0.00983776, -0.007445048], [-0.009869795, 0.9999421, -0.004278459],
      [0.007402527, 0.004351614, 0.9999631]]
TR = [[0.007533745, -0.9999714, -0.000616602, -0.004069766],
      [0.01480249, 0.0007280733, -0.9998902, -0.07631618],
      [0.9998621, 0.00752379, 0.01480755, -0.2717806]]
KITTI = Calibration(P_left=P2, P_right=P3, R_rect=R0, T_velo_to_cam=TR)

# A small ideal rig: same intrinsics, right camera 0.5 m to the right, Lidar = camera frame.
K = np.array([[40.0, 0, 23.5], [0, 40.0, 11.5], [0, 0, 1]])
SMALL = Calibration(P_left=np.hstack([K, np.zeros((3, 1))]),
                    P_right=np.hstack([K, K @ np.array([[-0.5], [0], [0]])]))


def sparse_map(height=24, width=48, density=0.3, low=1.0, high=12.0, seed=0, integer=False):
    g = torch.Generator().manual_seed(seed)
    values = low + (high - low) * torch.rand(height, width, generator=g, dtype=torch.float64)
    if integer:
        values = values.round()
    return torch.where(torch.rand(height, width, generator=g) < density, values,
                       torch.zeros_like(values))


# -- depth <-> disparity ------------------------------------------------------------------
def test_depth_disparity_round_trip_keeps_zeros():
    depth = torch.tensor([[0.0, 1.0, 10.0], [80.0, -1.0, 2.5]], dtype=torch.float64)
    disparity = depth_to_disparity(depth, focal=721.5, baseline=0.54)
    expected = torch.where(depth > 0, 0.54 * 721.5 / depth.clamp(min=1e-9), torch.zeros(()))
    torch.testing.assert_close(disparity, expected.to(disparity.dtype))
    torch.testing.assert_close(disparity_to_depth(disparity, 721.5, 0.54),
                               torch.where(depth > 0, depth, torch.zeros(())))


def test_depth_from_disparity_matches_kornia():
    disparity = sparse_map(density=1.0)[None, None].float()
    ours = disparity_to_depth(disparity, 700.0, 0.5)
    torch.testing.assert_close(ours, depth_from_disparity(disparity, 0.5, 700.0), rtol=1e-5,
                               atol=1e-6)


def test_doffs_shifts_disparity():
    depth = torch.tensor([2.0, 4.0])
    disparity = depth_to_disparity(depth, 1000.0, 0.2, doffs=30.0)
    torch.testing.assert_close(disparity, 1000.0 * 0.2 / depth - 30.0)
    torch.testing.assert_close(disparity_to_depth(disparity, 1000.0, 0.2, doffs=30.0), depth)


def test_depth_to_disparity_rejects_bad_camera():
    with pytest.raises(ValueError, match="focal, baseline: expected positive"):
        depth_to_disparity(torch.ones(2), focal=0.0, baseline=0.5)
    with pytest.raises(TypeError, match="depth: expected a floating-point tensor"):
        depth_to_disparity(torch.ones(2, dtype=torch.long), focal=1.0, baseline=0.5)


# -- projection and z-buffer ------------------------------------------------------------------
def test_project_points_is_p_t_s():
    points = torch.tensor([[10.0, 1.0, -0.5, 0.3], [20.0, -3.0, 1.0, 0.9]])
    uv, depth = project_points(points, KITTI.lidar_projection("left"))
    rect = np.eye(4)
    rect[:3, :3] = R0
    tr = np.vstack([TR, [0, 0, 0, 1]])
    for i, (x, y, z, _) in enumerate(points.tolist()):
        h = np.array(P2) @ rect @ tr @ np.array([x, y, z, 1.0])
        assert depth[i].item() == pytest.approx(h[2])
        assert uv[i].tolist() == pytest.approx((h[:2] / h[2]).tolist())


def random_points(n=150, height=5, width=7, seed=2):
    """``n`` points on a (height, width) map and a margin of 2 px around it, with few
    distinct values so that pixels see ties."""
    g = torch.Generator().manual_seed(seed)
    rows = torch.randint(-2, height + 2, (n,), generator=g)
    cols = torch.randint(-2, width + 2, (n,), generator=g)
    values = torch.randint(1, 6, (n,), generator=g).to(torch.float64) / 2
    return values, rows, cols


@pytest.mark.parametrize("keep", ["max", "min"])
def test_splat_matches_brute_force(keep):
    values, rows, cols = random_points()
    height, width = 5, 7
    nearer = (lambda a, b: a > b) if keep == "max" else (lambda a, b: a < b)
    value = np.zeros((height, width))
    index = np.full((height, width), -1)
    for i, (d, r, c) in enumerate(zip(values.tolist(), rows.tolist(), cols.tolist())):
        if 0 <= r < height and 0 <= c < width:
            if index[r, c] < 0 or not nearer(value[r, c], d):  # ties: the last point wins
                value[r, c], index[r, c] = d, i
    out = splat(values, rows, cols, (height, width), keep=keep)
    assert out.dtype == values.dtype and out.shape == (height, width)
    np.testing.assert_array_equal(out.numpy(), value)
    np.testing.assert_array_equal(splat_index(values, rows, cols, (height, width),
                                              keep=keep).numpy(), index)
    assert (index >= 0).sum() < height * width  # some pixels empty, some hit several times
    assert len(set(zip(rows.tolist(), cols.tolist()))) < len(values)


def test_splat_keeps_negative_values_and_rejects_bad_arguments():
    rows, cols = torch.tensor([0, 0]), torch.tensor([1, 1])
    out = splat(torch.tensor([-3.0, -1.0]), rows, cols, (1, 2))
    assert out.tolist() == [[0.0, -1.0]]  # empty pixels are 0, whatever the values
    with pytest.raises(TypeError, match="rows: expected integer pixel indices"):
        splat(torch.ones(2), rows.float(), cols, (1, 2))
    with pytest.raises(ValueError, match="values, rows, cols: expected three"):
        splat(torch.ones(3), rows, cols, (1, 2))
    with pytest.raises(ValueError, match="keep: expected 'max' or 'min'"):
        splat(torch.ones(2), rows, cols, (1, 2), keep="mean")
    with pytest.raises(ValueError, match="size: expected a positive"):
        splat(torch.ones(2), rows, cols, (0, 2))


def test_zbuffer_matches_brute_force():
    g = torch.Generator().manual_seed(1)
    n, height, width = 400, 6, 9
    uv = torch.rand(n, 2, generator=g, dtype=torch.float64) * torch.tensor([width + 3.0,
                                                                           height + 3.0]) - 1.5
    depth = torch.rand(n, generator=g, dtype=torch.float64) * 12 - 2
    expected = np.zeros((height, width))
    for (u, v), d in zip(uv.tolist(), depth.tolist()):
        col, row = math.floor(u + 0.5), math.floor(v + 0.5)
        if d > 0 and 0 <= col < width and 0 <= row < height:
            if expected[row, col] == 0 or d < expected[row, col]:
                expected[row, col] = d
    np.testing.assert_array_equal(zbuffer(uv, depth, height, width).numpy(), expected)


def test_nearest_point_wins_and_behind_or_outside_is_dropped():
    # Camera frame = Lidar frame on SMALL; three points on the ray of pixel (10, 5).
    ray = torch.tensor([(10 - 23.5) / 40.0, (5 - 11.5) / 40.0, 1.0], dtype=torch.float64)
    points = torch.stack([ray * 8.0, ray * 4.0, ray * 6.0, -ray * 2.0,
                          torch.tensor([100.0, 0.0, 1.0], dtype=torch.float64)])
    depth = project_to_depth(points, SMALL.lidar_projection("left"), 24, 48)
    assert depth[5, 10].item() == pytest.approx(4.0)
    assert int((depth > 0).sum()) == 1  # behind the camera and far outside: dropped
    disparity = lidar_to_disparity(points, SMALL, 24, 48)
    assert disparity.shape == (1, 24, 48) and disparity.dtype == torch.float32
    assert disparity[0, 5, 10].item() == pytest.approx(40.0 * 0.5 / 4.0)


def test_unproject_then_project_round_trip():
    disparity = sparse_map(height=20, width=50, low=2.0, high=40.0).float()
    points = disparity_to_points(disparity, KITTI)
    assert points.shape == (int((disparity > 0).sum()), 3)
    # a random map is no scene: its points hide each other (remove_hidden, the default)
    again = lidar_to_disparity(points, KITTI, 20, 50, remove_hidden=False)[0]
    torch.testing.assert_close(again, disparity, rtol=1e-5, atol=1e-5)


def test_right_view_projection_equals_forward_warp_on_an_ideal_rig():
    left = sparse_map(integer=True, low=1.0, high=15.0, density=0.15).float()[None]
    points = disparity_to_points(left, SMALL)
    # the bare projection (a random map's points hide each other; forward warping keeps them)
    direct_left, direct_right = lidar_disparity_maps(points, SMALL, 24, 48, remove_hidden=False)
    torch.testing.assert_close(direct_left, left)
    torch.testing.assert_close(direct_right, forward_warp_disparity(left), rtol=1e-5, atol=1e-4)


def test_project_rejects_bad_points():
    with pytest.raises(ValueError, match=r"points: expected shape \(N, 3\) or \(N, 4\)"):
        project_points(torch.zeros(5, 2), KITTI.lidar_projection())
    with pytest.raises(TypeError, match="points: expected a torch.Tensor or a NumPy array"):
        project_points([[0.0, 0.0, 1.0]], KITTI.lidar_projection())  # NumPy is taken now
    with pytest.raises(ValueError, match=r"projection: expected shape \(3, 4\)"):
        project_points(torch.zeros(5, 3), torch.eye(3))


# -- forward warping ------------------------------------------------------------------------------
@pytest.mark.parametrize("direction", ["left_to_right", "right_to_left"])
def test_forward_warp_matches_brute_force(direction):
    disparity = sparse_map(height=8, width=30, density=0.4, seed=3)
    sign = -1 if direction == "left_to_right" else 1
    expected = np.zeros(disparity.shape)
    for (row, col) in torch.nonzero(disparity).tolist():
        d = disparity[row, col].item()
        target = math.floor(col + sign * d + 0.5)
        if 0 <= target < disparity.shape[1]:
            expected[row, target] = max(expected[row, target], d)
    np.testing.assert_array_equal(forward_warp_disparity(disparity, direction).numpy(), expected)


def test_forward_warp_keeps_the_nearest_point_and_batch_shape():
    left = torch.zeros(2, 1, 3, 12)
    left[0, 0, 1, 8] = 4.0  # lands on column 4
    left[0, 0, 1, 6] = 2.0  # lands on column 4 too, farther: occluded
    left[1, 0, 2, 3] = 1.0
    right = forward_warp_disparity(left)
    assert right.shape == left.shape
    assert right[0, 0, 1, 4].item() == 4.0 and int((right[0] > 0).sum()) == 1
    assert right[1, 0, 2, 2].item() == 1.0
    with pytest.raises(ValueError, match="direction: expected"):
        forward_warp_disparity(left, "up")


# -- scan lines ---------------------------------------------------------------------------------
def hdl64_elevations():
    """HDL-64E-like beam angles, top to bottom (degrees)."""
    upper = 2.0 - np.arange(32) / 3.0
    lower = -8.83 - 0.5 * np.arange(32)
    return np.concatenate([upper, lower])


def synthetic_scan(noise_deg=0.25, seed=0, per_beam=360):
    """A 64-beam scan in firing order (one revolution per beam, cut facing forward), beams
    fired in a shuffled order, with elevation noise that blurs neighbouring beams."""
    rng = np.random.default_rng(seed)
    elevations = hdl64_elevations()
    fired = rng.permutation(64)
    azimuth = np.deg2rad(np.arange(per_beam) * 360.0 / per_beam + 0.5)
    rows, truth = [], []
    for beam in fired:
        el = np.deg2rad(elevations[beam] + rng.normal(0, noise_deg, per_beam))
        r = rng.uniform(5, 50, per_beam)
        rows.append(np.stack([r * np.cos(el) * np.cos(azimuth), r * np.cos(el) * np.sin(azimuth),
                              r * np.sin(el), rng.uniform(0, 1, per_beam)], axis=1))
        truth.append(np.full(per_beam, beam))
    return (torch.tensor(np.concatenate(rows), dtype=torch.float32),
            torch.tensor(np.concatenate(truth)))


def test_scan_lines_recovers_overlapping_beams_from_firing_order():
    points, truth = synthetic_scan()
    torch.testing.assert_close(scan_lines(points, 64), truth)


def test_scan_lines_merges_a_revolution_split_by_the_cut():
    points, truth = synthetic_scan()
    # The last beam fires 40 deg past a full turn: 65 revolutions, the 65th a piece of beam 63's.
    last = points[truth == truth[-1]][:40].clone()
    points, truth = torch.cat([points, last]), torch.cat([truth, truth[-1:].expand(40)])
    torch.testing.assert_close(scan_lines(points, 64, method="scan"), truth)


def test_scan_lines_with_another_seam():
    points, truth = synthetic_scan()
    azimuth = torch.atan2(points[:, 1], points[:, 0])
    turned = points.clone()  # every revolution now starts and ends at 90 deg
    turned[:, 0] = torch.hypot(points[:, 0], points[:, 1]) * torch.cos(azimuth + math.pi / 2)
    turned[:, 1] = torch.hypot(points[:, 0], points[:, 1]) * torch.sin(azimuth + math.pi / 2)
    torch.testing.assert_close(scan_lines(turned, 64, seam=90.0), truth)
    assert not torch.equal(scan_lines(turned, 64, seam=0.0), truth)


def test_scan_lines_clusters_unordered_points_by_elevation():
    points, truth = synthetic_scan(noise_deg=0.02)
    order = torch.randperm(len(points), generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(scan_lines(points[order], 64), truth[order])
    torch.testing.assert_close(scan_lines(points[order], 64, method="elevation"), truth[order])


def test_scan_lines_places_the_beams_of_a_cropped_scan_among_the_sensors():
    """A scan cropped to a camera's view: no azimuth wrap, and its lowest beams gone."""
    points, truth = synthetic_scan()
    azimuth = torch.rad2deg(torch.atan2(points[:, 1], points[:, 0]))
    keep = (azimuth.abs() < 45) & (truth < 48)
    table = hdl64_elevations()
    torch.testing.assert_close(scan_lines(points[keep], 64, beam_elevations=table), truth[keep])
    top = keep & (truth >= 10)  # the top beams gone instead (a camera looking down)
    torch.testing.assert_close(scan_lines(points[top], 64, beam_elevations=table), truth[top])
    with pytest.raises(ValueError, match="found 48 beams, fewer than lines=64.*beam_elevations"):
        scan_lines(points[keep], 64, beam_elevations=None)
    with pytest.raises(ValueError, match="beam_elevations: expected 64 elevations"):
        scan_lines(points[keep], 64, beam_elevations=table[::-1])


@needs_shared_data("kitti_object")
@pytest.mark.parametrize("frame", ["000000", "000001"])
def test_scan_lines_of_a_real_scan_cropped_to_the_cameras_view(frame):
    """KITTI 2015's scans (kitti2015_scans) come cropped to the points that project into
    either image (8 px margin): the same crop of a full KITTI scan gives the full scan's beams."""
    from lsn.data.kitti import KittiObject

    data = KittiObject(DATA / "kitti_object")
    index = data.names.index(frame)
    calibration = data.calibration(index)
    points = torch.from_numpy(read_points(data.frames[index].velodyne))
    beams = scan_lines(points, 64)
    seen = torch.zeros(len(points), dtype=torch.bool)
    for view in ("left", "right"):
        uv, z = project_points(points[:, :3], calibration.lidar_projection(view))
        seen |= ((z > 0) & (uv[:, 0] >= -8) & (uv[:, 0] < 1250) & (uv[:, 1] >= -8)
                 & (uv[:, 1] < 383))
    cropped = scan_lines(points[seen], 64)
    assert int(beams[seen].max()) == 47  # the lowest 16 beams hit the road below the image
    assert (cropped == beams[seen]).float().mean() > 0.999


@pytest.mark.parametrize("lines", [64, 32, 16, 8, 4, 2, 1, 0])
def test_reduce_lines_keeps_the_requested_beams(lines):
    points, truth = synthetic_scan()
    reduced = reduce_lines(points, lines)
    kept = truth[torch.isin(points, reduced).all(dim=1)]
    expected = {int((i + 0.5) * 64 / lines) for i in range(lines)}
    assert set(kept.tolist()) == expected
    assert len(reduced) == 360 * lines
    if lines:
        assert int(scan_lines(reduced, lines).unique().numel()) == lines


def test_reduce_lines_thins_each_beam_horizontally():
    points, truth = synthetic_scan()
    reduced = reduce_lines(points, 16, horizontal_step=3)
    kept = truth[torch.isin(points, reduced).all(dim=1)]
    assert torch.bincount(kept, minlength=64)[kept.unique()].tolist() == [120] * 16


def test_reduce_lines_rejects_bad_arguments():
    points, _ = synthetic_scan(per_beam=8)
    with pytest.raises(ValueError, match="lines: expected 0 to total_lines=64, got 65"):
        reduce_lines(points, 65)
    with pytest.raises(ValueError, match="horizontal_step: expected a positive integer"):
        reduce_lines(points, 8, horizontal_step=0)
    with pytest.raises(ValueError, match="found 16 beams, fewer than lines=64"):
        scan_lines(reduce_lines(points, 16), 64, method="scan", beam_elevations=None)
    # every 4th beam is no consecutive run of the sensor's: not placed, refused
    with pytest.raises(ValueError, match="found 16 beams.*no run of its beam_elevations fits"):
        scan_lines(reduce_lines(points, 16), 64, method="scan")


@needs_data
@pytest.mark.parametrize("frame", ["000000", "000001"])
def test_real_velodyne_scan_has_64_beams_in_elevation_order(frame):
    points = torch.from_numpy(read_points(DATA / "kitti_object/training/velodyne" / f"{frame}.bin"))
    beams = scan_lines(points, 64)
    assert beams.unique().numel() == 64
    # Beams ranked by elevation come out in firing order (KITTI stores rings top to bottom).
    assert bool((beams[1:] >= beams[:-1]).all())
    elevation = torch.atan2(points[:, 2], torch.hypot(points[:, 0], points[:, 1])).double()
    ordered = torch.sort(beams * 10.0 + elevation).values - beams.sort().values * 10.0
    sizes = torch.bincount(beams)
    medians = ordered[torch.cumsum(sizes, 0) - sizes + (sizes - 1) // 2]
    assert bool((medians[1:] < medians[:-1]).all())


@needs_data
@pytest.mark.parametrize("lines", [32, 8, 1])
def test_real_velodyne_scan_reduces_to_the_requested_lines(lines):
    points = torch.from_numpy(read_points(DATA / "kitti_object/training/velodyne/000001.bin"))
    reduced = reduce_lines(points, lines)
    assert scan_lines(reduced, lines).unique().numel() == lines
    assert 0.7 * len(points) * lines / 64 < len(reduced) < 1.3 * len(points) * lines / 64
