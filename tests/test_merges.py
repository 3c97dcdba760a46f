"""lsn.MERGES: lsn.fuse's merge as a registered component (issue 30, item 1): the built-in rule
by name, spec or dict, bad specs refused by field, a merge object, and a third-party merge
found through the ``lsn.merges`` entry-point group."""

import sys

import numpy as np
import pytest

import lsn
from lsn.pipeline.confidence_domain import measuring
from lsn.merging.confidence_merge import ConfidenceMerge, confidence_merge
from lsn.pipeline.confidence import CLASSICAL_WEIGHT, LIDAR_WEIGHT, blend
from test_fusion import KW, pair  # noqa: F401  (the fixture)

PLUGIN = '''
from typing import Literal

from lsn import Spec
from lsn.merging.base import Merged


class NetworkOnlySpec(Spec):
    type: Literal["network-only"] = "network-only"


class NetworkOnly:
    """Keeps the network's disparity everywhere."""

    Spec = NetworkOnlySpec

    def __call__(self, network, classical, left=None, right=None, *, fill_holes=False,
                 network_confidence=None, lidar=None):
        return Merged(network.copy(), (network * 0).astype("uint8"))
'''


def test_the_rule_is_registered_and_the_learned_merge_is_fuses_default(pair):
    left, right, lidar = pair
    assert {"confidence", "learned"} <= set(lsn.MERGES.names())
    assert lsn.pipeline.fusion.MERGE == "learned"
    merge = lsn.MERGES.build({"type": "confidence", "min_network_confidence": 0.3})
    assert isinstance(merge, ConfidenceMerge) and merge.min_network_confidence == 0.3
    result = lsn.fuse(left, right, lidar, merge="confidence", return_details=True, **KW)
    # the rule at its defaults, applied to the two estimates fuse reports
    want = confidence_merge(result.network, result.classical, left, right,
                            network_confidence=result.network_confidence)
    np.testing.assert_array_equal(result.disparity, want.disparity)
    for merge in ({"type": "confidence"}, ConfidenceMerge()):
        np.testing.assert_array_equal(lsn.fuse(left, right, lidar, merge=merge, **KW),
                                      result.disparity)
    # the default: the shipped learned merge, which keeps the rule's choice but where its
    # model (an ensemble of three nets) is sure (the network above 1/2 + 0.3, the other
    # candidate below 1/2 - 0.3)
    default = lsn.fuse(left, right, lidar, **KW)
    np.testing.assert_array_equal(default, lsn.fuse(left, right, lidar, merge="learned", **KW))
    from lsn.merging.merge_model import shipped

    assert shipped().margin == (0.3, 0.3) and len(shipped().nets) == 3
    # without a Lidar (what it was not fitted for) the learned merge answers with the rule
    np.testing.assert_array_equal(lsn.fuse(left, right, None, **KW),
                                  lsn.fuse(left, right, None, merge="confidence", **KW))
    alone = lsn.fuse(left, right, None, return_details=True, **KW)
    ruled = lsn.fuse(left, right, None, merge="confidence", return_details=True, **KW)
    np.testing.assert_array_equal(alone.confidence, ruled.confidence)
    # a stricter gate on the network changes the result, as the rule says
    strict = lsn.fuse(left, right, lidar, merge={"type": "confidence",
                                                 "min_network_confidence": 1.0}, **KW)
    want = confidence_merge(result.network, result.classical, left, right,
                            network_confidence=result.network_confidence,
                            min_network_confidence=1.0)
    np.testing.assert_array_equal(strict, want.disparity)


def test_bad_merges_are_named(pair):
    left, right, lidar = pair
    with pytest.raises(lsn.SpecError, match="unknown merge 'confidense' at merge.type; did you "
                       "mean 'confidence'"):
        lsn.fuse(left, right, lidar, merge="confidense", **KW)
    with pytest.raises(lsn.SpecError, match="windw"):
        lsn.MERGES.build({"type": "confidence", "windw": 5})
    with pytest.raises(lsn.SpecError, match="min_confidence"):
        ConfidenceMerge(min_confidence=2.0)


