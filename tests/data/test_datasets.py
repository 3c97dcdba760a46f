"""Middlebury, Synthia and plain-folder loaders, and the sample contract they share."""

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from lsn.data.calibration import Calibration, write_calibration
from lsn.data.folder import StereoFolder, find_frames
from lsn.data.geometry import depth_to_disparity, forward_warp_disparity, lidar_disparity_maps
from lsn.data.middlebury import Middlebury, read_middlebury_calibration
from lsn.data.sample import StereoDataset, check_sample, collate, make_sample
from lsn.data.synthia import Synthia
from lsn.io import read_disparity_png, read_pfm, write_disparity_png, write_image, write_points
from shared_data import DATA, needs_shared_data

needs_data = needs_shared_data()
H, W = 16, 40


def image(path, seed):
    write_image(path, np.random.default_rng(seed).integers(0, 256, (H, W, 3), dtype=np.uint8))


def sample(name="a", size=(H, W), **extra):
    left = torch.rand(3, *size)
    return make_sample(left=left, right=left.clone(), focal=700.0, baseline=0.5, name=name,
                       **extra)


# -- the sample contract ---------------------------------------------------------------------------
def test_make_sample_fills_empty_lidar_and_cleans_ground_truth():
    gt = np.full((H, W), np.inf, dtype=np.float32)
    gt[0, 0] = 5.0
    s = make_sample(left=np.zeros((H, W, 3), np.float32), right=np.ones((H, W, 3), np.float32),
                    focal=1.0, baseline=2.0, name="x", gt_left=gt)
    assert set(s) == {"left", "right", "lidar_left", "lidar_right", "focal", "baseline", "name",
                      "gt_left"}
    assert s["left"].shape == (3, H, W) and float(s["right"].min()) == 1.0
    assert int((s["lidar_left"] != 0).sum()) == 0
    assert float(s["gt_left"].sum()) == 5.0  # inf = unknown -> 0


def test_check_sample_names_the_key():
    s = sample()
    s["lidar_left"] = s["lidar_left"].double()
    with pytest.raises(ValueError, match=r"sample 'a': lidar_left expected a torch.float32 tensor"):
        check_sample(s)
    s = sample()
    s["gt_left"] = None
    with pytest.raises(ValueError, match="gt_left is None; leave optional keys out"):
        check_sample(s)
    s = sample()
    del s["focal"]
    with pytest.raises(KeyError, match=r"missing required key\(s\) \['focal'\]"):
        check_sample(s)
    s = sample()
    s["segments_left"] = torch.zeros(H, W, dtype=torch.int32)
    with pytest.raises(ValueError, match=r"segments_left expected a torch.int64 tensor of shape"):
        check_sample(s)


def test_collate_stacks_and_explains_mismatches():
    batch = collate([sample("a"), sample("b")])
    assert batch["left"].shape == (2, 3, H, W) and batch["name"] == ["a", "b"]
    assert batch["focal"].tolist() == [700.0, 700.0]
    with pytest.raises(ValueError, match=r"samples\[1\] \('b'\) has keys .* optional keys must"):
        collate([sample("a"), sample("b", gt_left=torch.ones(1, H, W))])
    with pytest.raises(ValueError, match=r"samples\[1\] \('b'\): left has shape \(3, 8, 8\)"):
        collate([sample("a"), sample("b", size=(8, 8))])


class Pairs(StereoDataset):
    def __init__(self, transform=None):
        super().__init__(transform)
        self.frames = [type("F", (), {"name": n})() for n in ("a", "b", "c")]

    def load(self, index):
        return sample(self.frames[index].name)


def test_dataset_base_applies_the_transform_and_checks_it():
    def flip(s):
        return {**s, "left": s["left"].flip(-1), "name": s["name"] + "!"}

    data = Pairs(transform=flip)
    assert data[-1]["name"] == "c!" and data.names == ["a", "b", "c"]
    assert next(iter(DataLoader(data, batch_size=3, collate_fn=collate)))["left"].shape[0] == 3
    with pytest.raises(IndexError, match="index: expected -3 to 2"):
        data[3]
    with pytest.raises(ValueError, match="transformed sample 'a': lidar_left expected"):
        Pairs(transform=lambda s: {**s, "lidar_left": s["lidar_left"][0]})[0]


