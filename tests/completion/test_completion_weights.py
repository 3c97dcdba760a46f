"""The completion baselines' weights: the shipped S2D and SINet files (small safetensors that
load, give disparities in px, and say what they were fitted on), the factory's errors, round
trips; and the training options the shipped recipe uses (the scanner Lidar, real crops, the
learning-rate drops)."""

from __future__ import annotations

import json
import shutil

import pytest
import torch

import lsn.completion
from lsn.checkpoint import CheckpointError
from lsn.completion import create_completion
from lsn.completion import pretrained as weights
from lsn.errors import InputError, InputTypeError
from lsn.training.completion import (learning_rate, read_completion_checkpoint, real_crops,
                                     real_names, train_completion, training_frames)
from shared_data import needs_shared_data, require_shared_data


def plane(height=48, width=96, disparity=20.0):
    """An image and a Lidar map of a fronto-parallel plane at ``disparity`` px, a point on
    every 4th row and 2nd column (a 64-beam scan's density)."""
    g = torch.Generator().manual_seed(0)
    image = torch.rand(1, 3, height, width, generator=g)
    lidar = torch.zeros(1, 1, height, width)
    lidar[..., ::4, ::2] = disparity
    return image, lidar


@pytest.mark.parametrize("name", ["s2d", "sinet"])
def test_the_shipped_weights_load_and_give_disparities_in_px(name):
    path = weights.SHIPPED[name]
    assert path.is_file() and path.stat().st_size <= 5 * 2 ** 20
    net = create_completion(name, pretrained=True)
    assert not net.training
    assert isinstance(net, lsn.config.registries.COMPLETION.get(name).component)
    image, lidar = plane()
    with torch.no_grad():
        out = net(image, lidar)
    assert out.shape == (1, 1, 48, 96) and out.dtype == torch.float32
    middle = out[..., 8:-8, 16:-16]  # px, as the input: near the plane's 20 px
    assert 15.0 < float(middle.median()) < 25.0
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["format"] == weights.WEIGHTS_FORMAT and meta["spec"]["type"] == name
    assert "synthetic" in meta["fitted on"] and "tune" in meta["chosen on"]
    assert "KITTI ground truth" in meta["never on"] and meta["steps"] > 0


def test_missing_shipped_weights_name_the_file_and_the_command(tmp_path, monkeypatch):
    gone = tmp_path / "s2d.safetensors"
    monkeypatch.setitem(weights.SHIPPED, "s2d", gone)
    with pytest.raises(CheckpointError) as error:
        create_completion("s2d", pretrained=True)
    assert str(gone) in str(error.value) and "pretraining/completion/train.py" in str(error.value)
    with pytest.raises(CheckpointError, match="do not exist"):
        create_completion("s2d", pretrained=tmp_path / "other.safetensors")


def test_a_saved_file_round_trips_and_must_fit(tmp_path):
    torch.manual_seed(0)
    net = lsn.config.registries.COMPLETION.build({"type": "s2d", "width": 2}).eval()
    path = tmp_path / "tiny.safetensors"
    weights.save_completion_weights(path, net, {"type": "s2d", "width": 2}, steps=3)
    image, lidar = plane(16, 32)
    loaded = create_completion(None, pretrained=path)  # the spec stored with the file
    with torch.no_grad():
        assert torch.equal(loaded(image, lidar), net(image, lidar))
    assert json.loads(path.with_suffix(".json").read_text())["steps"] == 3
    with pytest.raises(CheckpointError, match="another network"):
        create_completion("s2d", pretrained=path)  # the default width is 16
    with pytest.raises(InputTypeError, match="pretrained"):
        create_completion("s2d", pretrained=3)
    path.with_suffix(".json").unlink()
    with pytest.raises(CheckpointError, match=r"tiny\.safetensors.*tiny\.json\) is missing"):
        create_completion(None, pretrained=path)
    assert not create_completion("sinet").training  # random weights, eval mode


