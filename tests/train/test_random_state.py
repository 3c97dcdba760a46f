"""The Trainer's random numbers: it leaves the caller's generators alone, a seed fixes a
run, and a resumed run draws what the uninterrupted one drew (crops, augmentation, and
whatever a training step draws from torch's default generator, such as dropout)."""

from __future__ import annotations

import dataclasses
import random

import numpy as np
import pytest
import torch

from train_helpers import SIZE, assert_same_tensors, tiny_model

from lsn.data.synthetic import SyntheticScenes
from lsn.data.transforms import Compose, PhotometricAugment, RandomCrop
from lsn.training.trainer import Trainer, TrainOptions


@pytest.fixture(scope="module")
def scenes():
    """Three frames larger than the crop, with random crops and augmentation: every item
    draws random numbers, and an epoch ends in the middle of a 4-step run."""
    return SyntheticScenes(length=3, size=(SIZE[0] + 8, SIZE[1] + 16), max_disparity=12,
                           seed=3, transform=Compose([RandomCrop(SIZE), PhotometricAugment()]))


def trainer(scenes, out_dir=None, seed: int = 7, **options) -> Trainer:
    """A Trainer whose every step also draws from torch's default generator, as dropout
    would: the loss is scaled by a random factor in [1, 1.5)."""
    t = Trainer(tiny_model(), scenes, out_dir=out_dir, device="cpu", progress=False,
                options=TrainOptions(seed=seed, checkpoint_every=2, **options))
    loss = t.loss

    def drawing(*args, **kwargs):
        out = loss(*args, **kwargs)
        return dataclasses.replace(out, total=out.total * (1 + 0.5 * torch.rand(())))

    t.loss = drawing
    return t


def weights(t: Trainer) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in t.net.state_dict().items()}


def caller_states() -> tuple:
    return random.getstate(), np.random.get_state(), torch.get_rng_state()


def assert_same_states(a: tuple, b: tuple) -> None:
    assert a[0] == b[0], "Python's random state changed"
    assert all(np.array_equal(x, y) for x, y in zip(a[1], b[1])), "NumPy's global state changed"
    assert torch.equal(a[2], b[2]), "torch's CPU random state changed"


def test_fit_leaves_the_callers_random_state_alone(scenes):
    random.seed(1)
    np.random.seed(2)
    torch.manual_seed(3)
    before = caller_states()
    t = trainer(scenes, steps=2)
    assert_same_states(caller_states(), before)
    t.fit()
    assert_same_states(caller_states(), before)


def test_the_same_seed_gives_the_same_weights_and_another_seed_others(scenes):
    torch.manual_seed(0)
    a = trainer(scenes, steps=2)
    a.fit()
    torch.manual_seed(1)  # the caller's state plays no part
    b = trainer(scenes, steps=2)
    b.fit()
    assert_same_tensors(weights(a), weights(b), "two runs of seed 7")
    c = trainer(scenes, seed=8, steps=2)
    c.fit()
    assert any(not torch.equal(v, weights(c)[k]) for k, v in weights(a).items())


def test_a_resumed_run_ends_with_the_weights_of_an_uninterrupted_one(scenes, tmp_path):
    steps = 4  # a checkpoint at step 2, in the middle of the first 3-frame epoch
    uninterrupted = trainer(scenes, tmp_path / "a", steps=steps)
    expected = [r["loss"] for r in uninterrupted.fit()]
    first = trainer(scenes, tmp_path / "b", steps=steps)
    first.fit(2)
    del first
    torch.manual_seed(123)  # whatever the caller's state when the run resumes
    resumed = trainer(scenes, tmp_path / "b", steps=steps)
    assert resumed.step == 2
    losses = [r["loss"] for r in resumed.fit()]
    assert losses == expected[2:]
    assert_same_tensors(weights(resumed), weights(uninterrupted), "resumed against uninterrupted")