# -- Middlebury ------------------------------------------------------------------------------------
@needs_data
def test_real_middlebury_scene():
    root = DATA / "middlebury2014/trainingQ"
    s = Middlebury(root)[0]
    assert s["name"] == "Motorcycle" and s["left"].shape == (3, 497, 741)
    assert s["focal"] == 999.421 and s["baseline"] == pytest.approx(0.193001)
    assert s["doffs"] == pytest.approx(32.778)
    gt, noc = s["gt_left"], s["gt_noc_left"]
    pfm = read_pfm(root / "Motorcycle/disp0GT.pfm")
    torch.testing.assert_close(gt[0], torch.from_numpy(np.where(np.isfinite(pfm), pfm, 0)))
    assert 5 < float(gt[gt > 0].min()) and float(gt.max()) < 70
    assert bool(((noc == gt) | (noc == 0)).all())  # non-occluded pixels are a subset
    assert 0.7 < int((noc > 0).sum()) / int((gt > 0).sum()) < 0.95
    assert "gt_right" in s and int((s["lidar_left"] > 0).sum()) == 0
    # The right ground truth seen from the left: most pixels agree within a pixel.
    warped = forward_warp_disparity(s["gt_right"], "right_to_left")
    both = (warped > 0) & (noc > 0)
    assert float(((warped - noc).abs()[both] < 1).float().mean()) > 0.9


def test_middlebury_calibration_and_missing_scenes(tmp_path):
    (tmp_path / "calib.txt").write_text(
        "cam0=[1000 0 300; 0 1000 200; 0 0 1]\ncam1=[1000 0 330; 0 1000 200; 0 0 1]\n"
        "doffs=30\nbaseline=200.0\nwidth=640\nheight=480\nndisp=100\n")
    calib = read_middlebury_calibration(tmp_path / "calib.txt")
    assert (calib.focal, calib.baseline, calib.doffs) == (1000.0, 0.2, 30.0)
    assert calib.image_size == (480, 640)
    with pytest.raises(FileNotFoundError, match="Middlebury: no frames found"):
        Middlebury(tmp_path / "nothing")


# -- Synthia -------------------------------------------------------------------------------------
def write_synthia(root, frames=2, intrinsics=True):
    import kornia_rs

    seq = root / "SYNTHIA-SEQS-01-SPRING"
    rng = np.random.default_rng(0)
    for side in ("Left", "Right"):
        for f in range(frames):
            image(seq / "RGB" / f"Stereo_{side}" / "Omni_F" / f"{f:06d}.png", f)
            depth_cm = rng.integers(150, 20000, (H, W)).astype(np.uint16)
            depth_cm[0, :5] = 0
            folder = seq / "Depth" / f"Stereo_{side}" / "Omni_F"
            folder.mkdir(parents=True, exist_ok=True)
            # SYNTHIA's encoding: 16-bit PNG, three equal channels, depth in centimetres.
            kornia_rs.io.write_image_png_u16(str(folder / f"{f:06d}.png"),
                                             np.repeat(depth_cm[..., None], 3, axis=2), "rgb")
    if intrinsics:
        (seq / "CameraParams").mkdir()
        (seq / "CameraParams" / "intrinsics.txt").write_text("532.7403520000000\n640\n380\n")
    return seq


def test_synthia_decodes_its_16_bit_depth(tmp_path):
    import kornia_rs

    seq = write_synthia(tmp_path)
    data = Synthia(tmp_path)
    assert data.names == ["SYNTHIA-SEQS-01-SPRING/Omni_F/000000",
                          "SYNTHIA-SEQS-01-SPRING/Omni_F/000001"]
    s = data[1]
    raw = np.asarray(kornia_rs.io.read_image(str(seq / "Depth/Stereo_Left/Omni_F/000001.png")))
    depth = torch.from_numpy(raw[..., 0].astype(np.float32) / 100.0)
    torch.testing.assert_close(s["gt_left"][0], depth_to_disparity(depth, 532.740352, 0.8))
    assert float(s["gt_left"][0, 0, :5].abs().sum()) == 0  # depth 0 = unknown
    assert float(s["gt_left"].max()) > 532.740352 * 0.8 / 200.0 * 0.9  # not cut to 8 bits
    assert "gt_right" in s and s["baseline"] == 0.8
    assert Synthia(seq, focal=500.0)[0]["focal"] == 500.0
    with pytest.raises(ValueError, match="camera: expected one of"):
        Synthia(tmp_path, camera="Omni_X")


