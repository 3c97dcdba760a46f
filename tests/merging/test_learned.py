"""The learned merge (lsn.merging): its evidence against brute force, its choice rule, its
training on separable samples, and lsn.fuse with it (issue 30)."""

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

import lsn
from lsn.pipeline.confidence_domain import measuring
from lsn.classical.base import ClassicalDisparity
from lsn.merging.base import CLASSICAL, FILL, NETWORK
from lsn.merging.evidence import FEATURES, LIDAR_REACH, evidence
from lsn.merging.fit import bad3, train
from lsn.merging.learned import LearnedMerge
from lsn.merging.merge_model import MergeNet, choose


def classical(disparity, valid, confidence=0.5):
    valid = np.asarray(valid, bool)
    return ClassicalDisparity(np.where(valid, disparity, 0).astype(np.float32),
                              np.where(valid, confidence, 0).astype(np.float32), valid)


def test_evidence_against_brute_force():
    rng = np.random.default_rng(0)
    left = rng.integers(0, 256, (12, 20), dtype=np.uint8)
    right = np.roll(left, -2, axis=1)
    network = np.full((12, 20), 2.0, np.float32)
    valid = np.ones((12, 20), bool)
    valid[:, :4] = False
    found = classical(np.full((12, 20), 7.0), valid)
    lidar = np.zeros((12, 20), np.float32)
    lidar[6, 10] = 5.0
    features, fill = evidence(network, found, left, right, np.full((12, 20), 0.8), lidar)
    assert features.shape == (12, 20, len(FEATURES)) and features.dtype == np.float32
    f = dict(zip(FEATURES, np.moveaxis(features, -1, 0)))
    np.testing.assert_allclose(f["network"], 2.0 / 20)     # a share of the width
    np.testing.assert_array_equal(fill, 7.0)  # the background fill of a constant map
    np.testing.assert_allclose(f["other"], 7.0 / 20)       # the classical value, or its fill
    np.testing.assert_allclose(f["gap"], 0.5)              # |2 - 7| / 10
    np.testing.assert_allclose(f["relative gap"], 2.0)     # 5 / 2, clipped at 2
    assert (f["classical valid"] == valid).all()
    np.testing.assert_allclose(f["classical confidence"], np.where(valid, 0.5, 0.0))
    # the Lidar channels: distance to the one point (capped at the reach), its gaps
    rows, cols = np.mgrid[:12, :20]
    distance = np.minimum(np.hypot(rows - 6, cols - 10), LIDAR_REACH) / LIDAR_REACH
    np.testing.assert_allclose(f["lidar distance"], distance, atol=1e-6)
    assert f["lidar gap network"][6, 10] == pytest.approx(0.3)     # |5 - 2| / 10
    assert f["lidar gap other"][6, 10] == pytest.approx(0.2)       # |5 - 7| / 10
    assert f["lidar relative gap network"][6, 10] == pytest.approx(0.6)   # 3 / 5
    assert f["lidar relative gap other"][6, 10] == pytest.approx(0.4)     # 2 / 5
    assert f["lidar gap network"][0, 0] == 5.0  # beyond the reach: nothing said
    # above the scan's first row in its column (column 10's is row 6), as a share of the
    # height; a column without a point is all above it
    assert f["above the lidar"][0, 10] == pytest.approx(0.5)
    assert f["above the lidar"][11, 10] == pytest.approx(-5 / 12)
    np.testing.assert_allclose(f["above the lidar"][:, 0], (12 - np.arange(12)) / 12)
    np.testing.assert_allclose(f["row"], rows / 12)
    # costs relative to the image's own median: a brighter pair (x 2) gives the same
    bright = evidence(network, found, left.astype(np.float32) * 2, right.astype(np.float32) * 2,
                      np.full((12, 20), 0.8), lidar)[0]
    for name in ("network cost", "other cost", "cost gap", "image gradient"):
        i = FEATURES.index(name)
        np.testing.assert_allclose(bright[..., i], features[..., i], rtol=1e-3, atol=1e-3)


