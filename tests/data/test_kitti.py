"""KITTI loaders: on the real sample frames, and on small files in the real layouts and
formats (tiny 16 x 40 images with a matching calibration) for the datasets we have no
files of."""

import numpy as np
import pytest
import torch

from lsn.data.calibration import Calibration, read_kitti_raw_calibration
from lsn.data.geometry import depth_to_disparity, forward_warp_disparity, lidar_disparity_maps
from lsn.data.kitti import (Kitti141, Kitti2015, Kitti2015Scans, KittiDepthCompletion,
                            KittiObject, KittiOdometry, KittiRaw, parse_raw_frame, read_pairs)
from lsn.io import (read_depth_png, read_disparity_png, write_depth_png, write_disparity_png,
                    write_image, write_points)
from shared_data import DATA, needs_shared_data

needs_data = needs_shared_data()

H, W = 16, 40
P2 = np.array([[20.0, 0, 19.5, 1.2], [0, 20.0, 7.5, 0], [0, 0, 1, 0]])
P3 = np.array([[20.0, 0, 19.5, -9.4], [0, 20.0, 7.5, 0], [0, 0, 1, 0]])
R0 = np.array([[0.9999, 0.01, 0], [-0.01, 0.9999, 0], [0, 0, 1]])
R0 /= np.linalg.norm(R0, axis=1, keepdims=True)
TR = np.array([[0.0, -1, 0, 0.02], [0, 0, -1, -0.08], [1, 0, 0, -0.27]])  # x forward -> z
CALIB = Calibration(P_left=P2, P_right=P3, R_rect=R0, T_velo_to_cam=TR)


def _line(key, values):
    return f"{key}: " + " ".join(f"{v:.12e}" for v in np.ravel(values)) + "\n"


def scan(seed):
    """600 Velodyne points in front of the car, x forward, as KITTI stores them."""
    rng = np.random.default_rng(seed)
    xyz = np.stack([rng.uniform(3, 30, 600), rng.uniform(-6, 6, 600), rng.uniform(-1.7, 0.8, 600)],
                   axis=1)
    return np.hstack([xyz, rng.uniform(0, 1, (600, 1))]).astype(np.float32)


def image(path, seed):
    write_image(path, np.random.default_rng(seed).integers(0, 256, (H, W, 3), dtype=np.uint8))


def write_raw(root, drives=("2011_09_26_drive_0001_sync", "2011_09_26_drive_0002_sync"),
              frames=(0, 1)):
    date = root / "2011_09_26"
    date.mkdir(parents=True)
    (date / "calib_cam_to_cam.txt").write_text(
        "calib_time: 09-Jan-2012 13:57:47\n" + _line("S_rect_02", [W, H]) + _line("R_rect_00", R0)
        + _line("P_rect_00", P2) + _line("P_rect_02", P2) + _line("P_rect_03", P3))
    (date / "calib_velo_to_cam.txt").write_text(
        "calib_time: 15-Mar-2012 11:37:16\n" + _line("R", TR[:, :3]) + _line("T", TR[:, 3])
        + "delta_f: 0 0\n")
    for d, drive in enumerate(drives):
        for f in frames:
            name = f"{f:010d}"
            image(date / drive / "image_02" / "data" / f"{name}.png", 10 * d + f)
            image(date / drive / "image_03" / "data" / f"{name}.png", 100 + 10 * d + f)
            velodyne = date / drive / "velodyne_points" / "data" / f"{name}.bin"
            write_points(velodyne, scan(10 * d + f))
    return root


def write_kitti2015(root, ids=(0, 1), calib=True):
    base = root / "training"
    for i in ids:
        for frame in (10, 11):
            image(base / "image_2" / f"{i:06d}_{frame}.png", i + frame)
            image(base / "image_3" / f"{i:06d}_{frame}.png", 50 + i + frame)
        gt = np.random.default_rng(i).uniform(1, 30, (H, W)) * (np.arange(W) % 3 == 0)
        write_disparity_png(base / "disp_occ_0" / f"{i:06d}_10.png", gt)
        noc = gt * (np.arange(H)[:, None] > 4)
        write_disparity_png(base / "disp_noc_0" / f"{i:06d}_10.png", noc)
        if calib:
            (base / "calib_cam_to_cam").mkdir(exist_ok=True)
            (base / "calib_cam_to_cam" / f"{i:06d}.txt").write_text(
                _line("R_rect_00", R0) + _line("P_rect_02", P2) + _line("P_rect_03", P3))
    return root


def maps_of(points):
    return lidar_disparity_maps(torch.from_numpy(points), CALIB, H, W)


