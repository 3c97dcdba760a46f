"""Interleave (lsn.data.interleave) and the run spec's data.mix / data.proxy."""

from __future__ import annotations

import pytest
import torch

from lsn.data import Interleave
from lsn.data.synthetic import SyntheticScenes
from lsn.random_state import item_generator
from lsn.training.run_spec import run_spec


def scenes(length, seed):
    return SyntheticScenes(length=length, size=(32, 96), max_disparity=8, seed=seed)


def test_items_come_from_each_part_in_turn_by_weight():
    a, b = scenes(3, 1), scenes(2, 2)
    mix = Interleave([a, b], weights=[2, 1])
    assert len(mix) == 6  # 2 cycles of 3 for a's 3 items at weight 2 (rounded up)
    assert [mix.source(i) for i in range(6)] == [(0, 0), (0, 1), (1, 0), (0, 2), (0, 0),
                                                 (1, 1)]
    assert torch.equal(mix[2]["left"], b[0]["left"])
    assert torch.equal(mix[3]["left"], a[2]["left"])


def test_bad_parts_and_weights_are_named():
    with pytest.raises(ValueError, match="parts: expected at least one"):
        Interleave([])
    with pytest.raises(ValueError, match=r"weights: expected 2 positive integers"):
        Interleave([scenes(1, 1), scenes(1, 2)], weights=[1])
    with pytest.raises(ValueError, match=r"weights: expected 2 positive integers"):
        Interleave([scenes(1, 1), scenes(1, 2)], weights=[1, 0])


def test_a_run_spec_mixes_datasets_and_adds_proxy_labels():
    spec = run_spec({"data": {
        "dataset": "synthetic", "args": {"length": 4, "size": [48, 128], "max_disparity": 12},
        "mix": [{"dataset": "synthetic", "weight": 2,
                 "args": {"length": 4, "size": [48, 128], "max_disparity": 12, "seed": 5}}],
        "proxy": 32, "crop": [32, 96], "superpixels": 20}})
    data = spec.data.build()
    assert isinstance(data, Interleave) and data.weights == [1, 2]
    with item_generator(0):  # the crop's draws (outside a Trainer, no item seed is set)
        sample = data[1]
    assert sample["left"].shape == (3, 32, 96)
    for key in ("proxy_left", "proxy_right", "proxy_confidence_left", "proxy_confidence_right"):
        assert sample[key].shape == (1, 32, 96)
    assert (sample["proxy_left"] > 0).float().mean() > 0.3  # SGBM found most of the frame
    with pytest.raises(Exception, match="mix.0.dataset"):
        run_spec({"data": {"mix": [{"dataset": "synthtic"}]}})
