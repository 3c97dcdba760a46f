"""``lsn list``: every registry (built-in and plugin components), every preset, and the
Lidar noise presets."""

from __future__ import annotations

import argparse

NAME = "list"
HELP = "list every registered component, dataset and preset, with its source"
EXAMPLE = "lsn list"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    pass


def run(args: argparse.Namespace) -> int:
    import lsn
    import lsn.data  # noqa: F401  (registers the datasets)
    from lsn.data.noise import NOISE_PRESETS
    from lsn.config.registries import ALL

    for group, registry in ALL.items():
        print(f"{group} (entry-point group {registry.group}):")
        for name in registry.names():
            print(f"  {name:<24} {registry.describe(name)}")
    for presets in (lsn.MODEL_PRESETS, lsn.LOSS_PRESETS, lsn.FILTER_PRESETS, NOISE_PRESETS):
        names = presets.names()
        if names:
            print(f"{presets.kind} presets:")
            for name in names:
                print(f"  {name:<32} {presets.describe(name)}")
    return 0
