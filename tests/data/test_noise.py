"""lsn.data.noise: the whole simulated Lidar, its presets and its spec."""

import math

import numpy as np
import pytest
from lidar_scene import TOL, H, W, assert_labels_are_the_truth, camera, scene_masks, scene_truth

from lsn.data.kitti_constants import KITTI_LIDAR_OFFSET
from lsn.data.lidar_beams import random_pattern, sample_lidar
from lsn.data.lidar_errors import misalign
from lsn.data.noise import (ERROR_MODELS, NOISE_PRESETS, LidarNoiseSpec, lidar_maps,
                            lidar_noise_spec, simulate_lidar, simulate_lidar_map)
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
                                  "misalignment", "gaussian", "outliers", "range_noise",
                                  "mixed_pixels"])
def test_each_group_alone_labels_what_it_breaks(truth, name):
    groups = {"see_through": {"enabled": True, "offset": KITTI_LIDAR_OFFSET},
              "reflective": {"dropout": 0.3, "error": 0.5},
              "rolling_shutter": {"speed": 200.0, "moving": 1.0},  # a narrow view
              "misalignment": {"rotation": 0.5, "translation": 0.05},
              "gaussian": {"sigma": 2.0}, "outliers": {"fraction": 0.1},
              "range_noise": {"sigma": 0.5}, "mixed_pixels": {"probability": 1.0}}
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
    assert NOISE_PRESETS.names() == ["clean", "kitti-like", "realistic", "scanner",
                                    "scanner-edges", "scanner-misaligned", "scanner-outliers",
                                    "synthia"]
    # the scanner's variants (the error-model family of the learned merge) differ from it in
    # the one group their name says
    base = lidar_noise_spec("scanner").model_dump()
    for name, group in (("scanner-outliers", "outliers"), ("scanner-misaligned", "misalignment"),
                        ("scanner-edges", "mixed_pixels")):
        variant = lidar_noise_spec(name).model_dump()
        assert variant[group] != base[group]
        assert {k for k in base if variant[k] != base[k]} <= {group, "range_noise"}, name
    assert lidar_noise_spec("scanner-outliers").outliers.fraction == 0.15
    assert set(ERROR_MODELS) <= set(NOISE_PRESETS.names()) and "kitti-like" not in ERROR_MODELS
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


# -- the misalignment of a rig, per sequence ----------------------------------------------------
def _every_pixel(spec):
    """A spec sampling every pixel (the same points whatever the generator): only the
    misalignment differs between frames."""
    return LidarNoiseSpec(sampling="random", density=1.0, misalignment=spec)


def test_a_rig_seed_is_one_misalignment_for_every_frame(truth):
    spec = _every_pixel({"rotation": 0.5, "translation": 0.05, "per": "sequence"})

    def frame(seed, rig):
        return simulate_lidar(truth, camera(), spec, np.random.default_rng(seed), rig=rig)

    a, b = frame(0, np.random.default_rng(7)), frame(1, np.random.default_rng(7))
    np.testing.assert_array_equal(a.points.u, b.points.u)  # two frames, one rig: one error
    np.testing.assert_array_equal(a.points.disparity, b.points.disparity)
    other = frame(0, np.random.default_rng(8))
    assert not np.allclose(a.points.u[:100], other.points.u[:100])  # another rig
    rig = np.random.default_rng(7)  # one generator for the whole sequence: read, not consumed
    c, d = frame(2, rig), frame(3, rig)
    np.testing.assert_array_equal(c.points.u, a.points.u)
    np.testing.assert_array_equal(d.points.disparity, a.points.disparity)
    # the error is the rig's: a rotation of 0.5 deg and a shift of 5 cm, drawn from it
    direction = np.random.default_rng(7).standard_normal(3)
    shift = np.random.default_rng(7)
    shift.standard_normal(3)
    shift = shift.standard_normal(3)
    points = sample_lidar(truth, camera(), random_pattern(truth.shape, 1.0,
                                                          np.random.default_rng(0)))
    expected, _ = misalign(points, truth, camera(),
                           math.radians(0.5) * (direction / np.linalg.norm(direction)),
                           0.05 * (shift / np.linalg.norm(shift)))
    np.testing.assert_array_equal(a.points.u, expected.u)
    assert a.wrong.any()
    assert_labels_are_the_truth(a.points, a.wrong, truth)
    maps = [simulate_lidar_map(truth, camera(), spec, np.random.default_rng(seed),
                               rig=np.random.default_rng(7)) for seed in (5, 6)]
    np.testing.assert_array_equal(maps[0][0], maps[1][0])  # the map API takes the rig too
    np.testing.assert_array_equal(maps[0][1], maps[1][1])


