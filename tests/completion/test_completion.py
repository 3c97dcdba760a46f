"""The depth-completion baselines (lsn.completion) and their supervised training
(lsn.training.completion)."""

from __future__ import annotations

import pytest
import torch
from torch.autograd import gradcheck

import lsn.completion  # noqa: F401  (registers the networks)
from lsn.checkpoint import CheckpointError
from lsn.completion import S2D, SINet
from lsn.completion.s2d import unpool
from lsn.training.completion import (CHECKPOINT, batch_of_step, build_completion,
                                     completion_loss, read_completion_checkpoint,
                                     train_completion, training_frames)
from lsn.errors import InputError
from lsn.config.registries import ALL, COMPLETION
from lsn.config.spec import SpecError

TINY = {"sinet": {"channels": 3, "kernels": (3, 3)}, "s2d": {"width": 2}}


def inputs(height=20, width=36, seed=0, dtype=torch.float32):
    g = torch.Generator().manual_seed(seed)
    image = torch.rand(2, 3, height, width, generator=g, dtype=dtype)
    points = torch.rand(2, 1, height, width, generator=g) < 0.2
    lidar = (1 + 40 * torch.rand(2, 1, height, width, generator=g, dtype=dtype)) * points
    return image, lidar


def tiny(name, **changes):
    torch.manual_seed(0)
    return COMPLETION.build({"type": name, **TINY[name], **changes}).eval()


def test_the_registry_lists_both_networks_with_their_specs():
    assert ALL["completion"] is COMPLETION and COMPLETION.group == "lsn.completion"
    assert {"sinet", "s2d"} <= set(COMPLETION.names())
    assert COMPLETION.get("sinet").component is SINet and COMPLETION.get("s2d").component is S2D


def test_spec_defaults_are_the_papers_and_the_constructors():
    sinet = COMPLETION.get("sinet").spec()
    assert sinet.channels == 16 and sinet.kernels == (11, 7, 5, 3, 3) and sinet.scale == 64.0
    s2d = COMPLETION.get("s2d").spec()
    assert s2d.width == 16 and s2d.blocks == (1, 1, 1, 1) and s2d.use_mask
    net = COMPLETION.build("sinet")
    assert [layer.conv.kernel_size for layer in net.layers] == [(k, k) for k in (11, 7, 5, 3, 3)]
    assert all(layer.stride == 1 for layer in net.layers)
    assert net.output.conv.kernel_size == (1, 1) and net.output.conv.out_channels == 1
    assert sum(p.numel() for p in net.parameters()) == 25585  # 5 sparse layers + the 1x1
    assert COMPLETION.build("s2d").stem[0][0].in_channels == 5
    assert COMPLETION.build({"type": "s2d", "use_mask": False}).stem[0][0].in_channels == 4


def test_bad_specs_fail_at_validation():
    with pytest.raises((SpecError, InputError, ValueError), match="odd kernel"):
        COMPLETION.build({"type": "sinet", "kernels": (4, 3)})
    with pytest.raises((SpecError, ValueError)):
        COMPLETION.build({"type": "s2d", "width": 1})
    with pytest.raises(Exception, match="did you mean 'sinet'"):
        COMPLETION.build("sinnet")


@pytest.mark.parametrize("name", ["sinet", "s2d"])
@pytest.mark.parametrize("size", [(20, 36), (16, 32), (33, 17)])
def test_the_output_is_one_dense_disparity_of_the_input_size(name, size):
    image, lidar = inputs(*size)
    with torch.no_grad():
        out = tiny(name)(image, lidar)
    assert out.shape == (2, 1, *size) and out.dtype == torch.float32
    assert bool(torch.isfinite(out).all())