def test_evidence_on_two_workers_is_the_evidence_on_one():
    """evidence() makes its two independent halves on torch's threads at once: the same
    features and fill, bit for bit, as on one thread, with and without a Lidar and a cost."""
    rng = np.random.default_rng(5)
    left = rng.integers(0, 256, (40, 64, 3), dtype=np.uint8)
    right = np.roll(left, -3, axis=1)
    network = rng.uniform(0, 12, (40, 64)).astype(np.float32)
    found = classical(rng.uniform(1, 12, (40, 64)), rng.random((40, 64)) > 0.3)
    lidar = np.where(rng.random((40, 64)) > 0.95, rng.uniform(1, 12, (40, 64)), 0.0)
    threads = torch.get_num_threads()
    for extra in ({"lidar": lidar}, {"lidar": None, "network_cost": np.ones((40, 64))}):
        try:
            torch.set_num_threads(1)
            one = evidence(network, found, left, right, np.full((40, 64), 0.5), **extra)
            torch.set_num_threads(2)
            two = evidence(network, found, left, right, np.full((40, 64), 0.5), **extra)
        finally:
            torch.set_num_threads(threads)
        np.testing.assert_array_equal(one[0], two[0])
        np.testing.assert_array_equal(one[1], two[1])


def test_choose_by_the_choice():
    network = np.array([[1.0, 2.0, 3.0, 4.0]], np.float32)
    found = classical(np.array([[10.0, 20.0, 0.0, 0.0]]), [[1, 1, 0, 0]])
    fill = np.full((1, 4), 9.0, np.float32)
    # heads (network, classical, fill) and the choice: take the network where above 1/2;
    # else the classical value where valid, the fill where not
    p = np.array([[[0.9, 0.2, 0.95, 0.8], [0.3, 0.8, 0.1, 0.4], [0.7, 0.9, 0.6, 0.6],
                   [0.2, 0.9, 0.4, 0.1]]], np.float32)
    out = choose(network, found, fill, p)
    assert out.disparity.tolist() == [[1.0, 20.0, 3.0, 9.0]]
    assert out.source.tolist() == [[NETWORK, CLASSICAL, NETWORK, FILL]]
    np.testing.assert_allclose(out.confidence, [[0.9, 0.8, 0.7, 0.4]])  # the taken head's
    assert choose(network, found, fill, p, fill_holes=True).disparity.tolist() == \
        [[1.0, 20.0, 9.0, 9.0]]


def test_choose_overrules_the_rule_by_a_margin_each_way():
    """Against a loop: where the rule took the network the choice takes the other candidate
    only below 1/2 - down; where it did not, the network only above 1/2 + up; one margin is
    both ways."""
    from lsn.merging.merge_model import margins

    rng = np.random.default_rng(0)
    shape = (6, 9)
    network = rng.uniform(1, 30, shape).astype(np.float32)
    found = classical(rng.uniform(1, 30, shape), rng.random(shape) < 0.6)
    fill = rng.uniform(1, 30, shape).astype(np.float32)
    p = rng.random(shape + (4,)).astype(np.float32)
    rule = rng.choice([NETWORK, CLASSICAL, FILL], shape).astype(np.uint8)
    for margin in (0.0, 0.2, (0.3, 0.1), (0.1, 0.4), (0.5, 0.5)):
        up, down = margins(margin)
        out = choose(network, found, fill, p, rule=rule, margin=margin)
        for i, j in np.ndindex(shape):
            other = CLASSICAL if found.valid[i, j] else FILL
            c = p[i, j, 3]
            took_net = c >= 0.5 - down if rule[i, j] == NETWORK else c > 0.5 + up
            assert out.source[i, j] == (NETWORK if took_net else other), (margin, i, j)
    assert margins(0.45) == (0.45, 0.45) and margins([0.3, 0.2]) == (0.3, 0.2)
    # (0.5, 0.5): never overruled, the rule's choice of the network or not everywhere
    np.testing.assert_array_equal(choose(network, found, fill, p, rule=rule,
                                         margin=(0.5, 0.5)).source == NETWORK, rule == NETWORK)


