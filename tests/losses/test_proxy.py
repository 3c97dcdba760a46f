"""The proxy term (Tonioni et al. 2017): values, confidence threshold, gradients, errors, its
place in the total loss, the Trainer's wiring and the ClassicalProxy transform."""

import inspect

import numpy as np
import pytest
import torch
from scipy import ndimage

import lsn
from lsn.data.sample import check_sample, collate
from lsn.data.transforms import ClassicalProxy, Compose, RandomCrop
from lsn.losses import LidarStereoNetLoss, ProxyLoss, proxy_loss


def tiny():
    d = torch.tensor([[[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]]])
    proxy = torch.tensor([[[[2.0, 0.0, 1.0], [4.5, 5.0, 9.0]]]])
    confidence = torch.tensor([[[[0.9, 1.0, 0.6], [0.5, 0.2, 0.49]]]])
    return d, proxy, confidence


def test_zero_when_the_prediction_is_the_proxy():
    _, proxy, confidence = tiny()
    assert float(proxy_loss(proxy.clone(), proxy, confidence)) == 0.0


def test_the_hand_computed_mean():
    d, proxy, confidence = tiny()
    # selected: labelled (proxy > 0) and confidence >= 0.5: (0,0) |1-2| = 1, (0,2) |3-1| = 2,
    # (1,0) |4-4.5| = 0.5; (0,1) has no label, (1,1) and (1,2) are below 0.5
    assert float(proxy_loss(d, proxy, confidence)) == pytest.approx(3.5 / 3)
    assert float(ProxyLoss()(d, proxy, confidence)) == pytest.approx(3.5 / 3)
    # weighted by the confidence, still divided by the count (Tonioni et al.)
    weighted = (0.9 * 1 + 0.6 * 2 + 0.5 * 0.5) / 3
    assert float(proxy_loss(d, proxy, confidence, weighted=True)) == pytest.approx(weighted)
    # no confidence: every label counts, |1-2|, |3-1|, |4-4.5|, |5-5|, |6-9|
    assert float(proxy_loss(d, proxy)) == pytest.approx(6.5 / 5)


def test_ignores_low_confidence_pixels():
    d, proxy, confidence = tiny()
    wild = d.clone()
    wild[..., 1, 1:] = 1000.0  # only the pixels below min_confidence change
    assert torch.equal(proxy_loss(wild, proxy, confidence), proxy_loss(d, proxy, confidence))
    assert float(proxy_loss(d, proxy, confidence, min_confidence=0.95)) == 0.0
    assert float(ProxyLoss(min_confidence=0.0)(d, proxy, confidence)) == pytest.approx(6.5 / 5)


def test_no_selected_pixel_gives_zero_and_a_finite_gradient():
    d = torch.rand(1, 1, 4, 5, requires_grad=True)
    value = proxy_loss(d, torch.zeros(1, 1, 4, 5), torch.ones(1, 1, 4, 5))
    value.backward()
    assert float(value.detach()) == 0.0 and torch.equal(d.grad, torch.zeros_like(d))


def test_gradcheck():
    g = torch.Generator().manual_seed(0)
    d = (torch.rand(2, 1, 5, 7, generator=g, dtype=torch.float64) * 10).requires_grad_()
    proxy = torch.rand(2, 1, 5, 7, generator=g, dtype=torch.float64) * 10
    proxy[proxy < 2] = 0
    confidence = torch.rand(2, 1, 5, 7, generator=g, dtype=torch.float64)
    for weighted in (False, True):
        assert torch.autograd.gradcheck(
            lambda x: proxy_loss(x, proxy, confidence, weighted=weighted), (d,))


def test_errors_name_the_argument():
    d, proxy, confidence = tiny()
    with pytest.raises(ValueError, match="^proxy: expected batch and size"):
        proxy_loss(d, proxy[..., :2])
    with pytest.raises(ValueError, match="^confidence: expected batch and size"):
        proxy_loss(d, proxy, confidence[..., :2])
    with pytest.raises(ValueError, match=r"^proxy: expected shape \(B, 1, H, W\)"):
        proxy_loss(d, proxy[0])
    with pytest.raises(TypeError, match="^proxy: expected a floating-point"):
        proxy_loss(d, proxy.long())
    with pytest.raises(TypeError, match="^confidence: expected a floating-point"):
        proxy_loss(d, proxy, confidence > 0.5)
    with pytest.raises(TypeError, match="^disparity: expected a floating-point"):
        proxy_loss(d.long(), proxy)
    with pytest.raises(lsn.SpecError, match="min_confidence"):
        lsn.build_loss({"type": "proxy", "min_confidence": 1.5})


