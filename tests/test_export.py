"""lsn.export: TorchScript and ONNX round trips of the tiny model, modes, ranges, errors.

Tolerances (the disparity, px; the tiny model's range is 0 .. 15 px): the exported files
compute the same operations as eager PyTorch but not always with the same kernels or in
the same order, so they agree to float32 rounding, not bit for bit. Measured here (torch
2.13 CPU): TorchScript within 4e-5 px, onnxruntime within 2e-4 px (the lite model with its
shipped weights: 2e-5 and 2e-4). The tests allow a few times that.
"""

from __future__ import annotations

import warnings

import pytest
import torch
from model_tiny import H, W, pair, tiny_model
from shared_data import require_module

import lsn.export as export
from lsn.build import build_filter
from lsn.pipeline.disparity_range import using_range
from lsn.errors import InputError
from lsn.export import InferenceGraph, export_model
from lsn.filters.loop import clean_lidar
import lsn.matching.regression as regression
from lsn.matching import disparity_regression

pytestmark = pytest.mark.filterwarnings(r"ignore:`torch\.jit\.\w+` is deprecated")

TORCHSCRIPT_TOL = 2e-4
"""px: largest |TorchScript - eager| allowed."""
ONNX_TOL = 1e-3
"""px: largest |onnxruntime - eager| allowed."""
ONNX_PACKAGES = ("onnx", "onnxscript", "onnxruntime")
"""The ``onnx`` extra: without it the ONNX tests skip (fail under ``LSN_REQUIRE_DATA``)."""


def eager(net, left, right, lidar_left=None, lidar_right=None):
    with torch.no_grad():
        return net(left, right, lidar_left, lidar_right, both_views=False).left


def no_module_trains(module: torch.nn.Module) -> bool:
    return not any(m.training for m in module.modules())


# -- the regression's plain-op path -----------------------------------------------------------
@pytest.mark.parametrize("band", [regression.EXPORT_BAND_ELEMENTS, 4 * 28 * 16])  # 1; 6 bands
def test_plain_regression_equals_the_autograd_function(band, monkeypatch):
    """The path used while tracing or exporting (bands of rows) computes the same values as
    the autograd.Function (one row at a time): float64, random scores; bit for bit in
    float32 too."""
    monkeypatch.setattr(regression, "EXPORT_BAND_ELEMENTS", band)
    g = torch.Generator().manual_seed(0)
    for dtype in (torch.float64, torch.float32):
        cost = (torch.randn(2, 1, 3, 7, 4, generator=g) * 4).to(dtype)
        reference = disparity_regression(cost, (12, 28), 16)
        with monkeypatch.context() as m:
            m.setattr(torch.jit, "is_tracing", lambda: True)
            plain = disparity_regression(cost, (12, 28), 16)
        assert plain.dtype == reference.dtype == dtype and plain.shape == (2, 1, 12, 28)
        assert torch.equal(plain, reference)


