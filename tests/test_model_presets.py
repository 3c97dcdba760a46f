"""Every model preset builds (at its real size, on the meta device) and runs (at a toy size)."""

import pytest
import torch

import lsn
from lsn.encoders import DenseResNetEncoder, NoLidarEncoder, SparseConvEncoder
from lsn.config.presets import MODEL_PRESETS
from model_tiny import H, W, pair, shrink_preset

# exact parameter counts of the presets as built
PARAMETERS = {
    "lidarstereonet": 5_278_272,
    "lidarstereonet-lite": 128_248,
    "lidarstereonet-stereo-only": 5_224_768,      # PSMNet's 5.22M
    "lidarstereonet-early-fusion": 5_225_056,     # + 32 x 9 weights of the fourth channel
    "lidarstereonet-dense-lidar": 7_297_728,
    "lidarstereonet-guided": 5_278_272,           # gaussian guidance has no parameters
    "lidarstereonet-hint-plane": 5_279_136,       # + 32 x 27 of the hint channel
}


def n_params(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


# every registered preset, including those other parts of lsn add (feedback ablations, say:
# the paper's architecture with another training setup)
NAMES = sorted(MODEL_PRESETS.names())


def test_the_architecture_presets_are_registered():
    assert set(PARAMETERS) <= set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_preset_builds_with_its_parameter_count(name):
    # on the meta device: the real-size architecture with shapes only (no memory, no
    # initialisation); the counts and the component types are what is checked
    with torch.device("meta"):
        model = lsn.build_model(name)
    assert all(p.is_meta for p in model.parameters())
    assert n_params(model) == PARAMETERS.get(name, PARAMETERS["lidarstereonet"])
    lidar, head = model.lidar_encoder, model.matching
    kinds = {
        "lidarstereonet-stereo-only": (NoLidarEncoder, "late", "none"),
        "lidarstereonet-early-fusion": (NoLidarEncoder, "early", "none"),
        "lidarstereonet-dense-lidar": (DenseResNetEncoder, "late", "none"),
        "lidarstereonet-guided": (SparseConvEncoder, "late", "gaussian"),
        "lidarstereonet-hint-plane": (SparseConvEncoder, "late", "hint_plane"),
        "lidarstereonet-lite": (SparseConvEncoder, "late", lsn.config.models.LITE_GUIDANCE),
    }.get(name, (SparseConvEncoder, "late", "none"))
    assert (type(lidar), model.fusion, head.guidance) == kinds
    if name != "lidarstereonet-lite":
        assert head.max_disparity == 192 and head.stages == 3


@pytest.mark.parametrize("name", NAMES)
def test_preset_runs_a_forward_pass_on_a_tiny_image(name):
    torch.manual_seed(0)
    model = lsn.build_model(shrink_preset(name)).eval()
    left, right, lidar_l, lidar_r = pair(height=H + 3, width=W - 5)
    with torch.no_grad():
        out = model(left, right, lidar_l, lidar_r, both_views=True)
        stereo = model(left, right)
    for d in (out.left, out.right, stereo.left):
        assert d.shape == (1, 1, H + 3, W - 5)
        assert bool(torch.isfinite(d).all())
        assert float(d.min()) >= 0 and float(d.max()) <= 15 + 1e-4  # planes 0 .. 15 px


def test_lite_preset_trains_at_its_real_size():
    """The lite preset as shipped: one training step on a 32x64 batch of 2."""
    torch.manual_seed(0)
    model = lsn.build_model("lidarstereonet-lite").train()
    left, right, lidar_l, lidar_r = pair(batch=2)
    out = model(left, right, lidar_l, lidar_r)
    assert len(out.left_stages) == len(out.right_stages) == 1
    (out.left.mean() + out.right.mean()).backward()
    grads = [p.grad for p in model.parameters()]
    assert all(g is not None and bool(torch.isfinite(g).all()) for g in grads)
    assert model.matching.max_disparity == 96
