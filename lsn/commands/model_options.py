"""The model options of ``lsn infer`` and ``lsn eval`` (``--model``, ``--checkpoint``,
``--classical``, ``--bf16``, ``--clean-lidar``, ``--scale``), and the one parser of
``--checkpoint default|none|PATH`` (also ``lsn demo`` and ``lsn export``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lsn.commands import UsageError


def add_model_options(parser: argparse.ArgumentParser) -> None:
    """``--model``, ``--checkpoint``, ``--classical``, ``--bf16``, ``--clean-lidar``,
    ``--scale`` (``lsn infer`` and ``lsn eval``)."""
    group = parser.add_argument_group("model")
    group.add_argument("--model", default=None,
                       help="model preset or JSON spec file (see lsn list); default: the "
                       "checkpoint's own spec, or lidarstereonet-lite without a checkpoint")
    group.add_argument("--checkpoint", default=None,
                       help="weights: a file (safetensors, an lsn checkpoint from lsn train, "
                       "or a PSMNet-family state dict), 'default' for the model's shipped "
                       "weights (an error where it has none) or 'none' for random weights; "
                       "default: 'default'")
    group.add_argument("--classical", choices=("census-sgm", "sgbm", "none"),
                       default="census-sgm",
                       help="the classical matcher lsn.fuse merges the network with: "
                       "'census-sgm' (default: census + SGM guided by the Lidar, kept where "
                       "it is sure), 'sgbm' (OpenCV's SGBM, left-right checked) or 'none' "
                       "(the network alone, lsn.predict)")
    group.add_argument("--bf16", action="store_true",
                       help="bfloat16 autocast (faster on recent CPUs and GPUs, slightly "
                       "less precise)")
    group.add_argument("--clean-lidar", action="store_true", default=None,
                       help="remove Lidar points that disagree with a first pass of the "
                       "network before the final one (the feedback loop at test time); "
                       "default: the model spec's feedback.at_test (off in the paper)")
    group.add_argument("--scale", type=float, default=1.0,
                       help="run the network at this fraction of the input size and upsample "
                       "the result (e.g. 0.5: about 0.4x the time, coarser); outputs keep the "
                       "input size (default: 1)")


def checkpoint_weights(value: str | None, option: str = "--checkpoint") -> bool | str:
    """``--checkpoint default|none|PATH`` as :func:`lsn.create_model`'s ``pretrained``: True
    (the shipped weights; also for None, the option not given), False (random weights) or
    the path of an existing file."""
    value = "default" if value is None else value
    if value.lower() == "none":
        return False
    if value == "default":
        return True
    if not Path(value).is_file():
        raise UsageError(f"{option}: file {value!r} does not exist (or give 'default' for the "
                         "shipped weights, 'none' for random ones)")
    return value


def load_model_from_args(args: argparse.Namespace, device):
    """The model ``--model`` / ``--checkpoint`` name (:func:`lsn.create_model`), on
    ``device``; a warning on stderr for random weights (``--checkpoint none``)."""
    from lsn.factory import create_model

    check_model_options(args)
    pretrained = checkpoint_weights(args.checkpoint)
    if pretrained is False:
        print(f"lsn {args.command}: warning: --checkpoint none: the network has random "
              "weights", file=sys.stderr)
    model = args.model
    if model is None and not isinstance(pretrained, str):
        model = "lidarstereonet-lite"
    return create_model(model, pretrained=pretrained).to(device)


def check_model_options(args: argparse.Namespace) -> None:
    if not 0 < args.scale <= 1:
        raise UsageError(f"--scale: expected a number in (0, 1], got {args.scale}")