def test_the_traced_regression_is_plain_ops():
    cost = torch.randn(1, 1, 2, 3, 4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", torch.jit.TracerWarning)  # shapes read as numbers
        traced = torch.jit.trace(lambda c: disparity_regression(c, (8, 12), 16), (cost,))
    assert "PythonOp" not in str(traced.graph)
    assert torch.allclose(traced(cost), disparity_regression(cost, (8, 12), 16), atol=1e-6)


# -- TorchScript -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def torchscript(tmp_path_factory):
    """(the tiny net in eval mode, the file, the report)."""
    net = tiny_model().eval()
    path = tmp_path_factory.mktemp("ts") / "tiny.pt"
    return net, path, export_model(net, path, format="torchscript", size=f"{H}x{W}")


def test_torchscript_report(torchscript):
    net, path, report = torchscript
    assert report.path == path and path.is_file() and report.file_bytes == path.stat().st_size
    assert (report.format, report.size, report.max_disparity) == ("torchscript", (H, W), 16)
    assert report.checked_with == "torch.jit.load" and not report.clean_lidar
    assert 0 <= report.max_abs_difference < TORCHSCRIPT_TOL
    assert sorted(p.name for p in path.parent.iterdir()) == ["tiny.pt"]  # no temporary left


def test_torchscript_round_trip_with_and_without_lidar(torchscript):
    net, path, _ = torchscript
    loaded = torch.jit.load(str(path))
    left, right, lidar_l, lidar_r = pair(seed=3)
    with torch.no_grad():
        got = loaded(left, right, lidar_l, lidar_r)
        zeros = torch.zeros_like(lidar_l)
        stereo = loaded(left, right, zeros, zeros)
    assert got.shape == (1, 1, H, W) and got.dtype == torch.float32
    assert (got - eager(net, left, right, lidar_l, lidar_r)).abs().max() < TORCHSCRIPT_TOL
    # zeros for the Lidar are pure stereo: the eager network without Lidar (None)
    assert (stereo - eager(net, left, right)).abs().max() < TORCHSCRIPT_TOL
    assert (stereo - got).abs().max() > 10 * TORCHSCRIPT_TOL  # the Lidar is an input


def test_export_leaves_the_net_and_the_file_in_eval_mode(torchscript):
    net, path, _ = torchscript
    assert no_module_trains(net)
    assert no_module_trains(torch.jit.load(str(path)))


def test_a_training_net_is_exported_in_eval_mode_over_another_range(tmp_path):
    """The file is the eval-mode network whatever the net's mode (which is given back as it
    was), over the range asked for (the net keeps its own)."""
    net = tiny_model()  # training mode, as built
    report = export_model(net, tmp_path / "t.pt", format="torchscript", size=(H, W),
                          max_disparity=32)
    assert net.training and all(m.training for m in net.modules())
    assert report.max_disparity == 32 and net.max_disparity == 16
    x = pair(seed=4)
    net.eval()
    with using_range(net, 32):
        reference = eager(net, *x)
    got = torch.jit.load(str(tmp_path / "t.pt"))(*x)
    assert (got - reference).abs().max() < TORCHSCRIPT_TOL


def test_clean_lidar_is_the_verify_pass_then_the_filter(tmp_path):
    net = tiny_model().eval()
    report = export_model(net, tmp_path / "c.pt", format="torchscript", size=(H, W),
                          clean_lidar=True)
    assert report.clean_lidar and report.max_abs_difference < TORCHSCRIPT_TOL
    left, right, lidar_l, lidar_r = pair(seed=5, density=0.3)
    cleaned = clean_lidar(net, build_filter(net.spec.filter), left, right, lidar_l, lidar_r)
    assert 0 < cleaned.kept["left"] < int((lidar_l > 0).sum())  # the filter removes some
    reference = eager(net, left, right, cleaned.lidar_left, cleaned.lidar_right)
    got = torch.jit.load(str(tmp_path / "c.pt"))(left, right, lidar_l, lidar_r)
    assert (got - reference).abs().max() < TORCHSCRIPT_TOL
    with torch.no_grad():
        assert torch.equal(InferenceGraph(net, build_filter("feedback"))(
            left, right, lidar_l, lidar_r), reference)


@pytest.mark.parametrize("kind", ["feedback", "robust_only"])
def test_the_exported_filter_rule_is_the_filter_modules(kind):
    """InferenceGraph applies the filter's rule itself (the module's point counts do not
    export): the same cleaned maps, bit for bit."""
    lidar_filter = build_filter(kind)
    graph = InferenceGraph(tiny_model().eval(), lidar_filter)
    g = torch.Generator().manual_seed(7)
    lidar = torch.rand(2, 1, 16, 24, generator=g) * 60 * (torch.rand(2, 1, 16, 24, generator=g)
                                                          < 0.5)
    verify = lidar + torch.randn(2, 1, 16, 24, generator=g) * 4  # ~half within 3 px
    out = lidar_filter(verify, lidar, verify, lidar)
    assert 0 < out.kept["left"] and (kind == "robust_only" or out.removed["left"] > 0)
    assert torch.equal(graph.kept(verify, lidar), out.mask_left)
    assert torch.equal(lidar * graph.kept(verify, lidar), out.lidar_left)


def test_an_unexported_filter_is_refused():
    with pytest.raises(TypeError, match="^lidar_filter: expected a feedback or robust_only"):
        InferenceGraph(tiny_model().eval(), torch.nn.Identity())


# -- ONNX ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def onnx_file(tmp_path_factory):
    for name in ONNX_PACKAGES:
        require_module(name)
    net = tiny_model().eval()
    path = tmp_path_factory.mktemp("onnx") / "tiny.onnx"
    return net, path, export_model(net, path, format="onnx", size=(H, W))


def test_onnx_export_checked_with_onnxruntime(onnx_file):
    import onnxruntime

    net, path, report = onnx_file
    assert report.format == "onnx" and report.checked_with.startswith("onnxruntime")
    assert 0 <= report.max_abs_difference < ONNX_TOL
    assert no_module_trains(net)
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == list(export.INPUT_NAMES)
    shapes = [tuple(i.shape) for i in session.get_inputs()]
    assert shapes == [(1, 3, H, W)] * 2 + [(1, 1, H, W)] * 2
    left, right, lidar_l, lidar_r = pair(seed=6)
    zeros = torch.zeros_like(lidar_l)
    for lidars, reference in (((lidar_l, lidar_r), eager(net, left, right, lidar_l, lidar_r)),
                              ((zeros, zeros), eager(net, left, right))):
        feed = {n: t.numpy() for n, t in zip(export.INPUT_NAMES, (left, right, *lidars))}
        (out,) = session.run([export.OUTPUT_NAME], feed)
        assert out.shape == (1, 1, H, W)
        assert (torch.from_numpy(out) - reference).abs().max() < ONNX_TOL


@pytest.mark.slow
def test_onnx_export_with_the_lidar_cleaning(tmp_path):
    """The Verify pass and the filter export too (torch.export, no fallback)."""
    for name in ONNX_PACKAGES:
        require_module(name)
    report = export_model(tiny_model().eval(), tmp_path / "c.onnx", format="onnx",
                          size=(H, W), clean_lidar=True)
    assert report.clean_lidar and report.max_abs_difference < ONNX_TOL


# -- errors ----------------------------------------------------------------------------------
@pytest.mark.parametrize("size", ["32", "0x64", "32x-64", "axb", "32x64x3", (32,), (0, 64),
                                  (32.0, 64), None])
def test_bad_size_is_named(size, tmp_path):
    with pytest.raises(InputError, match="^size: expected HxW"):
        export_model(tiny_model().eval(), tmp_path / "x.pt", format="torchscript", size=size)
    assert not (tmp_path / "x.pt").exists()


def test_sizes_that_parse():
    assert export.parse_size("256x512") == (256, 512)
    assert export.parse_size(" 192 X 624 ") == (192, 624)
    assert export.parse_size((20, 30)) == (20, 30)


@pytest.mark.parametrize("fmt", ["tflite", "ONNX", None])
def test_unknown_format_is_named(fmt, tmp_path):
    with pytest.raises(InputError, match="^format: expected one of 'onnx', 'torchscript'"):
        export_model(tiny_model().eval(), tmp_path / "x", format=fmt, size=(H, W))


@pytest.mark.parametrize("value", [0, 20, -16, 16.5, True, "32"])
def test_bad_max_disparity_is_named(value, tmp_path):
    with pytest.raises(InputError, match="^max_disparity: expected a positive multiple of 16"):
        export_model(tiny_model().eval(), tmp_path / "x.pt", format="torchscript",
                     size=(H, W), max_disparity=value)


def test_onnx_without_its_packages_says_what_to_install(monkeypatch, tmp_path):
    monkeypatch.setattr(export, "ONNX_PACKAGES", ("lsn_not_installed",))
    with pytest.raises(InputError, match=r"^format: 'onnx' needs the package lsn_not_installed "
                       r".*pip install -e '\.\[onnx\]' in a clone"):
        export_model(tiny_model().eval(), tmp_path / "x.onnx", format="onnx", size=(H, W))