def test_choose_takes_the_likeliest_of_three():
    network = np.array([[1.0, 2.0, 3.0, 4.0]], np.float32)
    found = classical(np.array([[10.0, 20.0, 0.0, 0.0]]), [[1, 1, 0, 0]])
    fill = np.full((1, 4), 9.0, np.float32)
    # p of the network, the classical value, the fill; the fill counts only in holes, the
    # classical value only where valid
    p = np.array([[[0.9, 0.2, 0.95], [0.3, 0.8, 0.1], [0.7, 0.9, 0.6], [0.2, 0.9, 0.4]]],
                 np.float32)
    out = choose(network, found, fill, p)
    assert out.disparity.tolist() == [[1.0, 20.0, 3.0, 9.0]]
    assert out.source.tolist() == [[NETWORK, CLASSICAL, NETWORK, FILL]]
    np.testing.assert_allclose(out.confidence, [[0.9, 0.8, 0.7, 0.4]])
    # without a Lidar (fill_holes) every hole takes the fill, as the rule does
    assert choose(network, found, fill, p, fill_holes=True).disparity.tolist() == \
        [[1.0, 20.0, 9.0, 9.0]]
    # no classical value anywhere: nothing to fill from, the network everywhere
    none = classical(np.zeros((1, 4)), [[0, 0, 0, 0]])
    assert choose(network, none, fill, p).source.tolist() == [[NETWORK] * 4]


def test_oracle3_and_rights_against_brute_force():
    from lsn.merging.fit import SceneMaps, oracle3, rights

    rng = np.random.default_rng(0)
    shape = (6, 7)
    gt = rng.uniform(1, 30, shape).astype(np.float32)
    network = gt + rng.normal(0, 4, shape).astype(np.float32)
    valid = rng.random(shape) < 0.6
    found = classical(gt + rng.normal(0, 4, shape), valid)
    fill = (gt + rng.normal(0, 4, shape)).astype(np.float32)
    zeros = np.zeros(shape, np.float32)
    m = SceneMaps("s@64", "s", network, zeros, found, zeros.astype(np.uint8),
                  zeros.astype(np.uint8), None, network, zeros.astype(np.uint8), zeros, gt,
                  features=np.zeros(shape + (len(FEATURES),), np.float32), fill=fill)
    best, right = oracle3(m), rights(m)
    for i in range(shape[0]):
        for j in range(shape[1]):
            options = [network[i, j], found.disparity[i, j] if valid[i, j] else fill[i, j]]
            assert best[i, j] == min(options, key=lambda v: abs(v - gt[i, j]))
            assert right[i, j, 0] == (abs(network[i, j] - gt[i, j]) <= 3)
            assert right[i, j, 1] == (valid[i, j] and abs(found.disparity[i, j] - gt[i, j]) <= 3)
            assert right[i, j, 2] == (abs(fill[i, j] - gt[i, j]) <= 3)


def test_training_learns_which_estimate_is_right():
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(4000, len(FEATURES), generator=gen)
    labels = torch.stack([x[:, 0] > 0, x[:, 1] > 0.5, x[:, 2] < 0, x[:, 3] > x[:, 4]], 1).float()
    mask = torch.ones_like(labels)
    mask[::2, 1] = 0  # the classical label counts only where given
    mask[1::3, 3] = 0  # the choice only where the candidates disagree
    net = train(x, labels, mask, steps=200)
    with torch.no_grad():
        right = ((net(x) > 0).float() == labels).float().mean(0)
    assert right.min() > 0.95, right
    assert bad3(np.array([1.0, 5.0, 0.0]), np.array([1.0, 1.0, 0.0])) == 0.5