def test_per_frame_misalignment_is_todays(truth):
    spec = _every_pixel({"rotation": 0.5, "translation": 0.05})
    assert spec.misalignment.per == "frame"
    a = simulate_lidar(truth, camera(), spec, np.random.default_rng(0))
    b = simulate_lidar(truth, camera(), spec, np.random.default_rng(1),
                       rig=np.random.default_rng(7))  # a rig is ignored per frame
    assert not np.allclose(a.points.u[:100], b.points.u[:100])  # a new error every frame
    rng = np.random.default_rng(0)  # drawn from the frame's generator after the sampling
    points = sample_lidar(truth, camera(), random_pattern(truth.shape, 1.0, rng))
    direction = rng.standard_normal(3)
    rotation = math.radians(0.5) * (direction / np.linalg.norm(direction))
    shift = rng.standard_normal(3)
    expected, wrong = misalign(points, truth, camera(), rotation,
                               0.05 * (shift / np.linalg.norm(shift)))
    np.testing.assert_array_equal(a.points.u, expected.u)
    np.testing.assert_array_equal(a.points.disparity, expected.disparity)
    np.testing.assert_array_equal(a.wrong, wrong)


def test_a_sequence_misalignment_needs_its_rig(truth):
    spec = {"misalignment": {"rotation": 0.3, "per": "sequence"}}
    with pytest.raises(ValueError, match="rig: the spec's misalignment is per sequence"):
        simulate_lidar(truth, camera(), spec, np.random.default_rng(0))
    with pytest.raises(ValueError, match="rig"):
        simulate_lidar_map(truth, camera(), "scanner", np.random.default_rng(0))
    with pytest.raises(TypeError, match="rig: expected a numpy.random.Generator, got int"):
        simulate_lidar(truth, camera(), spec, np.random.default_rng(0), rig=7)
    with pytest.raises(SpecError, match="noise.misalignment.per"):
        lidar_noise_spec({"misalignment": {"per": "drive"}})
    off = {"misalignment": {"per": "sequence"}}  # no misalignment: no rig needed
    assert not simulate_lidar(truth, camera(), off, np.random.default_rng(0)).wrong.any()


def test_scanner_preset_validates_and_simulates(truth):
    spec = lidar_noise_spec("scanner")
    assert LidarNoiseSpec.model_validate_json(spec.model_dump_json()) == spec
    assert spec.see_through.enabled and spec.see_through.offset == KITTI_LIDAR_OFFSET
    assert spec.misalignment.per == "sequence" and spec.misalignment.rotation > 0
    assert spec.range_noise.sigma == 0.02 and spec.mixed_pixels.probability > 0
    assert spec.outliers.fraction > 0 and spec.gaussian.sigma == 0
    assert spec.reflective.dropout == spec.reflective.error == spec.rolling_shutter.speed == 0
    rig = np.random.default_rng(3)
    lidar = simulate_lidar(truth, camera(), spec, np.random.default_rng(0), lines=32, rig=rig)
    assert len(lidar.points) > 0 and 0 < lidar.wrong.mean() < 0.5
    assert_labels_are_the_truth(lidar.points, lidar.wrong, truth)
    again = simulate_lidar(truth, camera(), spec, np.random.default_rng(0), lines=32, rig=rig)
    np.testing.assert_array_equal(lidar.points.disparity, again.points.disparity)
    with pytest.raises(SpecError, match="noise.mixed_pixels.min_jump"):
        lidar_noise_spec({"mixed_pixels": {"min_jump": 0.0}})
    with pytest.raises(SpecError, match="noise.range_noise.sigma"):
        lidar_noise_spec({"range_noise": {"sigma": -0.01}})


def test_simulate_lidar_transform_is_one_sequence(truth):
    """SimulateLidar with the scanner preset: every frame shares the dataset's rig, so two
    frames of one truth differ only by the per-frame draws, not by the misalignment."""
    import torch

    from lsn.data.transforms import SimulateLidar

    spec = lidar_noise_spec("scanner").model_copy(deep=True)
    spec.range_noise.sigma, spec.mixed_pixels.probability, spec.outliers.fraction = 0, 0, 0
    spec.see_through.enabled = False  # only the misalignment is left: frames agree exactly
    focal = camera().focal
    sample = {"gt_left": torch.from_numpy(truth)[None], "focal": focal,
              "baseline": camera().baseline, "left": torch.zeros(3, H, W)}
    first = SimulateLidar(spec, seed=3)({**sample, "name": "a"})
    second = SimulateLidar(spec, seed=3)({**sample, "name": "b"})
    other = SimulateLidar(spec, seed=4)({**sample, "name": "a"})
    both = (first["lidar_left"] > 0) & (second["lidar_left"] > 0)
    assert both.sum() > 50
    ratio = (first["lidar_left"][both] - second["lidar_left"][both]).abs().max()
    assert float(ratio) < 1e-4  # same rig: the same shift wherever both frames have a point
    again = (first["lidar_left"] > 0) & (other["lidar_left"] > 0)
    assert float((first["lidar_left"][again] - other["lidar_left"][again]).abs().max()) > 0.05
