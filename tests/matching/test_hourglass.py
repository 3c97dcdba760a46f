"""Matching: the cost volume against a loop, 3D layers against PyTorch's, soft-argmin, the head."""

import pytest
import torch
import torch.nn.functional as F

from lsn.matching import HourglassHead, concat_volume, disparity_regression
from lsn.matching.cost_volume import concat_volume_conv
from lsn.matching.hourglass import HourglassSpec
from lsn.matching.layers import Conv3d, ConvBN3d, ConvTranspose3d


def n_params(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


# -- cost volume ------------------------------------------------------------------------------
def volume_loop(ref, other, planes, view, extra=None):
    """The released code's construction: a Python loop over planes into a zeroed volume,
    returned as (B, 2C + E, h, w, D)."""
    b, c, h, w = ref.shape
    e = 0 if extra is None else extra.shape[1]
    vol = torch.zeros(b, 2 * c + e, h, w, planes, dtype=ref.dtype)
    for d in range(min(planes, w)):
        if view == "left":
            vol[:, :c, :, d:, d] = ref[..., d:]
            vol[:, c:2 * c, :, d:, d] = other[..., :w - d]
        else:
            vol[:, :c, :, :w - d, d] = ref[..., :w - d]
            vol[:, c:2 * c, :, :w - d, d] = other[..., d:]
    if extra is not None:
        vol[:, 2 * c:] = extra
    return vol


@pytest.mark.parametrize("view", ["left", "right"])
@pytest.mark.parametrize("planes", [1, 4, 9])  # 9 > w: planes past the width are all zero
def test_concat_volume_equals_loop(view, planes):
    g = torch.Generator().manual_seed(planes)
    ref, other = torch.randn(2, 3, 2, 7, generator=g), torch.randn(2, 3, 2, 7, generator=g)
    extra = torch.randn(2, 1, 2, 7, planes, generator=g)
    for e in (None, extra):
        got = concat_volume(ref, other, planes, view, e)
        want = volume_loop(ref, other, planes, view, e)
        assert got.shape == want.shape == (2, 6 + (e is not None), 2, 7, planes)
        torch.testing.assert_close(got, want, rtol=0, atol=0)
    # channels-last in memory: stored as (B, h, w, D, C)
    assert got.permute(0, 2, 3, 4, 1).is_contiguous()
    if planes == 9:
        assert got[:, :6, ..., 7:].abs().max() == 0  # both feature halves


def test_concat_volume_gradients_equal_loop():
    ref = torch.randn(1, 2, 3, 6, dtype=torch.float64, requires_grad=True)
    other = torch.randn(1, 2, 3, 6, dtype=torch.float64, requires_grad=True)
    weights = torch.randn(1, 4, 3, 6, 4, dtype=torch.float64)
    grads = []
    for build in (concat_volume, volume_loop):
        (build(ref, other, 4, "left") * weights).sum().backward()
        grads.append((ref.grad.clone(), other.grad.clone()))
        ref.grad = other.grad = None
    torch.testing.assert_close(grads[0], grads[1])


@pytest.mark.parametrize("view", ["left", "right"])
@pytest.mark.parametrize("h, w, planes, extra", [(3, 7, 4, 0), (2, 5, 9, 1), (4, 12, 6, 2),
                                                 (1, 3, 1, 0), (3, 1, 3, 1), (2, 2, 2, 0)])
def test_volume_free_first_convolution_equals_convolving_the_volume(view, h, w, planes, extra):
    g = torch.Generator().manual_seed(h * 100 + w * 10 + planes)
    ref, other = (torch.randn(2, 3, h, w, generator=g, dtype=torch.float64) for _ in range(2))
    e = torch.randn(2, extra, h, w, planes, generator=g, dtype=torch.float64) if extra else None
    weight = torch.randn(5, 6 + extra, 3, 3, 3, generator=g, dtype=torch.float64)
    bias = torch.randn(5, generator=g, dtype=torch.float64)
    conv = Conv3d(6 + extra, 5, 3, 1, 1).double()
    want = conv.conv(volume_loop(ref, other, planes, view, e), weight, bias)
    got = concat_volume_conv(ref, other, weight, planes, view, e, bias)
    assert got.shape == want.shape == (2, 5, h, w, planes)
    torch.testing.assert_close(got, want, rtol=1e-12, atol=1e-12)
    assert got.permute(0, 2, 3, 4, 1).is_contiguous()  # the volume's channels-last layout


@pytest.mark.parametrize("view", ["left", "right"])
def test_volume_free_first_convolution_gradcheck(view):
    g = torch.Generator().manual_seed(3)
    args = [torch.randn(1, 2, 2, 5, generator=g, dtype=torch.float64, requires_grad=True),
            torch.randn(1, 2, 2, 5, generator=g, dtype=torch.float64, requires_grad=True),
            torch.randn(3, 5, 3, 3, 3, generator=g, dtype=torch.float64, requires_grad=True)]
    extra = torch.randn(1, 1, 2, 5, 3, generator=g, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(
        lambda r, o, w, e: concat_volume_conv(r, o, w, 3, view, e), (*args, extra))


@pytest.mark.parametrize("guidance", ["none", "hint_plane"])
@pytest.mark.parametrize("training", [False, True])
def test_head_equals_the_head_convolving_the_built_volume(monkeypatch, guidance, training):
    import copy

    import lsn.matching.hourglass as hourglass

    torch.manual_seed(0)
    head = HourglassHead(max_disparity=16, channels=4, hourglasses=2, guidance=guidance,
                         in_channels=3).double().train(training)
    built = copy.deepcopy(head)
    g = torch.Generator().manual_seed(1)
    lidar = torch.rand(2, 1, 16, 32, generator=g, dtype=torch.float64) * 12
    lidar = lidar * (torch.rand(lidar.shape, generator=g) < 0.1)
    results = []
    for net, patch in ((head, False), (built, True)):
        if patch:  # the released code's way: build the volume, then convolve it
            monkeypatch.setattr(hourglass, "concat_volume_conv", lambda r, o, w, p, v, e, b:
                                F.conv3d(concat_volume(r, o, p, v, e), w.permute(0, 1, 3, 4, 2),
                                         b, padding=1))
        ref = torch.randn(2, 3, 4, 8, generator=torch.Generator().manual_seed(2),
                          dtype=torch.float64, requires_grad=True)
        other = torch.randn(2, 3, 4, 8, generator=torch.Generator().manual_seed(3),
                            dtype=torch.float64)
        outs = net(ref, other, view="right", lidar=lidar)
        sum(o.square().sum() for o in outs).backward()
        results.append((outs, ref.grad, [m.running_mean for m in net.modules()
                                         if isinstance(m, torch.nn.BatchNorm3d)]))
    (fast, grad_fast, stats_fast), (slow, grad_slow, stats_slow) = results
    assert len(fast) == (2 if training else 1)
    for a, b in zip((*fast, grad_fast, *stats_fast), (*slow, grad_slow, *stats_slow)):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-9)


def test_volume_free_first_convolution_errors_name_the_argument():
    f = torch.zeros(1, 2, 3, 4)
    with pytest.raises(ValueError, match=r"weight: expected shape \(C_out, 4, 3, 3, 3\)"):
        concat_volume_conv(f, f, torch.zeros(2, 5, 3, 3, 3), 2)
    with pytest.raises(ValueError, match="other: expected shape"):
        concat_volume_conv(f, torch.zeros(1, 2, 3, 5), torch.zeros(2, 4, 3, 3, 3), 2)
    with pytest.raises(ValueError, match="view: expected 'left' or 'right'"):
        concat_volume_conv(f, f, torch.zeros(2, 4, 3, 3, 3), 2, "up")
    with pytest.raises(ValueError, match="extra: expected shape"):
        concat_volume_conv(f, f, torch.zeros(2, 5, 3, 3, 3), 2, "left", torch.zeros(1, 1, 3, 4, 3))


def test_concat_volume_errors_name_the_argument():
    f = torch.zeros(1, 2, 3, 4)
    with pytest.raises(ValueError, match=r"other: expected shape \(1, 2, 3, 4\)"):
        concat_volume(f, torch.zeros(1, 2, 3, 5), 2)
    with pytest.raises(ValueError, match="view: expected 'left' or 'right', got 'up'"):
        concat_volume(f, f, 2, "up")
    with pytest.raises(ValueError, match="extra: expected shape"):
        concat_volume(f, f, 2, "left", torch.zeros(1, 1, 3, 4, 3))
    with pytest.raises(ValueError, match=r"reference: expected shape \(B, C, h, w\)"):
        concat_volume(torch.zeros(2, 3, 4), torch.zeros(2, 3, 4), 2)


# -- 3D layers on disparity-last volumes ------------------------------------------------------
def test_conv3d_layers_equal_pytorch_on_psmnet_layout():
    """Our (B, C, H, W, D) layers with PSMNet-layout weights = PyTorch on (B, C, D, H, W)."""
    torch.manual_seed(0)
    x = torch.randn(1, 3, 4, 6, 8)                     # (B, C, H, W, D)
    as_dhw = lambda t: t.permute(0, 1, 4, 2, 3)        # noqa: E731
    conv = Conv3d(3, 5, 3, stride=2, padding=1)
    ref = torch.nn.Conv3d(3, 5, 3, stride=2, padding=1)
    ref.load_state_dict(conv.state_dict())
    torch.testing.assert_close(as_dhw(conv(x)), ref(as_dhw(x)), rtol=1e-5, atol=1e-5)
    deconv = ConvTranspose3d(3, 5, 3, stride=2, padding=1, output_padding=1, bias=False)
    ref_t = torch.nn.ConvTranspose3d(3, 5, 3, stride=2, padding=1, output_padding=1, bias=False)
    ref_t.load_state_dict(deconv.state_dict())
    out = deconv(x)
    assert out.shape == (1, 5, 8, 12, 16)
    torch.testing.assert_close(as_dhw(out), ref_t(as_dhw(x)), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("bias", [False, True])
@pytest.mark.parametrize("batch, h", [(1, 1), (1, 5), (2, 4)])
def test_one_channel_conv3d_by_rows_equals_pytorch(bias, batch, h):
    """The classifiers' last layer (3x3x3 into one channel) on a channels-last volume without
    gradients is computed row by row with 2D convolutions: the same values as
    :func:`F.conv3d` (float64), at every edge row (h = 1 has neither neighbour)."""
    torch.manual_seed(h)
    conv = Conv3d(3, 1, 3, 1, 1, bias=bias).double()
    x = torch.randn(batch, 3, h, 6, 5, dtype=torch.float64)
    x = x.contiguous(memory_format=torch.channels_last_3d)
    expected = F.conv3d(x, conv.weight.permute(0, 1, 3, 4, 2), conv.bias, padding=1)
    with torch.no_grad():
        assert conv._by_rows(x, conv.weight.permute(0, 1, 3, 4, 2))
        got = conv(x)
    assert got.shape == (batch, 1, h, 6, 5)
    torch.testing.assert_close(got, expected, rtol=1e-12, atol=1e-12)
    # with gradients, or on a volume that is not channels-last, PyTorch's 3D convolution
    assert not conv._by_rows(x, conv.weight.permute(0, 1, 3, 4, 2))
    with torch.no_grad():
        assert not conv._by_rows(x.contiguous(), conv.weight.permute(0, 1, 3, 4, 2))
        assert not Conv3d(3, 2, 3, 1, 1).double()._by_rows(x, torch.zeros(2, 3, 3, 3, 3))


@pytest.mark.parametrize("transposed", [False, True])
def test_convbn3d_folds_batch_norm_in_eval(transposed):
    torch.manual_seed(1)
    conv = (ConvTranspose3d(3, 4, 3, 2, 1, output_padding=1, bias=False) if transposed
            else Conv3d(3, 4, 3, 1, 1, bias=False))
    layer = ConvBN3d(conv)
    bn = layer[1]
    with torch.no_grad():
        bn.running_mean.uniform_(-1, 1)
        bn.running_var.uniform_(0.5, 2)
        bn.weight.uniform_(0.5, 2)
        bn.bias.uniform_(-1, 1)
    layer.eval()
    x = torch.randn(2, 3, 4, 4, 8)
    with torch.no_grad():
        torch.testing.assert_close(layer(x), bn(conv(x)), rtol=1e-5, atol=1e-5)


# -- soft-argmin ------------------------------------------------------------------------------
def test_soft_argmin_of_one_hot_returns_that_disparity():
    g = torch.Generator().manual_seed(0)
    d = torch.randint(0, 16, (2, 1, 3, 5), generator=g)
    cost = torch.full((2, 1, 3, 5, 16), -1000.0)
    cost.scatter_(-1, d[..., None], 1000.0)
    # full-resolution volume (no upsampling): exactly the one-hot plane
    out = disparity_regression(cost, (3, 5), 16)
    torch.testing.assert_close(out, d.float(), rtol=0, atol=1e-5)
    # a 4-plane volume upsampled to 16 planes: low plane p lies on full plane 5p, and holds
    # what was matched p feature columns apart, 4p px (not 5p: one scale at every D)
    for p in range(4):
        low = torch.full((1, 1, 2, 3, 4), -1000.0)
        low[..., p] = 1000.0
        out = disparity_regression(low, (8, 12), 16)
        assert out.shape == (1, 1, 8, 12)
        torch.testing.assert_close(out, torch.full_like(out, 4.0 * p), rtol=0, atol=1e-4)


def test_a_coarse_plane_reads_the_same_disparity_at_every_range():
    """Coarse plane j holds 4 j px whatever D: a peak of scores there (a Gaussian over the
    coarse planes, 1 plane wide) regresses to 4 j at D = 96, 192 and 288 alike (with d_k = k
    it read 4 j (D - 1) / (D - 4): 3.3% more at 96, 1.6% at 192)."""
    for j in (3.0, 10.0, 18.0):  # 12, 40 and 72 px
        got = []
        for d in (96, 192, 288):
            position = torch.arange(d // 4, dtype=torch.float64)
            low = (-(position - j) ** 2 / 2).view(1, 1, 1, 1, -1).expand(1, 1, 2, 3, -1)
            got.append(float(disparity_regression(low, (8, 12), d).mean()))
        assert max(got) / min(got) - 1 < 1e-3, got
        assert abs(got[0] / (4 * j) - 1) < 1e-3, got


def materialised(cost, size, max_disparity):
    """PSMNet's regression: trilinear upsampling of the whole volume, softmax, expectation."""
    vol = F.interpolate(cost.permute(0, 1, 4, 2, 3), (max_disparity, *size), mode="trilinear",
                        align_corners=True)[:, 0]
    planes = cost.shape[-1]  # full plane k sits at coarse position k (P - 1) / (D - 1): 4x that px
    position = torch.arange(max_disparity, dtype=cost.dtype) * (planes - 1) / (max_disparity - 1)
    values = (4 * position).view(1, -1, 1, 1)
    return (torch.softmax(vol, 1) * values).sum(1, keepdim=True)


def test_row_by_row_regression_equals_materialised():
    g = torch.Generator().manual_seed(2)
    cost = (torch.randn(2, 1, 3, 5, 4, generator=g, dtype=torch.float64) * 3).requires_grad_()
    weights = torch.randn(2, 1, 12, 20, generator=g, dtype=torch.float64)
    got = disparity_regression(cost, (12, 20), 16)
    want = materialised(cost, (12, 20), 16)
    torch.testing.assert_close(got, want, rtol=1e-10, atol=1e-10)
    g1, = torch.autograd.grad((got * weights).sum(), cost)
    g2, = torch.autograd.grad((want * weights).sum(), cost)
    torch.testing.assert_close(g1, g2, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_the_rows_on_threads_give_the_one_thread_result(threads):
    """Rows shared out among single-threaded workers (more than one of torch's threads):
    the same disparity and spread, bit for bit, as every row on one thread, and torch's
    thread setting as it was."""
    from lsn.matching import regression

    g = torch.Generator().manual_seed(3)
    cost = torch.randn(1, 1, 5, 9, 6, generator=g) * 4
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        want = regression.disparity_and_spread(cost, (19, 36), 24)
        torch.set_num_threads(threads)
        got = regression.disparity_and_spread(cost, (19, 36), 24)
        assert torch.get_num_threads() == threads
        for a, b in zip(got, want):
            assert torch.equal(a, b)
        assert torch.equal(disparity_regression(cost, (19, 36), 24), want[0])

    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("threads", [1, 2])
def test_the_rows_in_reused_buffers_give_fresh_tensors_values(threads):
    """Without gradients each worker's rows go through two reused buffers; with them, fresh
    tensors: the same values bit for bit, every row its own (no buffer read after reuse)."""
    from lsn.matching import regression

    g = torch.Generator().manual_seed(4)
    cost = torch.randn(2, 1, 5, 9, 6, generator=g) * 4
    z, rows, values = regression._width_interpolated(cost, (19, 36), 24)
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        with torch.no_grad():
            reused = regression._in_rows(z, rows, values, regression._mean_and_std)
        with torch.enable_grad():
            fresh = regression._in_rows(z, rows, values, regression._mean_and_std)
    finally:
        torch.set_num_threads(before)
    assert reused.shape == (2, 19, 36, 2)
    assert torch.equal(reused, fresh)
    assert not torch.equal(reused[:, 0], reused[:, -1])


def test_regression_output_range_dtype_and_errors():
    out = disparity_regression(torch.randn(1, 1, 2, 3, 4).to(torch.bfloat16), (8, 12), 16)
    assert out.dtype == torch.float32 and out.min() >= 0 and out.max() <= 12 + 1e-4
    with pytest.raises(ValueError, match=r"cost: expected shape \(B, 1, h, w, D\)"):
        disparity_regression(torch.zeros(1, 2, 2, 3, 4), (8, 12), 16)


# -- the hourglass head -----------------------------------------------------------------------
def test_head_paper_parameters():
    head = HourglassHead()
    assert n_params(head) == 1_912_864
    assert head.planes == 48 and head.stages == 3
    assert head.dres0[0][0].weight.shape == (32, 96, 3, 3, 3)   # 2 x 48 fused channels
    # the hint plane adds one input channel to the first 3D convolution: 32 x 27 weights
    assert n_params(HourglassHead(guidance="hint_plane")) == 1_912_864 + 864
    # PSMNet's matching part (2 x 32 image channels)
    assert n_params(HourglassHead(in_channels=32)) == 1_885_216


def test_head_outputs_in_training_and_eval():
    torch.manual_seed(0)
    head = HourglassHead(max_disparity=16, channels=4, hourglasses=3, in_channels=6)
    f_l, f_r = torch.randn(1, 6, 4, 8), torch.randn(1, 6, 4, 8)
    outs = head(f_l, f_r)
    assert len(outs) == 3 and all(o.shape == (1, 1, 16, 32) for o in outs)
    assert all(bool(((o >= 0) & (o <= 15 + 1e-4)).all()) for o in outs)
    head.eval()
    with torch.no_grad():
        final, = head(f_l, f_r)
        right, = head(f_r, f_l, view="right")
    assert final.shape == right.shape == (1, 1, 16, 32)
    assert not torch.equal(final, right)
    with pytest.raises(ValueError, match=r"reference: expected shape \(B, 6, h, w\)"):
        head(torch.zeros(1, 5, 4, 8), torch.zeros(1, 5, 4, 8))


@pytest.mark.parametrize("value", [0, 8, 20, 200])
def test_head_spec_max_disparity_multiple_of_16(value):
    with pytest.raises(ValueError, match=f"multiple of 16.*got {value}"):
        HourglassSpec(max_disparity=value)