# -- raw ----------------------------------------------------------------------------------------
def test_raw_drives_project_their_scans(tmp_path):
    data = KittiRaw(write_raw(tmp_path))
    assert data.names == ["2011_09_26_drive_0001_sync/0000000000",
                          "2011_09_26_drive_0001_sync/0000000001",
                          "2011_09_26_drive_0002_sync/0000000000",
                          "2011_09_26_drive_0002_sync/0000000001"]
    sample = data[3]
    assert sample["left"].shape == (3, H, W) and sample["lidar_left"].shape == (1, H, W)
    expected_left, expected_right = maps_of(scan(11))
    torch.testing.assert_close(sample["lidar_left"], expected_left)
    torch.testing.assert_close(sample["lidar_right"], expected_right)
    assert int((sample["lidar_left"] > 0).sum()) > 50
    assert sample["focal"] == 20.0 and sample["baseline"] == pytest.approx(10.6 / 20)
    assert "gt_left" not in sample


def test_raw_drive_filter_and_missing_frames(tmp_path):
    root = write_raw(tmp_path)
    (root / "2011_09_26/2011_09_26_drive_0002_sync/velodyne_points/data/0000000001.bin").unlink()
    data = KittiRaw(root, drives=["2011_09_26_drive_0002"])
    assert data.names == ["2011_09_26_drive_0002_sync/0000000000"]
    assert len(KittiRaw(root / "2011_09_26")) == 3  # a date folder works as root
    with pytest.raises(FileNotFoundError, match=r"KittiRaw: no frames found .* for drives"):
        KittiRaw(root, drives=["2011_09_26_drive_0099"])


def test_raw_line_reduction_thins_the_lidar(tmp_path):
    full = KittiRaw(write_raw(tmp_path))
    none = KittiRaw(tmp_path, lines=0)[0]
    assert int((none["lidar_left"] > 0).sum()) == 0 and int((full[0]["lidar_left"] > 0).sum()) > 0
    with pytest.raises(ValueError, match="lines: expected 0 to 64 scan lines, got 65"):
        KittiRaw(tmp_path, lines=65)


# -- odometry -------------------------------------------------------------------------------------
def write_odometry(root, sequences=("00", "17", "20")):
    for s, seq in enumerate(sequences):
        folder = root / "sequences" / seq
        folder.mkdir(parents=True)
        # Odometry's Tr maps straight into the rectified camera 0: R_rect is folded in.
        tr = (np.vstack([np.hstack([R0, np.zeros((3, 1))]), [0, 0, 0, 1]])
              @ np.vstack([TR, [0, 0, 0, 1]]))[:3]
        (folder / "calib.txt").write_text(_line("P0", P2) + _line("P1", P3) + _line("P2", P2)
                                          + _line("P3", P3) + _line("Tr", tr))
        for f in range(2):
            image(folder / "image_2" / f"{f:06d}.png", s + f)
            image(folder / "image_3" / f"{f:06d}.png", 7 + s + f)
            write_points(folder / "velodyne" / f"{f:06d}.bin", scan(20 + 2 * s + f))
    return root


