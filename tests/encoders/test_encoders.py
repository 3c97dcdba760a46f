"""Encoders: shapes, parameter counts, the sparsity-invariant convolution against a loop."""

import pytest
import torch
import torch.nn.functional as F
from torch.autograd import gradcheck

from lsn.encoders import (DenseResNetEncoder, NoLidarEncoder, PSMEncoder, SparseConv2d,
                          SparseConvEncoder, sparse_conv2d)
from lsn.encoders.sparse_conv import SparseConvSpec, _conv, box_count
from lsn.config.spec import SpecError


def n_params(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


# -- PSMNet image encoder ---------------------------------------------------------------------
def test_psm_paper_size_and_layers():
    enc = PSMEncoder()
    # PSMNet's feature extractor: 3,339,552 parameters (PSMNet's 5.22M minus its 3D part)
    assert n_params(enc) == 3_339_552
    shapes = {k: tuple(v.shape) for k, v in enc.state_dict().items()}
    assert shapes["firstconv.0.0.weight"] == (32, 3, 3, 3)            # conv0_1, stride 2
    assert enc.firstconv[0][0].stride == (2, 2)
    assert len(enc.layer1) == 3 and len(enc.layer2) == 16
    assert len(enc.layer3) == 3 and len(enc.layer4) == 3
    assert shapes["layer2.0.conv1.0.0.weight"] == (64, 32, 3, 3)      # conv2_1, stride 2
    assert enc.layer2[0].conv1[0][0].stride == (2, 2)
    assert shapes["layer3.0.conv1.0.0.weight"] == (128, 64, 3, 3)
    assert enc.layer4[0].conv1[0][0].dilation == (2, 2)
    for i in range(1, 5):
        assert shapes[f"branch{i}.1.0.weight"] == (32, 128, 1, 1)
    assert [getattr(enc, f"branch{i}")[0].size for i in range(1, 5)] == [64, 32, 16, 8]
    assert "size=64" in repr(enc.branch1)  # the printed model names each window
    assert shapes["lastconv.0.0.weight"] == (128, 320, 3, 3)          # 64 + 128 + 4 x 32
    assert shapes["lastconv.2.weight"] == (32, 128, 1, 1)


def test_psm_output_shape_and_early_fusion_input():
    enc = PSMEncoder(channels=8, width=4, blocks=(1, 1, 1, 1)).eval()
    with torch.no_grad():
        assert enc(torch.zeros(2, 3, 32, 64)).shape == (2, 8, 8, 16)
        enc4 = PSMEncoder(channels=8, width=4, blocks=(1, 1, 1, 1), in_channels=4).eval()
        assert enc4(torch.zeros(1, 4, 36, 52)).shape == (1, 8, 9, 13)
    assert enc4.firstconv[0][0].weight.shape == (4, 4, 3, 3)
    # width 4, blocks (1, 1, 1, 1): exact count of the scaled-down network
    assert n_params(enc) == 16_228  # counted by hand: 420 + 304 + 944 + 3680 + 4672 + 288 + 5920


def test_psm_pooling_of_one_value_in_training_is_a_clear_error():
    enc = PSMEncoder(channels=8, width=4, blocks=(1, 1, 1, 1)).train()
    with pytest.raises(ValueError, match=r"psm: a pooling window of 16 on a 8 x 16 \(H x W\) feature map"):
        enc(torch.zeros(1, 3, 32, 64))


@pytest.mark.parametrize("field, value", [("blocks", (1, 0, 1, 1)), ("pool_sizes", (8, 0)),
                                          ("width", 0)])
def test_psm_spec_rejects_bad_fields(field, value):
    with pytest.raises(SpecError, match=field):
        from lsn.encoders.psm import PSMEncoderSpec
        from lsn.config.spec import validate
        validate(PSMEncoderSpec, {field: value}, "encoder")


# -- sparsity-invariant convolution -----------------------------------------------------------
def sparse_conv_loop(x, mask, weight, bias, stride, eps=1e-5):
    """Brute-force sparsity-invariant convolution: one output value at a time."""
    b, cin, h, w = x.shape
    cout, _, k, _ = weight.shape
    r = (k - 1) // 2
    oh, ow = (h + 2 * r - k) // stride + 1, (w + 2 * r - k) // stride + 1
    out = torch.zeros(b, cout, oh, ow, dtype=x.dtype)
    new_mask = torch.zeros(b, 1, oh, ow, dtype=x.dtype)
    for n in range(b):
        for i in range(oh):
            for j in range(ow):
                total = torch.zeros(cout, dtype=x.dtype)
                count = 0
                for di in range(k):
                    for dj in range(k):
                        y, xx = i * stride + di - r, j * stride + dj - r
                        if 0 <= y < h and 0 <= xx < w and mask[n, 0, y, xx] > 0:
                            total += weight[:, :, di, dj] @ x[n, :, y, xx]
                            count += cin
                            new_mask[n, 0, i, j] = 1
                out[n, :, i, j] = total / max(count, eps) + bias
    return out, new_mask


@pytest.mark.parametrize("channels", [1, 2])  # one channel: the first layer's own path
@pytest.mark.parametrize("stride, k", [(1, 3), (2, 3), (1, 5), (2, 5), (1, 11), (2, 7)])
def test_sparse_conv_matches_brute_force(stride, k, channels):
    g = torch.Generator().manual_seed(k * 10 + stride)
    x = torch.randn(2, channels, 7, 9, generator=g, dtype=torch.float64)
    mask = (torch.rand(2, 1, 7, 9, generator=g) < 0.25).double()
    mask[1, :, :4, :5] = 0  # a region with no valid input: the output there is the bias
    weight = torch.randn(3, channels, k, k, generator=g, dtype=torch.float64)
    bias = torch.randn(3, generator=g, dtype=torch.float64)
    got, got_mask = sparse_conv2d(x, mask, weight, bias, stride)
    want, want_mask = sparse_conv_loop(x, mask, weight, bias, stride)
    assert got.shape == want.shape
    torch.testing.assert_close(got, want, rtol=1e-10, atol=1e-10)
    torch.testing.assert_close(got_mask, want_mask)
    # values at invalid pixels do not matter
    got2, _ = sparse_conv2d(x + 100 * (1 - mask), mask, weight, bias, stride)
    torch.testing.assert_close(got2, got, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("size", [(7, 9), (12, 17), (5, 4), (3, 40)])
@pytest.mark.parametrize("k, stride", [(3, 1), (5, 2), (7, 2), (11, 1), (11, 3)])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64, torch.bfloat16])
def test_box_count_is_the_ones_convolution_exactly(size, k, stride, dtype):
    g = torch.Generator().manual_seed(k + stride)
    mask = (torch.rand(2, 1, *size, generator=g) < 0.3).to(dtype)
    ones = torch.ones(1, 1, k, k)
    want = F.conv2d(mask.float(), ones, None, stride, (k - 1) // 2).to(dtype)
    got = box_count(mask, k, stride)
    assert got.shape == want.shape and got.dtype == dtype
    assert torch.equal(got, want)  # integers: exact, whatever the order of summation


def test_box_count_stays_exact_where_a_bfloat16_running_sum_would_round():
    # a row of 2,000 ones: a running sum in bfloat16 stops counting at 256
    mask = torch.ones(1, 1, 3, 2000, dtype=torch.bfloat16)
    got = box_count(mask, 11)
    assert torch.equal(got.float(), F.conv2d(mask.float(), torch.ones(1, 1, 11, 11), None, 1, 5))


@pytest.mark.parametrize("stride, k", [(1, 11), (2, 7), (1, 3)])
@pytest.mark.parametrize("grad", [False, True])
def test_one_channel_float32_convolution_matches_the_plain_one(stride, k, grad):
    # for inference the columns are channels-last (oneDNN's fast path), in training
    # contiguous (PyTorch's own convolution gives no weight gradient of channels-last)
    g = torch.Generator().manual_seed(k)
    x = torch.randn(1, 1, 20, 37, generator=g) * (torch.rand(1, 1, 20, 37, generator=g) < 0.2)
    weight = torch.randn(4, 1, k, k, generator=g).requires_grad_(grad)
    with torch.set_grad_enabled(grad):
        got = _conv(x, weight, stride, (k - 1) // 2, channels_last=not grad)
        if grad:
            got.sum().backward()  # small inputs take PyTorch's own convolution
    want = F.conv2d(x.double(), weight.detach().double(), None, stride, (k - 1) // 2)
    assert got.dtype == torch.float32 and got.shape == want.shape
    torch.testing.assert_close(got.detach().double(), want, rtol=1e-5, atol=1e-5)
    if grad:
        torch.testing.assert_close(weight.grad.double(), F.conv2d(  # d sum / d w: x's windows
            x.double().transpose(0, 1), torch.ones_like(want).transpose(0, 1), None,
            1, (k - 1) // 2, stride).transpose(0, 1)[..., :k, :k], rtol=1e-4, atol=1e-4)


def test_sparse_conv_gradcheck_float64():
    g = torch.Generator().manual_seed(3)
    mask = (torch.rand(1, 1, 4, 5, generator=g) < 0.4).double()
    bias = torch.randn(2, generator=g, dtype=torch.float64, requires_grad=True)
    for channels in (1, 2):
        x = torch.randn(1, channels, 4, 5, generator=g, dtype=torch.float64,
                        requires_grad=True)
        weight = torch.randn(2, channels, 3, 3, generator=g, dtype=torch.float64,
                             requires_grad=True)
        for stride in (1, 2):
            assert gradcheck(lambda a, w_, b_: sparse_conv2d(a, mask, w_, b_, stride)[0],
                             (x, weight, bias), eps=1e-6, atol=1e-6)


def _uniform_weights_(encoder: SparseConvEncoder, seed: int = 0) -> None:
    """Each output channel's kernel constant over space and input channels (positive)."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for layer in encoder.layers:
            w = layer.conv.weight
            w.copy_((torch.rand(w.shape[0], generator=g) + 0.5).view(-1, 1, 1, 1).expand_as(w))
            layer.bias.copy_(torch.rand(layer.bias.shape, generator=g) - 0.2)


@pytest.mark.parametrize("layout", ["released", "paper"])
def test_sparse_encoder_is_invariant_to_density(layout):
    """A constant disparity map: the same features at 5% and at 50% valid pixels."""
    enc = SparseConvEncoder(channels=4, layout=layout).eval()
    _uniform_weights_(enc)
    g = torch.Generator().manual_seed(1)
    shape = (1, 1, 96, 128)
    outputs = []
    for density in (0.05, 0.5):
        mask = (torch.rand(shape, generator=g) < density).float()
        disparity = 7.0 * mask
        with torch.no_grad():
            outputs.append(enc(disparity, mask))
    inner = (slice(None), slice(None), slice(4, -4), slice(4, -4))  # away from the borders
    sparse, dense = outputs[0][inner], outputs[1][inner]
    assert sparse.abs().max() > 1.0  # not trivially zero
    torch.testing.assert_close(sparse, dense, rtol=1e-5, atol=1e-5)
    # a plain convolution of the masked map is not invariant: the test can tell
    plain = [F.conv2d(7.0 * (torch.rand(shape, generator=g) < d).float(),
                      torch.ones(1, 1, 11, 11), padding=5)[inner].mean() for d in (0.05, 0.5)]
    assert plain[1] > 5 * plain[0]


@pytest.mark.parametrize("layout", ["released", "paper"])
def test_sparse_encoder_shapes_and_parameters(layout):
    enc = SparseConvEncoder(layout=layout)
    assert n_params(enc) == 25_856  # the paper's 25.87K
    assert [layer.conv.kernel_size[0] for layer in enc.layers] == [11, 7, 5, 3, 3]
    strides = [layer.stride for layer in enc.layers]
    assert strides == ([1, 2, 1, 2, 1] if layout == "released" else [1] * 5)
    assert enc.mask_conv.in_channels == 17 and enc.mask_conv.out_channels == 16
    assert enc.mask_conv.stride == ((1, 1) if layout == "released" else (4, 4))
    d = torch.zeros(2, 1, 32, 64)
    with torch.no_grad():
        assert enc(d, d).shape == (2, 16, 8, 16)


def test_sparse_encoder_empty_mask_ignores_disparity_values():
    enc = SparseConvEncoder(channels=4).eval()
    empty = torch.zeros(1, 1, 32, 64)
    with torch.no_grad():
        a = enc(torch.rand(1, 1, 32, 64) * 50, empty)
        b = enc(empty, empty)
    torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_sparse_conv_module_and_spec_errors():
    with pytest.raises(ValueError, match="kernel_size: expected an odd size, got 4"):
        SparseConv2d(1, 4, 4)
    with pytest.raises(ValueError, match="odd kernel sizes"):
        SparseConvSpec(kernels=(11, 6, 5, 3, 3))
    with pytest.raises(ValueError, match="at least 4 kernels"):
        SparseConvSpec(kernels=(3, 3))
    SparseConvSpec(kernels=(3, 3), layout="paper")  # fine: no strided sparse layers
    with pytest.raises(ValueError, match=r"mask: expected shape \(B, 1, H, W\)"):
        sparse_conv2d(torch.zeros(1, 1, 4, 4), torch.zeros(1, 2, 4, 4), torch.ones(1, 1, 3, 3))


# -- dense ResNet and no Lidar ----------------------------------------------------------------
def test_dense_resnet_shapes_and_parameters():
    assert n_params(DenseResNetEncoder()) == 2_045_312
    enc = DenseResNetEncoder(channels=16, width=4, blocks=(1, 1, 1)).eval()
    assert n_params(enc) == 5_264  # 80 + 304 + 944 + 3680 + 256
    d = torch.rand(2, 1, 36, 52)
    with torch.no_grad():
        out = enc(d, (d > 0.5).float())
        assert out.shape == (2, 16, 9, 13)
        # the mask zeroes the disparity: values at invalid pixels do not matter
        empty = torch.zeros_like(d)
        torch.testing.assert_close(enc(d, empty), enc(empty, empty), rtol=0, atol=0)


def test_no_lidar_encoder():
    enc = NoLidarEncoder()
    assert n_params(enc) == 0 and enc.out_channels == 0
    assert enc(torch.zeros(2, 1, 32, 64), torch.zeros(2, 1, 32, 64)).shape == (2, 0, 8, 16)
    assert enc(torch.zeros(1, 1, 33, 65), torch.zeros(1, 1, 33, 65)).shape == (1, 0, 9, 17)