def test_fuse_with_a_learned_merge_reports_its_probability(tmp_path):
    from test_fusion import KW

    rng = np.random.default_rng(0)
    left = rng.integers(0, 256, (64, 128, 3), dtype=np.uint8)
    right = np.roll(left, -4, axis=1)
    lidar = np.zeros((64, 128), np.float32)
    lidar[::5, ::3] = 4.0
    torch.manual_seed(0)
    net = MergeNet()
    path = tmp_path / "merge.safetensors"
    save_file({k: v.contiguous() for k, v in net.state_dict().items()}, str(path))
    with measuring():  # a merge of the user's own: outside it, its confidence is withheld
        result = lsn.fuse(left, right, lidar, merge={"type": "learned", "weights": str(path)},
                          return_details=True, **KW)
    assert result.confidence.shape == lidar.shape
    assert 0 <= result.confidence.min() and result.confidence.max() <= 1
    took = result.source == CLASSICAL
    np.testing.assert_array_equal(result.disparity[took], result.classical.disparity[took])
    with pytest.raises(ValueError, match="weights: expected a learned merge's safetensors file"):
        LearnedMerge(str(tmp_path / "missing.safetensors"))
    # weights of another shape (issue 30's first, two-output merge) are refused by name
    old = {k: v for k, v in net.state_dict().items()}
    old["layers.4.weight"], old["layers.4.bias"] = old["layers.4.weight"][:2], old["layers.4.bias"][:2]
    save_file({k: v.contiguous() for k, v in old.items()}, str(tmp_path / "old.safetensors"))
    with pytest.raises(ValueError, match="is not a learned merge of 20 features and 3 or 4 "):
        LearnedMerge(str(tmp_path / "old.safetensors"))


def tiny_maps(name, group=None, seed=0, shape=(8, 12)):
    from lsn.merging.fit import SceneMaps

    rng = np.random.default_rng(seed)
    gt = rng.uniform(2, 20, shape).astype(np.float32)
    network = gt + rng.normal(0, 3, shape).astype(np.float32)
    found = classical(np.maximum(gt + rng.normal(0, 3, shape), 0.5), rng.random(shape) < 0.7)
    image = rng.integers(0, 256, shape + (3,), dtype=np.uint8)
    zeros = np.zeros(shape, np.float32)
    return SceneMaps(name, name.partition("@")[0], network, np.full(shape, 0.5, np.float32),
                     found, image, image, None, network, zeros.astype(np.uint8), zeros, gt,
                     group=group)


def test_the_held_out_groups_and_their_error_models():
    from lsn.merging.fit import error_model, folds, leave_one_group_out

    assert error_model("middlebury2003/cones@64#0") == "scanner"
    assert error_model("middlebury2003/cones@16~scanner-outliers#2") == "scanner-outliers"
    assert error_model("kitti2015_scans/000018_10@scan32") == "real"
    assert error_model("kitti_object/000000@holdout") == "real"
    maps = [tiny_maps("kitti2015_scans/000018_10@scan", "kitti2015_scans/drive_a", 0),
            tiny_maps("kitti2015_scans/000019_10@scan", "kitti2015_scans/drive_a", 1),
            tiny_maps("kitti2015_scans/000022_10@scan", "kitti2015_scans/drive_b", 2),
            tiny_maps("cones@64#0", None, 3), tiny_maps("cones@64~clean#0", None, 4),
            tiny_maps("venus@64#0", None, 5), tiny_maps("venus@64~clean#0", None, 6)]
    found = [(kind, name, [m.name for m in maps if held(m)]) for kind, name, held in folds(maps)]
    assert found == [
        ("drive", "kitti2015_scans/drive_a", [maps[0].name, maps[1].name]),
        ("drive", "kitti2015_scans/drive_b", [maps[2].name]),
        ("scene", "cones", ["cones@64#0", "cones@64~clean#0"]),
        ("scene", "venus", ["venus@64#0", "venus@64~clean#0"]),
        ("error model", "scanner", ["cones@64#0", "venus@64#0"]),
        ("error model", "clean", ["cones@64~clean#0", "venus@64~clean#0"])]
    held_out = leave_one_group_out(maps, pixels=50, steps=3)
    assert list(held_out.rows) == [f"{kind}/{name}" for kind, name, _ in found]
    for (kind, name, versions) in found:
        rows = held_out.rows[f"{kind}/{name}"]
        assert list(rows) == versions
        m = next(m for m in maps if m.name == versions[0])
        assert rows[versions[0]]["rule"] == bad3(m.rule, m.gt)
        assert rows[versions[0]]["network d1"] <= rows[versions[0]]["network"]  # D1 is stricter
    # the calibration pixels: from the drive and scene folds only, each version once
    taken = sum(len(p) for p, _ in held_out.taken["rule"].values())
    assert sum(a.size for p, _ in held_out.taken["rule"].values() for a in p) == 7 * 50
    assert taken == 3 * 7  # one array per version and source