def test_odometry_excludes_the_kitti_2015_sequences(tmp_path):
    root = write_odometry(tmp_path)
    assert len(KittiOdometry(root)) == 6
    train = KittiOdometry(root, exclude=(17, 20))
    assert train.names == ["00/000000", "00/000001"]
    assert KittiOdometry(root / "sequences", sequences=[17]).names == ["17/000000", "17/000001"]
    sample = train[1]
    expected_left, expected_right = maps_of(scan(21))
    torch.testing.assert_close(sample["lidar_left"], expected_left, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(sample["lidar_right"], expected_right, rtol=1e-5, atol=1e-5)


def test_odometry_without_frames_explains_the_layout(tmp_path):
    with pytest.raises(FileNotFoundError, match="sequences/NN/calib.txt"):
        KittiOdometry(tmp_path)


# -- KITTI 2015 and 141 ---------------------------------------------------------------------------
def test_kitti2015_reads_occ_and_noc_ground_truth(tmp_path):
    data = Kitti2015(write_kitti2015(tmp_path))
    assert data.names == ["000000_10", "000001_10"]
    sample = data[1]
    base = tmp_path / "training"
    for key, folder in (("gt_left", "disp_occ_0"), ("gt_noc_left", "disp_noc_0")):
        expected = read_disparity_png(base / folder / "000001_10.png")
        torch.testing.assert_close(sample[key][0], torch.from_numpy(expected))
    assert int((sample["lidar_left"] > 0).sum()) == 0  # no scans ship with KITTI 2015
    assert sample["focal"] == 20.0
    assert Kitti2015(tmp_path, ids=["000001_10"]).names == ["000001_10"]
    assert "gt_left" not in Kitti2015(tmp_path, frame=11)[0]


def test_kitti2015_without_calibration_needs_a_known_width(tmp_path):
    data = Kitti2015(write_kitti2015(tmp_path, calib=False))
    with pytest.raises(ValueError, match="no nominal KITTI focal length for an image 40 px wide"):
        data[0]


def test_kitti141_combines_raw_scans_and_kitti2015_ground_truth(tmp_path):
    raw, stereo = write_raw(tmp_path / "raw"), write_kitti2015(tmp_path / "stereo")
    pairs = tmp_path / "pairs.txt"
    pairs.write_text("# raw frame, KITTI 2015 id\n2011_09_26_drive_0002_sync/0000000001 000001\n"
                     "2011_09_26_drive_0001 0000000000 0\n")
    data = Kitti141(raw, stereo, pairs)
    assert data.names == ["000001_10", "000000_10"]
    sample = data[0]
    expected_left, _ = maps_of(scan(11))
    torch.testing.assert_close(sample["lidar_left"], expected_left)
    gt = read_disparity_png(stereo / "training/disp_noc_0/000001_10.png")
    torch.testing.assert_close(sample["gt_noc_left"][0], torch.from_numpy(gt))
    assert len(Kitti141(raw, stereo, [("2011_09_26_drive_0001_sync/0000000001", 1)])) == 1
    with pytest.raises(FileNotFoundError, match="needs files that do not exist"):
        Kitti141(raw, stereo, [("2011_09_26_drive_0001_sync/0000000007", 1)])


def test_raw_scans_without_their_lidar_calibration_are_refused(tmp_path):
    """Without calib_velo_to_cam.txt the transform would be identity: the scans would land
    on the wrong pixels, silently. Both datasets that project raw scans say which file."""
    raw, stereo = write_raw(tmp_path / "raw"), write_kitti2015(tmp_path / "stereo")
    (raw / "2011_09_26" / "calib_velo_to_cam.txt").unlink()
    with pytest.raises(FileNotFoundError, match=r"calib_velo_to_cam.txt' does not exist"):
        KittiRaw(raw)
    with pytest.raises(FileNotFoundError, match="needs files that do not exist: .*"
                       "calib_velo_to_cam.txt"):
        Kitti141(raw, stereo, [("2011_09_26_drive_0001_sync/0000000001", 1)])


def test_raw_frame_and_pair_parsing(tmp_path):
    assert parse_raw_frame("2011_09_26/2011_09_26_drive_0017_sync/50") == (
        "2011_09_26_drive_0017_sync", "0000000050")
    assert parse_raw_frame(("2011_09_26_drive_0017", 50)) == ("2011_09_26_drive_0017_sync",
                                                             "0000000050")
    with pytest.raises(ValueError, match="raw frame: expected"):
        parse_raw_frame("drive_17/50")
    bad = tmp_path / "pairs.txt"
    bad.write_text("a b c d\n")
    with pytest.raises(ValueError, match="line 1: expected"):
        read_pairs(bad)


# -- depth completion -----------------------------------------------------------------------------
def test_depth_completion_converts_depth_to_disparity(tmp_path):
    raw = write_raw(tmp_path / "raw", drives=("2011_09_26_drive_0001_sync",))
    drive = tmp_path / "depth/train/2011_09_26_drive_0001_sync/proj_depth"
    rng = np.random.default_rng(0)
    for f in range(2):
        name = f"{f:010d}.png"
        sparse = rng.uniform(2, 60, (H, W)) * (rng.uniform(size=(H, W)) < 0.1)
        write_depth_png(drive / "velodyne_raw/image_02" / name, sparse)
        write_depth_png(drive / "groundtruth/image_02" / name, rng.uniform(2, 60, (H, W)))
        write_depth_png(drive / "groundtruth/image_03" / name, rng.uniform(2, 60, (H, W)))
    data = KittiDepthCompletion(tmp_path / "depth", raw)
    assert data.names == ["2011_09_26_drive_0001_sync/0000000000",
                          "2011_09_26_drive_0001_sync/0000000001"]
    sample = data[1]
    calib = read_kitti_raw_calibration(raw / "2011_09_26")
    depth = torch.from_numpy(read_depth_png(drive / "velodyne_raw/image_02/0000000001.png"))
    expected = depth_to_disparity(depth, calib.focal, calib.baseline)[None]
    torch.testing.assert_close(sample["lidar_left"], expected)
    # No image_03 Lidar: the right map is the left one warped with a z-buffer.
    torch.testing.assert_close(sample["lidar_right"], forward_warp_disparity(expected))
    assert {"gt_left", "gt_right"} <= set(sample)
    gt = torch.from_numpy(read_depth_png(drive / "groundtruth/image_03/0000000001.png"))
    torch.testing.assert_close(sample["gt_right"][0], depth_to_disparity(gt, 20.0, calib.baseline))


# -- the real frames -----------------------------------------------------------------------------
@needs_data
def test_real_object_frames_project_about_18k_points():
    data = KittiObject(DATA / "kitti_object")
    assert data.names == ["000000", "000001"]
    for sample in (data[0], data[1]):
        lidar = sample["lidar_left"]
        assert sample["left"].shape == (3, 375, 1242) and lidar.shape == (1, 375, 1242)
        # about 18k points land in the image; 4 to 6 % of them, seen through a nearer object
        # from the Lidar's offset position, are removed (lsn.data.visibility, the default)
        assert 16_500 < int((lidar > 0).sum()) < 19_000
        assert 4.5 < float(lidar[lidar > 0].min()) and float(lidar.max()) < 170
        assert 16_500 < int((sample["lidar_right"] > 0).sum()) < 19_000
        assert sample["baseline"] == pytest.approx(0.5327, abs=1e-4)


@needs_data
def test_real_raw_frame_equals_its_object_frame():
    raw = KittiRaw(DATA / "kitti_raw")[0]
    obj = KittiObject(DATA / "kitti_object")[1]
    for key in ("left", "right", "lidar_left", "lidar_right"):
        torch.testing.assert_close(raw[key], obj[key])


@needs_data
def test_real_object_frame_with_16_lines():
    full = KittiObject(DATA / "kitti_object")[1]["lidar_left"]
    thin = KittiObject(DATA / "kitti_object", lines=16, horizontal_step=2)[1]["lidar_left"]
    ratio = int((thin > 0).sum()) / int((full > 0).sum())
    assert 0.06 < ratio < 0.2  # about 16/64 of the beams, half the points along each
    # Fewer points per pixel: a pixel keeps its nearest point or shows one farther behind.
    both = (thin > 0) & (full > 0)
    assert bool((thin[both] <= full[both]).all())
    # A point the full scan's nearer neighbours hide (removed there) may lack those
    # neighbours in the thinned scan and stay: a few of the thin map's points.
    extra = int(((thin > 0) & (full == 0)).sum())
    assert extra < 0.05 * int((thin > 0).sum())


@needs_data
def test_real_kitti2015_ground_truth():
    data = Kitti2015(DATA / "kitti2015")
    sample = data[0]
    gt = sample["gt_left"]
    valid = gt > 0
    assert sample["name"] == "000046_10"
    assert float(gt[valid].min()) == pytest.approx(4.9, abs=0.1)
    assert float(gt.max()) == pytest.approx(65.7, abs=0.1)
    assert float(valid.float().mean()) == pytest.approx(0.12, abs=0.01)
    assert "gt_noc_left" not in sample  # the sample frame ships disp_occ_0 only
    assert (sample["focal"], sample["baseline"]) == (721.5377, 0.54)  # no calibration file
    assert data.calibration(0) is None


@needs_shared_data("kitti2015_scans")
def test_real_kitti2015_frames_with_their_scans():
    root = DATA / "kitti2015_scans"
    data = Kitti2015Scans(root)
    assert len(data) == 40 and len({f.drive for f in data.frames}) == 7
    one = Kitti2015Scans(root, ids=46)  # one id alone, an int, is one frame
    assert one.names == ["000046_10"] and one.frames[0].drive == "2011_09_26_drive_0017_sync"
    assert one.names == Kitti2015Scans(root, ids="000046").names
    assert len(Kitti2015Scans(root, drives="2011_09_26_drive_0013")) == 4
    sample = one[0]
    # the same frame as kitti2015/000046_10, now with its scan projected by the day's rig
    other = Kitti2015(DATA / "kitti2015")[0]
    torch.testing.assert_close(sample["left"], other["left"])
    torch.testing.assert_close(sample["gt_left"], other["gt_left"])
    lidar, gt = sample["lidar_left"], sample["gt_left"]
    assert 15_000 < int((lidar > 0).sum()) < 20_000
    both = (lidar > 0) & (gt > 0)
    assert float((lidar[both] - gt[both]).abs().median()) < 0.3
    objects = one.objects(0)
    assert objects.shape == (375, 1242) and objects.dtype == np.int32 and objects.max() >= 1
    thin = Kitti2015Scans(root, ids=[46], lines=16)[0]["lidar_left"]
    assert 0.2 < int((thin > 0).sum()) / int((lidar > 0).sum()) < 0.3


def test_kitti2015_scans_explain_their_layout(tmp_path):
    with pytest.raises(FileNotFoundError, match="Kitti2015Scans: no frames found.*mapping.txt"):
        Kitti2015Scans(tmp_path)
    (tmp_path / "mapping.txt").write_text("000018_10 2011_09_26\n")
    with pytest.raises(ValueError, match="line 1: expected 'NNNNNN_10 <date>"):
        Kitti2015Scans(tmp_path)
