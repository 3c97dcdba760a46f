"""Shared fixtures of the command tests: a tiny model and checkpoint, the shared KITTI frames,
and a runner of ``lsn`` in-process that returns (exit code, stdout, stderr)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from lsn.build import model_spec
from lsn.checkpoint import save_checkpoint
from lsn.cli import main
from lsn.io import write_image
from lsn.model import LidarStereoNet
from shared_data import require_shared_data

# A network small enough for a test on 2 CPU cores (see lsn/config/models.py for the real one).
TINY = {
    "image_encoder": {"type": "psm", "channels": 8, "width": 4, "blocks": [1, 1, 1, 1],
                      "pool_sizes": [8, 4, 2, 1]},
    "lidar_encoder": {"type": "sparse_conv", "channels": 4},
    "matching": {"type": "hourglass", "max_disparity": 16, "channels": 4, "hourglasses": 1},
}
# The same family with other sizes: a checkpoint "of another architecture".
OTHER = {**TINY, "lidar_encoder": {"type": "sparse_conv", "channels": 6}}


# KITTI frames are run at 1/8 of their size (155 x 47) to keep the tests fast.
SCALE = "0.125"


def tiny_net(spec=TINY, seed: int = 0) -> LidarStereoNet:
    torch.manual_seed(seed)
    return LidarStereoNet.from_spec(model_spec(spec)).eval()


@pytest.fixture(scope="session")
def tiny(tmp_path_factory) -> dict[str, Path]:
    """``{"spec": tiny.json, "checkpoint": tiny.pt, "other": other.pt}``."""
    root = tmp_path_factory.mktemp("tiny")
    spec_path = root / "tiny.json"
    spec_path.write_text(json.dumps(TINY))
    save_checkpoint(root / "tiny.pt", model=tiny_net(), spec=model_spec(TINY))
    save_checkpoint(root / "other.pt", model=tiny_net(OTHER), spec=model_spec(OTHER))
    return {"spec": spec_path, "checkpoint": root / "tiny.pt", "other": root / "other.pt"}


@pytest.fixture
def model_args(tiny) -> list[str]:
    """The options that make ``lsn infer`` / ``lsn eval`` use the tiny model."""
    return ["--model", str(tiny["spec"]), "--checkpoint", str(tiny["checkpoint"]),
            "--threads", "1"]


@pytest.fixture(scope="session")
def shared() -> Path:
    """The shared data folder with the KITTI frames (skip without it; fail under
    ``LSN_REQUIRE_DATA``)."""
    return require_shared_data("kitti_object", "kitti_raw", "kitti2015")


@pytest.fixture
def run_lsn(capsys):
    """``run_lsn(*argv) -> (code, stdout, stderr)`` through :func:`lsn.cli.main`."""

    def run(*argv: str) -> tuple[int, str, str]:
        capsys.readouterr()
        code = main([str(a) for a in argv])
        captured = capsys.readouterr()
        return code, captured.out, captured.err

    return run


@pytest.fixture
def small_pair(tmp_path) -> tuple[Path, Path]:
    """A small textured synthetic pair (48 x 64, right = left shifted by 4 px)."""
    rng = np.random.default_rng(0)
    left = (rng.random((48, 72, 3)) * 255).astype(np.uint8)
    paths = tmp_path / "left.png", tmp_path / "right.png"
    write_image(paths[0], left[:, 4:68])
    write_image(paths[1], left[:, 8:72])
    return paths


def assert_one_line_error(result, *fragments: str) -> None:
    """Exit code 2 and exactly one line on stderr containing every fragment."""
    code, _, err = result
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


@pytest.fixture
def measured():
    """Within the test lsn.fuse gives its confidence whatever the setting
    (:func:`lsn.pipeline.confidence_domain.measuring`): the tiny model's confidence, which it
    otherwise withholds (never measured), for the tests of how it is written."""
    from lsn.pipeline.confidence_domain import measuring

    with measuring():
        yield


def make_folder(root: Path, small_pair, names) -> Path:
    """A StereoFolder of ``small_pair`` (``left/NAME.png``, ``right/NAME.png``) once a name."""
    for name in names:
        for side, path in zip(("left", "right"), small_pair):
            (root / side).mkdir(parents=True, exist_ok=True)
            (root / side / f"{name}.png").write_bytes(path.read_bytes())
    return root