def test_evidence_of_a_matcher_whose_valid_pixels_are_all_zero():
    """SGBM may keep pixels at 0 px: there is nothing to fill from (the network stands in),
    where fill_holes used to raise on the empty map."""
    shape = (6, 10)
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, shape, dtype=np.uint8)
    network = np.full(shape, 3.0, np.float32)
    found = classical(np.zeros(shape), np.ones(shape, bool))
    features, fill = evidence(network, found, image, image, np.full(shape, 0.5))
    np.testing.assert_array_equal(fill, network)
    assert np.isfinite(features).all()


def test_a_cache_of_maps_refuses_another_network(tmp_path, monkeypatch):
    """Issue 38: the merge's cache was keyed by scene and seed only; a changed network reused
    stale maps."""
    import json

    from lsn.merging import fit

    made = []
    maps = fit.version_maps(lambda seed: [], tmp_path)  # nothing to map: only the stamp
    assert maps == [] and json.loads((tmp_path / "stamp.json").read_text()) == fit.maps_stamp()
    fit.version_maps(lambda seed: made, tmp_path)  # the same stamp: accepted
    real = fit.maps_stamp()
    monkeypatch.setattr(fit, "maps_stamp", lambda: {**real, "network": "retrained weights"})
    with pytest.raises(ValueError, match="holds maps of another network"):
        fit.version_maps(lambda seed: made, tmp_path)


def test_the_merge_model_loads_on_the_cpu_under_any_default_device():
    """Built under ``torch.device("meta")`` (as tests/test_components.py builds every
    component), the model still holds its weights on the CPU: a meta model cached by
    ``shipped()`` broke every later merge."""
    from lsn.merging.merge_model import WEIGHTS, load_merge_model

    with torch.device("meta"):
        model = load_merge_model(WEIGHTS)
    weight = next(model.nets[0].parameters())
    assert weight.device.type == "cpu" and torch.isfinite(weight).all()


def test_the_probabilities_in_blocks_of_pixels_are_the_network_over_all_of_them(monkeypatch):
    """MergeModel.probabilities (blocks of PIXEL_BLOCK pixels, the standardisation folded into
    the first layer) against the shipped ensemble's MergeNets themselves on every pixel at
    once, their probabilities averaged: a frame of three blocks and a ragged last one."""
    from lsn.merging import merge_model

    monkeypatch.setattr(merge_model, "PIXEL_BLOCK", 100)
    model = merge_model.shipped()
    features = np.random.default_rng(3).normal(size=(13, 23, len(FEATURES))).astype(np.float32)
    got = model.probabilities(features)
    with torch.no_grad():
        flat = torch.from_numpy(features.reshape(-1, len(FEATURES)))
        want = torch.stack([torch.sigmoid(net(flat)) for net in model.nets]).mean(0)
    assert got.shape == (13, 23, want.shape[-1])
    np.testing.assert_allclose(got.reshape(-1, want.shape[-1]), want.numpy(), atol=1e-5)
    monkeypatch.setattr(merge_model, "PIXEL_BLOCK", 13 * 23)
    # one block: the same to float32 rounding (a matrix product's kernel may depend on its
    # number of rows: 1 of 1196 values 6e-8 apart on an AVX-512 host)
    np.testing.assert_allclose(model.probabilities(features), got, rtol=1e-6, atol=1e-12)