def test_sinet_ignores_the_image_and_the_values_off_the_mask():
    net = tiny("sinet")
    image, lidar = inputs()
    mask = (lidar > 0).float()
    garbage = torch.where(mask > 0, lidar, torch.full_like(lidar, 1e4))
    with torch.no_grad():
        reference = net(image, lidar)
        assert torch.equal(net(None, lidar), reference)
        assert torch.equal(net(torch.rand_like(image), lidar), reference)
        assert torch.allclose(net(None, garbage, mask), reference, atol=1e-5)
        nan = torch.where(mask > 0, lidar, torch.full_like(lidar, float("nan")))
        assert torch.allclose(net(None, nan, mask), reference, atol=1e-5)


def test_sinet_without_any_point_gives_a_constant():
    net = tiny("sinet")
    with torch.no_grad():
        out = net(None, torch.zeros(1, 1, 12, 20))
    assert torch.allclose(out, out.flatten()[0].expand_as(out))


def test_s2d_uses_the_image_and_ignores_values_off_the_mask():
    net = tiny("s2d")
    image, lidar = inputs()
    mask = (lidar > 0).float()
    with torch.no_grad():
        reference = net(image, lidar)
        assert not torch.allclose(net(torch.rand_like(image), lidar), reference)
        assert torch.allclose(net(image, torch.where(mask > 0, lidar, 99.0), mask), reference)
    with pytest.raises(InputError, match="image: expected an image batch"):
        net(None, lidar)


def test_unpool_puts_each_value_at_the_top_left_of_its_cell():
    x = torch.arange(6.0).view(1, 1, 2, 3)
    out = unpool(x)
    assert out.shape == (1, 1, 4, 6)
    assert torch.equal(out[..., ::2, ::2], x) and float(out.sum()) == float(x.sum())


def test_bad_inputs_name_the_argument():
    net = tiny("s2d")
    image, lidar = inputs()
    with pytest.raises(InputError, match=r"lidar: expected shape \(B, 1, H, W\)"):
        net(image, lidar[:, 0])
    with pytest.raises(InputError, match=r"image: expected shape \(B, 3, H, W\)"):
        net(image[:, :2], lidar)
    with pytest.raises(InputError, match="image: expected batch and size"):
        net(image[..., :16], lidar)


@pytest.mark.parametrize("name", ["sinet", "s2d"])
def test_gradients_are_finite(name):
    net = tiny(name).train()
    image, lidar = inputs()
    image.requires_grad_(True)
    lidar.requires_grad_(True)
    out = net(image, lidar)
    out.abs().mean().backward()
    grads = [p.grad for p in net.parameters()]
    assert all(g is not None and bool(torch.isfinite(g).all()) for g in grads)
    assert any(float(g.abs().sum()) > 0 for g in grads)
    assert bool(torch.isfinite(lidar.grad).all()) and float(lidar.grad.abs().sum()) > 0
    if name == "s2d":
        assert bool(torch.isfinite(image.grad).all()) and float(image.grad.abs().sum()) > 0
    else:  # SINet sees the Lidar alone
        assert image.grad is None


@pytest.mark.parametrize("name", ["sinet", "s2d"])
def test_gradcheck_float64(name):
    """Gradients of the Lidar's values (the mask given, so that a perturbation of a 0
    does not add a point) and of the image, in float64 (batch norm in eval mode)."""
    net = tiny(name).double()
    image, lidar = inputs(8, 12, dtype=torch.float64)
    image, lidar = image[:1], lidar[:1]
    mask = (lidar > 0).double()
    image.requires_grad_(True)
    lidar.requires_grad_(True)

    def fn(i, d):
        return net(i, d, mask)

    assert gradcheck(fn, (image, lidar), eps=1e-6, atol=1e-5, rtol=1e-3, fast_mode=True)


def test_build_completion_is_seeded_and_leaves_the_callers_generator():
    before = torch.get_rng_state()
    a, b = build_completion("s2d", seed=3), build_completion("s2d", seed=3)
    c = build_completion("s2d", seed=4)
    assert torch.equal(torch.get_rng_state(), before)
    assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values()))
    assert not torch.equal(a.stem[0][0].weight, c.stem[0][0].weight)