def test_a_merge_object_is_called_with_both_estimates(pair):
    left, right, lidar = pair
    seen = {}

    def network_only(network, classical, left, right, *, fill_holes, network_confidence, lidar):
        seen.update(classical=classical, fill_holes=fill_holes, confidence=network_confidence,
                    lidar=lidar)
        return confidence_merge(network, None)

    result = lsn.fuse(left, right, lidar, merge=network_only, return_details=True, **KW)
    np.testing.assert_array_equal(result.disparity, result.network)
    assert seen["classical"] is not None and seen["fill_holes"] is False
    assert seen["confidence"].shape == lidar.shape
    # the Lidar that guided the matcher: the raw one less the points stereo contradicts
    assert seen["lidar"].shape == lidar.shape and set(np.unique(seen["lidar"])) <= {0.0, 4.0}


def test_only_a_merge_that_takes_score_is_asked_to_score(pair):
    """lsn.fuse passes ``score=True`` to a merge whose ``takes_score`` is True (the rule, the
    learned merge) with
    ``return_details=True`` only; a merge without the keyword is called as before and, giving
    no confidence, gets the pipeline's blend of c_net and the kept Lidar's and the matcher's
    agreement."""
    left, right, lidar = pair
    with measuring():  # a random network: its confidence is otherwise withheld
        default = lsn.fuse(left, right, lidar, merge="confidence", return_details=True, **KW)

    def plain(network, classical, left, right, *, fill_holes, network_confidence, lidar):
        return ConfidenceMerge()(network, classical, left, right, fill_holes=fill_holes,
                                 network_confidence=network_confidence, lidar=lidar)

    with measuring():
        result = lsn.fuse(left, right, lidar, merge=plain, return_details=True, **KW)
    np.testing.assert_array_equal(result.disparity, default.disparity)
    np.testing.assert_array_equal(result.source, default.source)
    kept = np.where(result.kept_left, result.lidar_left, 0.0)
    sure = np.where(result.classical.valid, result.classical.disparity, 0.0)
    want = blend(result.network_confidence, result.disparity, (kept, LIDAR_WEIGHT),
                 (sure, CLASSICAL_WEIGHT))
    np.testing.assert_allclose(result.confidence, want, atol=1e-6)
    seen = []

    class Watched(ConfidenceMerge):
        def __call__(self, *args, **kwargs):
            seen.append(kwargs.get("score"))
            return super().__call__(*args, **kwargs)

    scored = lsn.fuse(left, right, lidar, merge=Watched(), return_details=True, **KW)
    np.testing.assert_array_equal(scored.confidence, default.confidence)
    lsn.fuse(left, right, lidar, merge=Watched(), **KW)
    assert seen == [True, None]


def test_a_third_party_merge_through_its_entry_point(pair, tmp_path, monkeypatch):
    site = tmp_path / "site"
    site.mkdir()
    (site / "lsn_netmerge.py").write_text(PLUGIN)
    info = site / "lsn_netmerge-0.1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: lsn_netmerge\nVersion: 0.1.0\n")
    (info / "entry_points.txt").write_text("[lsn.merges]\nnetwork-only = lsn_netmerge:NetworkOnly\n")
    monkeypatch.syspath_prepend(str(site))
    lsn.MERGES.refresh()
    try:
        assert "network-only" in lsn.MERGES.names() and "lsn_netmerge" not in sys.modules
        left, right, lidar = pair
        result = lsn.fuse(left, right, lidar, merge="network-only", return_details=True, **KW)
        np.testing.assert_array_equal(result.disparity, result.network)
        assert lsn.MERGES.get("network-only").plugin == "lsn_netmerge 0.1.0"
    finally:
        sys.modules.pop("lsn_netmerge", None)
        monkeypatch.undo()
        lsn.MERGES.refresh()