def test_the_maps_hold_the_rules_merge_whatever_the_default(tmp_path):
    """The maps a merge trains and is judged on hold the rule's merge (what the learned merge
    competes with and falls back to), not lsn.fuse's default: since the default became the
    learned merge, regenerated maps held the shipped learned merge (fitted on every tune
    group, the held-out ones too) as "the rule"."""
    from types import SimpleNamespace

    from test_fusion import KW

    from lsn.merging.confidence_merge import confidence_merge
    from lsn.merging.fit import scene_maps

    rng = np.random.default_rng(3)
    left = rng.integers(0, 256, (48, 96, 3), dtype=np.uint8)
    right = np.roll(left, -4, axis=1)
    lidar = np.zeros((48, 96), np.float32)
    lidar[20::4, ::3] = 4.0
    lidar[24::8, 1::9] = 30.0   # wrong points: the matcher and the network disagree there
    scene = SimpleNamespace(left=left, right=right, lidar_left=lidar, name="tiny@64#0",
                            gt=np.full((48, 96), 4.0, np.float32), seed=0)
    m = scene_maps(scene, **{k: v for k, v in KW.items() if k != "progress"})
    rule = confidence_merge(m.network, m.classical, m.left, m.right,
                            network_confidence=m.network_confidence)
    np.testing.assert_array_equal(m.source, rule.source)
    np.testing.assert_array_equal(m.rule, rule.disparity)


def test_an_ensembles_probabilities_are_the_mean_of_its_nets_and_its_file_round_trips(
        tmp_path, monkeypatch):
    """MergeModel over three nets: per pixel the mean of each net's sigmoid (in blocks and a
    ragged last one); ensemble_state writes numbered members that load_merge_model reads back
    to the same probabilities; a single net keeps the names files had before ensembles."""
    from lsn.merging import merge_model
    from lsn.merging.merge_model import MergeModel, ensemble_state, load_merge_model

    monkeypatch.setattr(merge_model, "PIXEL_BLOCK", 50)
    nets = []
    for seed in range(3):
        torch.manual_seed(seed)
        net = MergeNet(hidden=8)
        net.mean.normal_()
        net.std.uniform_(0.5, 2.0)
        nets.append(net.eval())
    features = np.random.default_rng(1).normal(size=(7, 31, len(FEATURES))).astype(np.float32)
    flat = torch.from_numpy(features.reshape(-1, len(FEATURES)))
    with torch.no_grad():
        want = torch.stack([torch.sigmoid(n(flat)) for n in nets]).mean(0).numpy()
    got = MergeModel(nets).probabilities(features)
    np.testing.assert_allclose(got.reshape(want.shape), want, atol=1e-6)
    assert sorted(ensemble_state(nets[:1])) == sorted(nets[0].state_dict())
    path = tmp_path / "merge.safetensors"
    save_file(ensemble_state(nets), str(path))
    (tmp_path / "merge.json").write_text('{"settings": {"hidden": 8, "margin": [0.3, 0.2]}}')
    loaded = load_merge_model(path)
    assert len(loaded.nets) == 3 and loaded.margin == (0.3, 0.2)
    np.testing.assert_array_equal(loaded.probabilities(features), got)
    save_file({**ensemble_state(nets[:1]), **ensemble_state(nets[1:])}, str(path))
    with pytest.raises(lsn.InputError, match="one net's tensors and numbered members'"):
        load_merge_model(path)
    with pytest.raises(lsn.InputError, match="nets: expected at least one MergeNet"):
        MergeModel([])


def test_train_members_draws_each_member_from_its_own_seed():
    """Member 0 is the single net of seed 0 (the same weights as train on samples of seed
    0); member 1 differs; members < 1 is refused by name."""
    from lsn.merging.fit import samples, train_members

    maps = [tiny_maps(f"s{seed}@64", seed=seed, shape=(16, 20)) for seed in range(2)]
    one = train(*samples(maps, 200), steps=5, hidden=8)
    members = train_members(maps, 200, 2, steps=5, hidden=8)
    for a, b in zip(one.state_dict().values(), members[0].state_dict().values()):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert not torch.equal(members[0].layers[0].weight, members[1].layers[0].weight)
    with pytest.raises(lsn.InputError, match="members: expected at least 1, got 0"):
        train_members(maps, 200, 0)