def test_real_crops_hold_points_and_drop_some_of_them_as_inputs():
    image = torch.randint(0, 255, (3, 40, 80), dtype=torch.uint8)
    scan = torch.zeros(1, 40, 80)
    scan[:, 20::2, ::3] = 30.0  # a scan that reaches row 20 and below
    a = real_crops(0, 7, (image,), (scan,), (16, 32), 3, 0.5)
    b = real_crops(0, 7, (image,), (scan,), (16, 32), 3, 0.5)
    assert all(torch.equal(x, y) for x, y in zip(a, b))  # the seed and the step alone
    pictures, inputs, targets = a
    assert pictures.shape == (3, 3, 16, 32) and inputs.shape == targets.shape == (3, 1, 16, 32)
    assert float(pictures.max()) <= 1.0
    assert bool((targets > 0).any(dim=(1, 2, 3)).all())  # every crop holds points
    kept = inputs > 0
    assert torch.equal(inputs[kept], targets[kept])  # the input: a subset of the scan
    assert 0.3 < float(kept.sum() / (targets > 0).sum()) < 0.7
    with pytest.raises(InputError, match="no larger than the real frames"):
        real_crops(0, 0, (image,), (scan,), (48, 32), 1, 0.5)


def test_the_learning_rate_drops_a_fifth_at_each_listed_step():
    assert learning_rate(1e-3, 0, (10, 20)) == 1e-3
    assert learning_rate(1e-3, 10, (10, 20)) == pytest.approx(2e-4)
    assert learning_rate(1e-3, 25, (10, 20)) == pytest.approx(4e-5)


def test_the_scanner_lidar_is_a_scan_with_errors():
    left, lidar, gt = training_frames((64, 128), 0, 2, 64.0, 0.1, "scanner")
    points = lidar > 0
    assert 0.01 < float(points.float().mean()) < 0.1  # beams, not 10% at random
    assert not torch.equal(lidar[points], gt[points])  # range noise, outliers
    with pytest.raises(InputError, match="noise: expected None or a Lidar noise preset"):
        train_completion(lsn.config.registries.COMPLETION.build("sinet"), 1, noise="scaner")


def one_frame_drive(tmp_path, drive_name):
    """A KITTI raw folder under ``tmp_path`` holding one real frame of kitti_raw_train (with
    the day's calibration) as drive ``drive_name``; and kitti_raw_train itself."""
    root = require_shared_data("kitti_raw_train") / "kitti_raw_train"
    source = root / "2011_09_26"
    date = tmp_path / "2011_09_26"
    date.mkdir(parents=True)
    for calib in source.glob("calib_*.txt"):
        shutil.copy(calib, date)
    drive = source / "2011_09_26_drive_0009_sync"
    for sub in ("image_02/data", "image_03/data", "velodyne_points/data"):
        (date / drive_name / sub).mkdir(parents=True)
        first = sorted((drive / sub).iterdir())[0]
        shutil.copy(first, date / drive_name / sub / ("0000000000" + first.suffix))
    return tmp_path, root


@needs_shared_data("kitti_raw_train")
def test_a_validation_drive_is_refused_as_real_training_data(tmp_path):
    folder, root = one_frame_drive(tmp_path, "2011_09_26_drive_0013_sync")
    with pytest.raises(InputError, match="2011_09_26_drive_0013_sync.*never trains on them"):
        real_names(folder)
    assert len(real_names(root)) == 39


@needs_shared_data("kitti_raw_train")
def test_training_with_real_crops_reach_and_drops_resumes_only_the_same_recipe(tmp_path):
    folder, _ = one_frame_drive(tmp_path / "data", "2011_09_26_drive_0009_sync")
    options = {"size": (32, 64), "batch": 1, "frames": 1, "max_disparity": 32.0,
               "noise": "scanner", "real": folder, "real_batch": 1, "reach": 4,
               "lr_drops": (1,)}
    net = lsn.config.registries.COMPLETION.build({"type": "s2d", "width": 2})
    history: list[float] = []
    train_completion(net, 2, out=tmp_path / "run", history=history, **options)
    assert len(history) == 2 and all(h > 0 for h in history)
    kept = read_completion_checkpoint(tmp_path / "run" / "last.pt")["options"]
    assert kept["noise"] == "scanner" and kept["reach"] == 4 and kept["lr_drops"] == [1]
    assert kept["real"]["frames"] == 1 and str(folder) not in json.dumps(kept)  # no path
    with pytest.raises(InputError, match="other options .*reach: 4 there, 2 asked"):
        train_completion(lsn.config.registries.COMPLETION.build({"type": "s2d", "width": 2}), 3,
                         out=tmp_path / "run", **{**options, "reach": 2})