def test_batches_depend_on_the_seed_and_the_step_alone():
    a, b = batch_of_step(0, 5, 10, 4), batch_of_step(0, 5, 10, 4)
    assert (a[0] == b[0]).all() and (a[1] == b[1]).all()
    assert ((0 <= a[0]) & (a[0] < 10)).all()
    assert any((batch_of_step(0, s, 10, 4)[0] != a[0]).any() for s in range(6, 9))


def test_the_loss_counts_only_pixels_with_a_truth():
    truth = torch.tensor([[[[0.0, 2.0, float("nan"), 4.0]]]])
    prediction = torch.tensor([[[[100.0, 3.0, 100.0, 4.0]]]])
    assert float(completion_loss(prediction, truth)) == pytest.approx(0.5)
    with pytest.raises(InputError, match="no"):
        completion_loss(prediction, torch.zeros_like(truth))


SMALL = {"size": (32, 64), "batch": 1, "frames": 1, "max_disparity": 16.0, "lr": 3e-3}


def test_the_frames_are_ten_percent_of_the_truth_at_random():
    left, lidar, gt = training_frames((32, 64), 0, 1, 16.0, 0.1)
    assert left.shape == (1, 3, 32, 64) and lidar.shape == gt.shape == (1, 1, 32, 64)
    points = lidar > 0
    assert float(points.float().mean()) == pytest.approx(0.1, abs=0.01)
    assert torch.equal(lidar[points], gt[points])  # noise-free: the true disparity
    assert float(gt.max()) < 16.0


@pytest.mark.parametrize("name", ["sinet", "s2d"])
def test_the_training_loss_decreases_on_a_tiny_synthetic_frame(name):
    net = build_completion({"type": name, **TINY[name]})
    history: list[float] = []
    train_completion(net, 30, history=history, **SMALL)
    assert len(history) == 30 and not net.training
    assert sum(history[-5:]) / 5 < 0.8 * sum(history[:5]) / 5


def test_a_resumed_training_ends_where_the_uninterrupted_one_does(tmp_path):
    whole = train_completion(build_completion({"type": "s2d", **TINY["s2d"]}), 4, **SMALL)
    part = build_completion({"type": "s2d", **TINY["s2d"]})
    train_completion(part, 2, out=tmp_path, **SMALL)
    assert read_completion_checkpoint(tmp_path / CHECKPOINT)["step"] == 2
    resumed = train_completion(build_completion({"type": "s2d", **TINY["s2d"]}), 4,
                               out=tmp_path, **SMALL)
    assert read_completion_checkpoint(tmp_path / CHECKPOINT)["step"] == 4
    for (k, a), b in zip(whole.state_dict().items(), resumed.state_dict().values()):
        assert torch.allclose(a.double(), b.double(), atol=1e-6), k
    with pytest.raises(InputError, match="holds 4 steps, more than the 3 asked"):
        train_completion(build_completion({"type": "s2d", **TINY["s2d"]}), 3, out=tmp_path,
                         **SMALL)
    with pytest.raises(InputError, match="other options .*lr: 0.003 there, 0.001 asked"):
        train_completion(build_completion({"type": "s2d", **TINY["s2d"]}), 4, out=tmp_path,
                         **{**SMALL, "lr": 1e-3})
    with pytest.raises(CheckpointError, match="does not fit"):
        train_completion(build_completion({"type": "s2d", "width": 4}), 4, out=tmp_path,
                         **SMALL)


def test_a_foreign_file_is_no_completion_checkpoint(tmp_path):
    path = tmp_path / "x.pt"
    torch.save({"format": "lsn-checkpoint-2"}, path)
    with pytest.raises(CheckpointError, match="not a completion network's training checkpoint"):
        read_completion_checkpoint(path)