# -- a user's folder ------------------------------------------------------------------------------
def test_folder_with_disparity_pngs_warps_the_right_view(tmp_path):
    rng = np.random.default_rng(1)
    for f in ("a", "b"):
        image(tmp_path / "left" / f"{f}.png", 1)
        image(tmp_path / "right" / f"{f}.png", 2)
        write_disparity_png(tmp_path / "lidar_left" / f"{f}.png",
                            rng.uniform(1, 9, (H, W)) * (rng.uniform(size=(H, W)) < 0.2))
    write_disparity_png(tmp_path / "gt_left" / "a.png", np.full((H, W), 3.0))
    data = StereoFolder(tmp_path, focal=700.0, baseline=0.3)
    s = data[0]
    lidar = torch.from_numpy(read_disparity_png(tmp_path / "lidar_left/a.png"))[None]
    torch.testing.assert_close(s["lidar_left"], lidar)
    torch.testing.assert_close(s["lidar_right"], forward_warp_disparity(lidar))
    assert float(s["gt_left"].mean()) == 3.0 and "gt_left" not in data[1]
    assert (s["focal"], s["baseline"]) == (700.0, 0.3)
    with pytest.raises(ValueError, match="has no calibration file; add calib.txt or pass focal="):
        StereoFolder(tmp_path)


def test_find_frames_pairs_files_by_name_and_picks_one_lidar_source(tmp_path):
    for name in ("a", "b", "c"):
        image(tmp_path / "left" / f"{name}.png", 1)
    for name in ("a", "b"):  # c has no right image: not a frame
        image(tmp_path / "right" / f"{name}.jpg", 2)
        write_points(tmp_path / "points" / f"{name}.npy", np.ones((5, 3)))
    for folder in ("lidar_left", "lidar_right"):
        write_disparity_png(tmp_path / folder / "a.png", np.ones((H, W)))
    write_disparity_png(tmp_path / "lidar_right" / "b.png", np.ones((H, W)))
    (tmp_path / "calib").mkdir()
    (tmp_path / "calib" / "b.txt").write_text("")
    (tmp_path / "calib.txt").write_text("")
    a, b = find_frames(tmp_path)
    assert (a.name, a.right.name, b.name) == ("a", "a.jpg", "b")
    assert (a.lidar_left.name, a.lidar_right.name, a.points) == ("a.png", "a.png", None)
    assert (b.lidar_left, b.lidar_right, b.points.name) == (None, None, "b.npy")  # no PNG
    assert (a.calibration.name, b.calibration.name) == ("calib.txt", "b.txt")
    points = find_frames(tmp_path, "points")[0]
    assert (points.lidar_left, points.lidar_right, points.points.name) == (None, None, "a.npy")
    assert all(f.lidar_left is f.points is None for f in find_frames(tmp_path, "none"))
    assert find_frames(tmp_path / "nowhere") == []
    with pytest.raises(ValueError, match="lidar: expected 'auto'"):
        find_frames(tmp_path, "png")


def test_folder_with_points_and_a_calibration(tmp_path):
    K = np.array([[20.0, 0, 19.5], [0, 20.0, 7.5], [0, 0, 1]])
    calib = Calibration(P_left=np.hstack([K, np.zeros((3, 1))]),
                        P_right=np.hstack([K, K @ np.array([[-0.4], [0], [0]])]))
    write_calibration(tmp_path / "calib.txt", calib)
    rng = np.random.default_rng(2)
    points = np.stack([rng.uniform(-3, 3, 300), rng.uniform(-1, 1, 300),
                       rng.uniform(2, 20, 300)], axis=1).astype(np.float32)
    image(tmp_path / "left" / "0.png", 1)
    image(tmp_path / "right" / "0.png", 2)
    write_points(tmp_path / "points" / "0.npy", points)
    s = StereoFolder(tmp_path)[0]
    left, right = lidar_disparity_maps(torch.from_numpy(points), calib, H, W)
    torch.testing.assert_close(s["lidar_left"], left)
    torch.testing.assert_close(s["lidar_right"], right)
    # identity T_velo_to_cam: the Lidar at the left camera's centre hides nothing from it
    kept = lidar_disparity_maps(torch.from_numpy(points), calib, H, W, remove_hidden=False)[0]
    assert int((s["lidar_left"] > 0).sum()) == int((kept > 0).sum()) > 50
    assert s["baseline"] == pytest.approx(0.4)
    assert int((StereoFolder(tmp_path, lidar="none")[0]["lidar_left"] > 0).sum()) == 0
    (tmp_path / "calib.txt").unlink()
    with pytest.raises(FileNotFoundError, match="has Lidar points but no calibration"):
        StereoFolder(tmp_path, focal=20.0, baseline=0.4)
    with pytest.raises(FileNotFoundError, match=r"has no lidar_left/<name>.png .*disparity"):
        StereoFolder(tmp_path, focal=20.0, baseline=0.4, lidar="disparity")
