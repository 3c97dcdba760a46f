"""lsn.data.noise: the whole simulated Lidar, its presets and its spec."""

import numpy as np
import pytest
from lidar_scene import TOL, H, W, assert_labels_are_the_truth, camera, scene_masks, scene_truth

from lsn.data.kitti_constants import KITTI_LIDAR_OFFSET
from lsn.data.noise import (NOISE_PRESETS, LidarNoiseSpec, lidar_maps, lidar_noise_spec,
                            simulate_lidar, simulate_lidar_map)
from lsn.config.spec import SpecError


@pytest.fixture
def truth():
    return scene_truth()


def test_see_through_off_gives_no_wrong_point(truth):
    rng = np.random.default_rng(0)
    lidar = simulate_lidar(truth, camera(), "clean", rng)
    assert len(lidar.points) > 0 and not lidar.wrong.any()


def test_synthia_preset_density(truth):
    lidar = simulate_lidar(truth, camera(), "synthia", np.random.default_rng(0))
    assert abs(len(lidar.points) / (H * W) - 0.1) < 0.002
    assert 0 < lidar.wrong.mean() < 0.1  # 3 px noise on a tenth of the points


def test_simulate_lidar_is_reproducible(truth):
    reflective, instances = scene_masks()

    def run(seed):
        return simulate_lidar(truth, camera(), "kitti-like", np.random.default_rng(seed),
                              reflective=reflective, instances=instances)

    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a.points.u, b.points.u)
    np.testing.assert_array_equal(a.points.disparity, b.points.disparity)
    np.testing.assert_array_equal(a.wrong, b.wrong)
    assert len(a.points) != len(c.points) or not np.array_equal(a.points.u, c.points.u)
    assert_labels_are_the_truth(a.points, a.wrong, truth)


@pytest.mark.parametrize("name", ["see_through", "reflective", "rolling_shutter",
                                  "misalignment", "gaussian", "outliers"])
def test_each_group_alone_labels_what_it_breaks(truth, name):
    groups = {"see_through": {"enabled": True, "offset": KITTI_LIDAR_OFFSET},
              "reflective": {"dropout": 0.3, "error": 0.5},
              "rolling_shutter": {"speed": 200.0, "moving": 1.0},  # a narrow view
              "misalignment": {"rotation": 0.5, "translation": 0.05},
              "gaussian": {"sigma": 2.0}, "outliers": {"fraction": 0.1}}
    spec = LidarNoiseSpec(sampling="random", density=0.5, **{name: groups[name]})
    reflective, instances = scene_masks()
    clean = simulate_lidar(truth, camera(), LidarNoiseSpec(sampling="random", density=0.5),
                           np.random.default_rng(0))
    noisy = simulate_lidar(truth, camera(), spec, np.random.default_rng(0),
                           reflective=reflective, instances=instances)
    assert not clean.wrong.any()
    assert noisy.wrong.any()
    assert_labels_are_the_truth(noisy.points, noisy.wrong, truth)


def test_missing_masks_are_errors(truth):
    with pytest.raises(ValueError, match="reflective"):
        simulate_lidar(truth, camera(), "kitti-like", np.random.default_rng(0))
    with pytest.raises(ValueError, match="instances"):
        simulate_lidar(truth, camera(), {"rolling_shutter": {"speed": 5.0}},
                       np.random.default_rng(0))


def test_lidar_maps_label_against_each_view(truth):
    lidar = simulate_lidar(truth, camera(), {"sampling": "random", "density": 0.3,
                                            "outliers": {"fraction": 0.2}},
                           np.random.default_rng(0))
    gt_right = np.full((H, W), 4.5)
    maps = lidar_maps(lidar.points, truth, gt_right, TOL)
    for side, gt in (("left", truth), ("right", gt_right)):
        m = maps[f"lidar_{side}"][0].numpy()
        assert maps[f"lidar_{side}"].shape == (1, H, W)
        np.testing.assert_array_equal(maps[f"outliers_{side}"][0].numpy(),
                                      (m > 0) & (np.abs(m - gt) > TOL))
    assert "outliers_right" not in lidar_maps(lidar.points, truth)


def test_simulate_lidar_map_is_the_left_map_of_a_simulation(truth):
    lidar, wrong = simulate_lidar_map(truth, camera(), "realistic", np.random.default_rng(2),
                                      lines=32)
    points = simulate_lidar(truth, camera(), "realistic", np.random.default_rng(2), lines=32)
    maps = lidar_maps(points.points, truth, None, lidar_noise_spec("realistic").tolerance)
    np.testing.assert_array_equal(lidar, maps["lidar_left"][0].numpy())
    np.testing.assert_array_equal(wrong, maps["outliers_left"][0].numpy())
    assert lidar.dtype == np.float32 and wrong.dtype == np.bool_ and (lidar > 0).any()


# -- the spec ------------------------------------------------------------------------------------
def test_presets_and_spec_errors():
    assert NOISE_PRESETS.names() == ["clean", "kitti-like", "realistic", "synthia"]
    assert lidar_noise_spec("clean") == LidarNoiseSpec()
    assert lidar_noise_spec({"gaussian": {"sigma": 1.0}}).gaussian.sigma == 1.0
    synthia = lidar_noise_spec("synthia")
    assert synthia.sampling == "random" and synthia.density == 0.1 and synthia.gaussian.sigma > 0
    kitti = lidar_noise_spec("kitti-like")
    assert kitti.see_through.enabled and kitti.see_through.offset == KITTI_LIDAR_OFFSET
    realistic = lidar_noise_spec("realistic")  # kitti-like, less what needs scene labels
    assert realistic.see_through == kitti.see_through and realistic.gaussian == kitti.gaussian
    assert realistic.reflective.dropout == realistic.reflective.error == 0
    assert realistic.rolling_shutter.speed == 0 and realistic.outliers.fraction == 0.03
    assert (realistic.misalignment.rotation, realistic.misalignment.translation) == (0.3, 0.02)
    with pytest.raises(SpecError, match="unknown Lidar noise preset 'kitti'"):
        lidar_noise_spec("kitti")
    with pytest.raises(SpecError, match="noise.gaussian.sigam: unknown field"):
        lidar_noise_spec({"gaussian": {"sigam": 1.0}})
    with pytest.raises(SpecError, match="noise.reflective"):
        lidar_noise_spec({"reflective": {"dropout": 0.8, "error": 0.5}})
    assert LidarNoiseSpec.model_validate_json(kitti.model_dump_json()) == kitti
