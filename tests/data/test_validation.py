"""The validation protocol: 22 real scenes, simulated and held-out Lidar, reproducible."""

import numpy as np
import pytest

import lsn.data.validation as validation
from lsn.data.kitti import KittiObject
from lsn.data.noise import lidar_noise_spec
from lsn.data.validation import (GROUND_TRUTH_SCENES, describe, scene_names, scene_seed,
                                 validation_scenes)
from shared_data import DATA, needs_shared_data

needs_data = needs_shared_data()


@pytest.fixture(scope="module")
def scenes():
    return {scene.name: scene for scene in validation_scenes()}


@needs_data
def test_default_protocol_has_22_scenes_at_native_size(scenes):
    assert list(scenes) == scene_names() and len(scenes) == 22
    assert sum(name.endswith("@holdout") for name in scenes) == 2
    for scene in scenes.values():
        height, width = scene.gt.shape
        assert scene.left.shape == scene.right.shape == (height, width, 3), scene.name
        assert scene.left.dtype == np.uint8 and scene.lidar_left.dtype == np.float32
        assert scene.lidar_left.shape == (height, width) and scene.gt.dtype == np.float32
        assert scene.focal > 0 and scene.baseline > 0
        assert (scene.gt > 0).any() and float(scene.gt.min()) >= 0
        assert describe(scene).startswith(f"{scene.name}: {height} x {width} (H x W), Lidar ")
    assert scenes["middlebury2003/cones@64"].gt.shape == (375, 450)
    assert scenes["kitti2012/000070_10@16"].gt.shape == (376, 1241)


@needs_data
def test_simulated_lidar_density_and_labels(scenes):
    for base in GROUND_TRUTH_SCENES:
        dense, sparse = scenes[f"{base}@64"], scenes[f"{base}@16"]
        assert (dense.lines, sparse.lines) == (64, 16)
        density = [float((s.lidar_left > 0).mean()) for s in (dense, sparse)]
        assert 0.02 < density[0] < 0.12 and 0.005 < density[1] < 0.03, (base, density)
        assert density[0] > 3 * density[1], (base, density)
        for scene in (dense, sparse):
            points = scene.lidar_left > 0
            wrong = scene.lidar_wrong
            assert wrong.dtype == np.bool_ and wrong.shape == points.shape
            assert not (wrong & ~points).any()  # labels only on input points
            assert 0 < wrong[points].mean() < 0.5, scene.name
            # An input point labelled right is within the simulator's tolerance of the truth.
            right = points & ~wrong & (scene.gt > 0)
            assert np.abs(scene.lidar_left - scene.gt)[right].max() <= 1.0


@needs_data
def test_held_out_beams_partition_the_real_scan(scenes):
    objects = KittiObject(DATA / "kitti_object")
    for frame in ("000000", "000001"):
        scene = scenes[f"kitti_object/{frame}@holdout"]
        assert scene.lines is None and scene.lidar_wrong is None
        lidar, gt = scene.lidar_left > 0, scene.gt > 0
        assert not (lidar & gt).any()  # no judged pixel is given
        assert 0.02 < lidar.mean() < 0.05 and 0.003 < gt.mean() < 0.02
        full = objects[objects.names.index(frame)]["lidar_left"][0].numpy() > 0
        np.testing.assert_array_equal(full, lidar | gt)  # together: the whole scan
    every_other = validation_scenes(names=["kitti_object/000000"], holdout_every=2)[0]
    assert (every_other.gt > 0).mean() > 2 * (scenes["kitti_object/000000@holdout"].gt > 0).mean()


@needs_data
def test_reproducible_seeds_per_scene(scenes):
    again = validation_scenes(names=["middlebury2001/venus"])
    assert [s.name for s in again] == ["middlebury2001/venus@64", "middlebury2001/venus@16"]
    for scene in again:  # the seed follows the name, not the order of loading
        np.testing.assert_array_equal(scene.lidar_left, scenes[scene.name].lidar_left)
        np.testing.assert_array_equal(scene.lidar_wrong, scenes[scene.name].lidar_wrong)
        np.testing.assert_array_equal(scene.left, scenes[scene.name].left)
    other = validation_scenes(names=["middlebury2001/venus@64"], seed=1)[0]
    assert not np.array_equal(other.lidar_left, again[0].lidar_left)
    assert not np.array_equal(again[0].lidar_left > 0, again[1].lidar_left > 0)
    only = validation_scenes(names=["eth3d/terrace_2s"], lines=(32,))
    assert [s.name for s in only] == ["eth3d/terrace_2s@32"] and only[0].lines == 32


def test_scene_names_and_seeds_are_stable():
    assert scene_names(lines=(8,))[:2] == ["middlebury2001/venus@8", "middlebury2003/cones@8"]
    assert scene_names()[-1] == "kitti_object/000001@holdout"
    # CRC-32 of the name, not Python's per-process hash(): the same numbers in every run.
    assert scene_seed(0, "middlebury2001/venus@64").entropy == [0, 3794897975]
    assert lidar_noise_spec(validation.NOISE).outliers.fraction == 0.03


def test_arguments_and_missing_data_are_named(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="names: unknown validation scene"):
        validation_scenes(tmp_path, names=["middlebury2003/conez"])
    with pytest.raises(ValueError, match="lines: expected beam counts from 1 to 64"):
        validation_scenes(tmp_path, lines=(0,))
    with pytest.raises(ValueError, match="holdout_every: expected an integer >= 2"):
        validation_scenes(tmp_path, holdout_every=1)
    with pytest.raises(FileNotFoundError, match="root: .* lacks the validation folder"):
        validation_scenes(tmp_path)
    (tmp_path / "eth3d").mkdir()
    with pytest.raises(FileNotFoundError, match=r"lacks the validation folder\(s\) \['eth3d'\]"):
        validation_scenes(tmp_path / "missing", names=["eth3d/terrace_2s"])
    monkeypatch.setattr(validation, "sample_data_dir", lambda: None)
    with pytest.raises(FileNotFoundError, match="root: no sample data folder found"):
        validation_scenes()
