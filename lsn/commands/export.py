"""``lsn export``: the network's inference path as an ONNX or TorchScript file, for deployment.

The file takes ``(left, right, lidar_left, lidar_right)``: images ``(1, 3, H, W)`` float32
in [0, 1] and Lidar disparity maps ``(1, 1, H, W)`` float32 in px (0 = no point; zeros for
pure stereo), and returns the left disparity ``(1, 1, H, W)`` float32 in px. The size and
the disparity range are fixed in the file (see :mod:`lsn.export`). It is written
atomically, then run on random inputs against eager PyTorch; the largest difference is
printed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lsn.commands import UsageError, add_runtime_options, apply_runtime_options
from lsn.commands.model_options import checkpoint_weights, load_model_from_args
from lsn.errors import InputError

NAME = "export"
HELP = "export the network (with its Lidar inputs) as ONNX or TorchScript at a fixed size"
EXAMPLE = """lsn export default --format onnx --size 256x512                 # shipped lite weights
lsn export runs/a/last.pt --format torchscript --size 192x624 --out lite.pt
lsn export default --format onnx --size 384x1248 --max-disparity 192 --clean-lidar"""

SUFFIXES = {".onnx": "onnx", ".pt": "torchscript", ".ts": "torchscript",
            ".torchscript": "torchscript"}
"""File name endings that tell the format when ``--format`` is not given."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("checkpoint", metavar="CHECKPOINT",
                        help="weights: a file (safetensors, an lsn checkpoint from lsn train, "
                        "or a PSMNet-family state dict), 'default' for the model's shipped "
                        "weights or 'none' for random weights")
    parser.add_argument("--format", default=None,
                        help="onnx (needs the onnx extra: pip install -e '.[onnx]' in a "
                        "clone) or torchscript; default: "
                        "from --out's ending (.onnx; .pt, .ts)")
    parser.add_argument("--size", default=None, metavar="HxW",
                        help="the input size in px, fixed in the file, e.g. 256x512 (required)")
    parser.add_argument("--out", default=None, metavar="FILE",
                        help="the file to write (default: MODEL-HxW.onnx or .pt)")
    parser.add_argument("--model", default=None,
                        help="model preset or JSON spec file (see lsn list); default: the "
                        "checkpoint's own spec, or lidarstereonet-lite")
    parser.add_argument("--max-disparity", type=int, default=None, metavar="N",
                        help="disparity range in px, fixed in the file: a positive multiple "
                        "of 16 (default: the network's own)")
    parser.add_argument("--clean-lidar", action="store_true",
                        help="put the test-time Verify cleaning in the file: a first pass of "
                        "the network, the model's Lidar filter, then the final pass (twice "
                        "the cost)")
    parser.add_argument("--no-check", action="store_true",
                        help="do not run the written file against eager PyTorch")
    add_runtime_options(parser)
    # an exported file is for another machine: trace on the CPU unless asked (a TorchScript
    # trace records its device)
    parser.set_defaults(device="cpu", scale=1.0)
    for action in parser._actions:
        if action.dest == "device":
            action.help = ("torch device to export on, e.g. cpu, cuda (default: cpu; a "
                           "TorchScript file runs on the device it was exported on)")


def _format(args: argparse.Namespace) -> str:
    from lsn.export import check_format

    fmt = args.format
    if fmt is None:
        fmt = SUFFIXES.get(Path(args.out).suffix.lower()) if args.out is not None else None
        if fmt is None:
            raise UsageError("--format: expected onnx or torchscript (or an --out file ending "
                             "in .onnx or .pt)")
    try:
        return check_format(fmt, "--format")
    except InputError as error:
        raise UsageError(str(error)) from None


def _default_out(args: argparse.Namespace, fmt: str, size: tuple[int, int]) -> Path:
    if isinstance(checkpoint_weights(args.checkpoint, "CHECKPOINT"), str) and args.model is None:
        stem = Path(args.checkpoint).stem
    else:
        stem = Path(args.model).stem if args.model is not None else "lidarstereonet-lite"
    return Path(f"{stem}-{size[0]}x{size[1]}" + (".onnx" if fmt == "onnx" else ".pt"))


def _megabytes(n: int) -> str:
    return f"{n / 1e6:.1f} MB" if n >= 1e5 else f"{n / 1e3:.0f} kB"


def run(args: argparse.Namespace) -> int:
    from lsn.export import INSTALL_ONNX, check_max_disparity, export_model, parse_size

    fmt = _format(args)
    if args.size is None:
        raise UsageError("--size: expected HxW in px, e.g. --size 256x512 (the size is fixed "
                         "in the exported file)")
    try:
        size = parse_size(args.size, "--size")
        max_disparity = (None if args.max_disparity is None else
                         check_max_disparity(args.max_disparity, "--max-disparity"))
    except InputError as error:
        raise UsageError(str(error)) from None
    checkpoint_weights(args.checkpoint, "CHECKPOINT")  # a missing file, before any work
    out = Path(args.out) if args.out is not None else _default_out(args, fmt, size)
    device = apply_runtime_options(args)
    net = load_model_from_args(args, device)
    report = export_model(net, out, format=fmt, size=size, max_disparity=max_disparity,
                          clean_lidar=args.clean_lidar, check=not args.no_check)
    h, w = size
    print(f"wrote {report.path} ({report.format}, {_megabytes(report.file_bytes)})")
    print(f"  inputs: left, right (1, 3, {h}, {w}) float32 in [0, 1]; lidar_left, lidar_right "
          f"(1, 1, {h}, {w}) float32 px, 0 = no point (zeros: stereo only)")
    print(f"  output: the left disparity (1, 1, {h}, {w}) float32 px"
          + (", after a Verify pass that cleans the Lidar" if report.clean_lidar else ""))
    print(f"  fixed disparity range: 0 .. {report.max_disparity - 1} px (D = "
          f"{report.max_disparity}; another range or size needs another export)")
    if report.max_abs_difference is not None:
        print(f"  max abs difference against eager PyTorch on random inputs: "
              f"{report.max_abs_difference:.2g} px ({report.checked_with})")
    elif args.no_check:
        print("  not checked against eager PyTorch (--no-check)")
    else:
        print("  not checked against eager PyTorch: onnxruntime is not installed "
              f"({INSTALL_ONNX})")
    return 0
