"""``lsn export``: the tiny checkpoint to TorchScript end to end, and every usage error."""

import re

import pytest
import torch
from conftest import assert_one_line_error, tiny_net

pytestmark = pytest.mark.filterwarnings(r"ignore:`torch\.jit\.\w+` is deprecated")

H, W = 32, 64
TOL = 2e-4
"""px: largest |TorchScript - eager| allowed (see tests/test_export.py)."""


def test_export_torchscript_end_to_end(run_lsn, tiny, tmp_path):
    out = tmp_path / "tiny.pt"
    code, stdout, err = run_lsn("export", tiny["checkpoint"], "--model", tiny["spec"],
                                "--format", "torchscript", "--size", f"{H}x{W}", "--out", out,
                                "--max-disparity", "32", "--threads", "1")
    assert code == 0, err
    assert f"wrote {out} (torchscript, " in stdout
    assert f"(1, 3, {H}, {W}) float32" in stdout and f"(1, 1, {H}, {W}) float32 px" in stdout
    assert "fixed disparity range: 0 .. 31 px (D = 32" in stdout
    difference = float(re.search(r"eager PyTorch on random inputs: (\S+) px \(torch\.jit\.load\)",
                                 stdout)[1])
    assert difference < TOL
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.pt"]  # written atomically
    loaded = torch.jit.load(str(out))
    assert not any(m.training for m in loaded.modules())
    net = tiny_net()  # the checkpoint's weights (seed 0)
    net.max_disparity = 32
    g = torch.Generator().manual_seed(1)
    left, right = torch.rand(2, 1, 3, H, W, generator=g)
    lidar = torch.rand(1, 1, H, W, generator=g) * 20 * (torch.rand(1, 1, H, W, generator=g) < 0.1)
    with torch.no_grad():
        reference = net(left, right, lidar, lidar).left
        assert (loaded(left, right, lidar, lidar) - reference).abs().max() < TOL


def test_the_format_and_the_file_name_by_default(run_lsn, tiny, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, stdout, err = run_lsn("export", tiny["checkpoint"], "--out", "net.ts", "--size",
                                "16x32", "--no-check", "--threads", "1")
    assert code == 0, err
    assert "wrote net.ts (torchscript" in stdout and "--no-check" in stdout
    assert "0 .. 15 px" in stdout  # the checkpoint's own range
    assert (tmp_path / "net.ts").is_file()


@pytest.mark.parametrize("argv, fragments", [
    (["--format", "torchscript", "--size", "32by64"], ["--size: expected HxW", "'32by64'"]),
    (["--format", "torchscript", "--size", "0x64"], ["--size: expected HxW"]),
    (["--format", "torchscript"], ["--size: expected HxW"]),
    (["--format", "tflite", "--size", "32x64"], ["--format: expected one of", "'tflite'"]),
    (["--size", "32x64", "--out", "x.bin"], ["--format: expected onnx or torchscript"]),
    (["--format", "torchscript", "--size", "32x64", "--max-disparity", "20"],
     ["--max-disparity: expected a positive multiple of 16", "20"]),
])
def test_usage_errors_name_the_argument(argv, fragments, run_lsn, tiny):
    assert_one_line_error(run_lsn("export", tiny["checkpoint"], *argv), "lsn export: error: ",
                          *fragments)


def test_a_missing_checkpoint_is_named(run_lsn, tmp_path):
    assert_one_line_error(run_lsn("export", tmp_path / "nothing.pt", "--format", "torchscript",
                                  "--size", "32x64"), "CHECKPOINT: file", "nothing.pt",
                          "does not exist")


def test_onnx_without_its_packages(run_lsn, tiny, monkeypatch):
    import lsn.export

    monkeypatch.setattr(lsn.export, "ONNX_PACKAGES", ("lsn_not_installed",))
    assert_one_line_error(run_lsn("export", tiny["checkpoint"], "--format", "onnx", "--size",
                                  "32x64"), "--format: 'onnx' needs the package "
                          "lsn_not_installed", "pip install -e '.[onnx]' in a clone")
