"""lsn.fuse gives its confidence only where its calibration was measured (issue 38)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

import lsn
from lsn.pipeline import confidence_domain
from lsn.pipeline.confidence_domain import network_digest, setting, withheld
from lsn.pipeline.fusion import CLASSICAL_MATCHER, GUIDE_LIDAR, MERGE, MODEL
from model_tiny import tiny_model
from pairs import shifted_pair


def _defaults(net, **changed):
    options = dict(classical=CLASSICAL_MATCHER, merge=MERGE, scale=1.0, lidar=True,
                   guide_lidar=GUIDE_LIDAR, bf16=False, clean_lidar=None)
    options.update(changed)
    classical, merge = options.pop("classical"), options.pop("merge")
    return setting(net, classical, merge, **options)


def test_the_digest_follows_the_weights_not_the_object():
    a, b = tiny_model(seed=0), tiny_model(seed=0)
    assert network_digest(a) == network_digest(b)
    with torch.no_grad():
        next(b.parameters()).view(-1)[0] += 1e-6
    assert network_digest(a) != network_digest(b)
    assert network_digest(a) != network_digest(tiny_model(seed=1))


def test_a_setting_names_only_what_the_call_uses():
    net = tiny_model()
    plain = _defaults(net)
    assert plain["classical"]["type"] == "census-sgm" and plain["merge"]["type"] == "learned"
    # the matcher's device changes where it runs, not what it computes
    assert _defaults(net, classical={"type": "census-sgm", "device": "cpu"}) == plain
    # a built merge is described by its spec, as its name is
    assert _defaults(net, merge=lsn.MERGES.build(MERGE)) == plain
    assert _defaults(net, classical=None)["merge"] is None
    assert _defaults(net, classical=None)["guide_lidar"] is None
    assert _defaults(net, lidar=False)["guide_lidar"] is None
    assert _defaults(net, clean_lidar=False) == plain  # the network's own default, said


def test_withheld_says_why():
    net = tiny_model()
    call = _defaults(net)
    records = ({"setting": call, "ece": {"driving": 0.02, "indoor": 0.03}, "holds": True},)
    assert withheld(call, records) is None
    failing = ({**records[0], "holds": False, "ece": {"driving": 0.09, "indoor": 0.03}},)
    assert "does not hold (ECE driving 0.090" in withheld(call, failing)
    reason = withheld(_defaults(net, classical="sgbm"), records)
    assert reason == ("its calibration was not measured with classical sgbm (measured: "
                      "census-sgm)")
    other = withheld(_defaults(tiny_model(seed=1), scale=0.5), records)
    assert "network weights sha256" in other and "scale 0.5 (measured: 1.0)" in other
    assert withheld(call, ()) == "no setting's calibration is recorded"


def test_the_shipped_defaults_are_measured_and_hold():
    """The shipped network at lsn.fuse's defaults is a recorded setting that holds: a
    retrained network or a changed default without a new measurement fails here."""
    net = lsn.create_model(MODEL, pretrained=True).eval()
    assert withheld(_defaults(net)) is None
    records = {r["name"]: r for r in confidence_domain.measured()}
    assert records["defaults"]["holds"]
    assert max(records["defaults"]["ece"].values()) <= confidence_domain.MAX_ECE


def _pair(height=32, width=64):
    """A textured pair 3 px apart and a sparse Lidar map of that disparity."""
    left, right, truth = shifted_pair(3, height, width)
    lidar = np.zeros_like(truth)
    lidar[::4, 5::5] = truth[::4, 5::5]
    return left, right, lidar


def test_fuse_withholds_the_confidence_outside_what_was_measured(monkeypatch):
    """A user's own weights (here random ones) get no confidence: None, a warning, and the
    reason in FuseResult; measured and holding, the same call gets it."""
    left, right, lidar = _pair()
    net = tiny_model().eval()
    kw = dict(model=net, progress=False, return_details=True, guide_lidar="raw")
    with pytest.warns(UserWarning, match="confidence is withheld.*network weights"):
        result = lsn.fuse(left, right, lidar, **kw)
    assert result.confidence is None
    assert result.confidence_withheld.startswith("its calibration was not measured with")
    recorded = ({"setting": _defaults(net, guide_lidar="raw"), "ece": {"driving": 0.01},
                 "holds": True},)
    monkeypatch.setattr(confidence_domain, "measured", lambda: recorded)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        given = lsn.fuse(left, right, lidar, **kw)
    assert given.confidence_withheld is None and given.confidence.shape == (32, 64)
    np.testing.assert_array_equal(given.disparity, result.disparity)  # only the confidence
    with confidence_domain.measuring():  # the benchmark that measures it sees it everywhere
        measured = lsn.fuse(left, right, lidar, **dict(kw, classical="sgbm"))
    assert measured.confidence is not None and measured.confidence_withheld is not None


def test_a_plugin_merge_keeps_its_own_confidence():
    left, right, lidar = _pair()

    class Plugin:  # a merge from outside lsn that gives its own confidence
        def __call__(self, network, classical, left, right, **kwargs):
            from lsn.merging.base import Merged

            return Merged(network.copy(), np.zeros(network.shape, np.uint8),
                          np.full(network.shape, 0.5, np.float32))

    Plugin.__module__ = "my_plugin"
    result = lsn.fuse(left, right, lidar, model=tiny_model().eval(), merge=Plugin(),
                      progress=False, return_details=True)
    assert result.confidence_withheld is None
    np.testing.assert_array_equal(result.confidence, 0.5)


def test_the_shipped_merge_says_what_it_was_fitted_for():
    import hashlib

    from lsn.merging.merge_model import shipped

    weights = Path(lsn.__file__).parent / "weights" / f"{MODEL}.safetensors"
    fitted = shipped().fitted_for
    digest = hashlib.sha256(weights.read_bytes()).hexdigest()
    assert digest in fitted["network"] and fitted["classical"] == CLASSICAL_MATCHER
    assert fitted["guide_lidar"] == GUIDE_LIDAR and fitted["scale"] == 1.0


def test_fuse_at_its_defaults_gives_the_confidence_and_withholds_the_blend():
    """The shipped network at lsn.fuse's defaults: a confidence, no warning; without a
    matcher the blend, measured and not calibrated (ECE 0.44 on tune), is withheld."""
    left, right, lidar = _pair(48, 160)
    kw = dict(progress=False, return_details=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = lsn.fuse(left, right, lidar, **kw)
    assert result.confidence is not None and result.confidence_withheld is None
    with pytest.warns(UserWarning, match="measured in this setting and does not hold"):
        blended = lsn.fuse(left, right, lidar, classical=None, **kw)
    assert blended.confidence is None