def test_the_spec_defaults_are_the_constructor_defaults():
    spec = lsn.LOSSES.get("proxy").spec()
    assert (spec.min_confidence, spec.weighted) == (0.5, False)
    params = inspect.signature(ProxyLoss).parameters
    assert {k: v.default for k, v in params.items()} == {"min_confidence": 0.5,
                                                         "weighted": False}


# -- in the total loss -----------------------------------------------------------------------
def proxy_maps(pair, seed=0):
    g = torch.Generator().manual_seed(seed)
    noise = torch.randn(pair.disparity.shape, generator=g, dtype=pair.disparity.dtype)
    proxy = (pair.disparity + noise).clamp_min(0) * (torch.rand(
        pair.disparity.shape, generator=g, dtype=pair.disparity.dtype) < 0.7)
    confidence = torch.rand(pair.disparity.shape, generator=g, dtype=pair.disparity.dtype)
    return proxy, confidence


def test_off_in_the_papers_loss():
    loss = lsn.build_loss("lidarstereonet")
    assert "proxy" not in loss.terms and "proxy" not in loss.weights
    spec = lsn.build.loss_spec("lidarstereonet")
    assert spec.proxy is None and spec.mu_proxy == 1.0


def test_total_with_proxy_differs_from_off_by_mu_proxy_times_the_term(pair):
    d = (pair.disparity + 0.3).requires_grad_()
    proxy_l, conf_l = proxy_maps(pair, 0)
    proxy_r, conf_r = proxy_maps(pair, 1)
    off = LidarStereoNetLoss()
    on = LidarStereoNetLoss(proxy={"type": "proxy", "min_confidence": 0.3}, mu_proxy=0.7)
    kwargs = dict(lidar_left=pair.disparity, lidar_right=pair.disparity,
                  segments_left=pair.segments, segments_right=pair.segments)
    maps = dict(proxy_left=proxy_l, proxy_right=proxy_r, proxy_confidence_left=conf_l,
                proxy_confidence_right=conf_r)
    a = off(pair.left, pair.right, d, d, **kwargs, **maps)  # ignored when off
    b = on(pair.left, pair.right, d, d, **kwargs, **maps)
    term = (proxy_loss(d, proxy_l, conf_l, min_confidence=0.3)
            + proxy_loss(d, proxy_r, conf_r, min_confidence=0.3)) / 2
    assert float(b.terms["proxy"]) == pytest.approx(float(term.detach()))
    assert float((b.total - a.total).detach()) == pytest.approx(0.7 * float(term.detach()))
    assert {k: float(v) for k, v in a.terms.items()} == {
        k: float(v) for k, v in b.terms.items() if k != "proxy"}
    # a view without proxy maps contributes 0 and still counts as a view
    c = on(pair.left, pair.right, d, d, **kwargs, proxy_left=proxy_l,
           proxy_confidence_left=conf_l)
    assert float(c.terms["proxy"]) == pytest.approx(
        float(proxy_loss(d, proxy_l, conf_l, min_confidence=0.3).detach()) / 2)
    b.total.backward()
    assert torch.isfinite(d.grad).all()


def test_total_loss_checks_the_proxy_maps(pair):
    d = pair.disparity
    loss = LidarStereoNetLoss(proxy="proxy")
    with pytest.raises(ValueError, match=r"^proxy_right: expected shape \(B, 1, H, W\)"):
        loss(pair.left, pair.right, d, d, proxy_right=d[:, 0])
    with pytest.raises(ValueError, match="^proxy_confidence_left: expected batch and size"):
        loss(pair.left, pair.right, d, d, proxy_left=d, proxy_confidence_left=d[..., :-1])


def test_the_trainer_passes_the_proxy_maps():
    from lsn.training.trainer import Trainer
    from model_tiny import H, W, pair, tiny_spec

    t = Trainer(tiny_spec(loss={"type": "lidarstereonet", "plane": None, "proxy": "proxy"}),
                [], device="cpu", progress=False)
    left, right, lidar_left, lidar_right = pair()
    keys = ("proxy_left", "proxy_right", "proxy_confidence_left", "proxy_confidence_right")
    batch = {"left": left, "right": right, "lidar_left": lidar_left, "lidar_right": lidar_right,
             **{key: torch.rand(1, 1, H, W) for key in keys}}
    loss, received = t.loss, {}

    def recording(*args, **kwargs):
        received.update(kwargs)
        return loss(*args, **kwargs)

    t.loss = recording
    result = t.train_step(batch)
    assert all(received[key] is batch[key] for key in keys)
    assert result.record["proxy"] > 0


# -- the transform ---------------------------------------------------------------------------
def textured_sample(h=48, w=128, k=6, seed=0):
    rng = np.random.default_rng(seed)
    base = ndimage.gaussian_filter(rng.random((h, w + k, 3)), (1, 1, 0))
    base = ((base - base.min()) / (base.max() - base.min())).astype(np.float32)
    left = torch.from_numpy(base[:, :w].transpose(2, 0, 1).copy())
    right = torch.from_numpy(base[:, k:w + k].transpose(2, 0, 1).copy())
    return {"left": left, "right": right, "lidar_left": torch.zeros(1, h, w),
            "lidar_right": torch.zeros(1, h, w), "focal": 700.0, "baseline": 0.5,
            "name": f"shifted-{k}"}


def test_classical_proxy_adds_both_views():
    sample = textured_sample(k=6)
    out = ClassicalProxy(max_disparity=32)(sample)
    assert set(out) - set(sample) == {"proxy_left", "proxy_right", "proxy_confidence_left",
                                      "proxy_confidence_right"}
    check_sample(out)
    for side in ("left", "right"):
        proxy, conf = out[f"proxy_{side}"], out[f"proxy_confidence_{side}"]
        assert proxy.shape == conf.shape == (1, 48, 128)
        assert proxy.dtype == conf.dtype == torch.float32
        valid = proxy > 0
        assert valid.float().mean() > 0.7
        assert (proxy[valid] - 6).abs().median() < 0.25
        assert (conf[~valid] == 0).all() and conf.max() <= 1 and conf[valid].min() > 0
    batch = collate([out, ClassicalProxy(32)(textured_sample(seed=1))])
    assert batch["proxy_right"].shape == (2, 1, 48, 128)
    loss = lsn.build_loss({"type": "proxy"})
    assert float(loss(torch.full((1, 1, 48, 128), 6.0), out["proxy_left"][None],
                      out["proxy_confidence_left"][None])) < 0.25


def test_classical_proxy_then_crop_and_a_custom_matcher():
    sample = textured_sample(k=4)
    transform = Compose([ClassicalProxy(16, matcher={"type": "sgbm", "block_size": 3}),
                         RandomCrop((32, 64), generator=torch.Generator().manual_seed(0))])
    out = check_sample(transform(sample))
    assert out["proxy_confidence_left"].shape == (1, 32, 64)
    assert "block_size=3" in repr(transform)
    with pytest.raises(ValueError, match="^max_disparity: expected a positive"):
        ClassicalProxy(max_disparity=-1)
    with pytest.raises(ValueError, match=r"^max_disparity: .*width \(128 px\)"):
        ClassicalProxy(max_disparity=200)(sample)


def test_census_sgm_proxies_are_guided_by_the_sample_lidar():
    """With census-sgm as the matcher, the proxies are its two views from one aggregation,
    its cost guided by the sample's left Lidar (an empty scan: no guidance)."""
    from lsn.classical.census_sgm import CensusSGM
    from lsn.io import to_uint8

    sample = textured_sample(k=6)
    lidar = torch.zeros(1, 48, 128)
    lidar[0, ::3, ::4] = 9.0  # hints that disagree with the images' 6 px
    images = [to_uint8(sample[k]) for k in ("left", "right")]
    transform = ClassicalProxy(32, "census-sgm")
    guided = transform({**sample, "lidar_left": lidar})
    want = CensusSGM().pair(*images, 32, lidar[0].numpy())
    for side, view in zip(("left", "right"), want):
        np.testing.assert_array_equal(guided[f"proxy_{side}"][0].numpy(), view.disparity)
    plain = transform(sample)  # its lidar_left is empty
    np.testing.assert_array_equal(plain["proxy_left"][0].numpy(),
                                  CensusSGM().pair(*images, 32)[0].disparity)
    assert not torch.equal(plain["proxy_left"], guided["proxy_left"])


def test_a_run_spec_names_the_proxies_matcher():
    from lsn.classical.census_sgm import CensusSGM
    from lsn.training.run_spec import DataSpec

    spec = DataSpec(proxy=32, proxy_matcher={"type": "census-sgm", "paths": 8},
                    args={"length": 1, "size": [32, 64]}, superpixels=None, crop=None,
                    augment=False)
    proxy = spec.build().transform.transforms[0]
    assert isinstance(proxy.matcher, CensusSGM) and proxy.matcher.spec.paths == 8
    default = DataSpec(proxy=32, args={"length": 1, "size": [32, 64]})
    assert isinstance(default.build().transform.transforms[0].matcher, lsn.classical.SGBM)
    with pytest.raises(Exception, match="unknown classical matcher 'census-sgn'.*did you mean "
                                        "'census-sgm'"):
        DataSpec(proxy=32, proxy_matcher="census-sgn")
