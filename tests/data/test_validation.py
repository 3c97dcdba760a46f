"""The validation protocol: real scenes in a tune and a report split, simulated and held-out
Lidar, reproducible."""

import ast
import inspect
from pathlib import Path

import numpy as np
import pytest

import lsn
import lsn.data.validation as validation
from lsn.data.kitti import KittiObject
from lsn.data.noise import lidar_noise_spec
from lsn.data.validation import (GROUND_TRUTH_SCENES, REPORT_SCENES, TUNE_SCENES,
                                 describe, scene_names, scene_seed, split_of,
                                 validation_scenes)
from shared_data import DATA, needs_shared_data

needs_data = needs_shared_data()


@pytest.fixture(scope="module")
def scenes():
    """Every scene of both splits but the driving frames with their scans (a test of their
    own, :func:`test_driving_frames_with_their_scans`)."""
    names = [n for n in scene_names(split="all") if not n.startswith("kitti2015_scans/")]
    return {scene.name: scene for scene in validation_scenes(split="all", names=names)}


def test_driving_frames_are_split_by_drive():
    drives = validation.SCAN_DRIVES
    assert not set(validation.TUNE_DRIVES) & set(validation.REPORT_DRIVES)
    assert sorted(validation.TUNE_DRIVES + validation.REPORT_DRIVES) == sorted(drives)
    tune = [s for s in TUNE_SCENES if s.startswith("kitti2015_scans/")]
    report = [s for s in REPORT_SCENES if s.startswith("kitti2015_scans/")]
    assert (len(tune), len(report)) == (21, 19)  # about half each
    # KITTI 2015's frame 000046 is drive 0017's: the drive goes where the frame already is
    assert "kitti2015_scans/000046_10" in report and "kitti2015/000046_10" in REPORT_SCENES
    assert split_of("kitti2015_scans/000018_10@scan16") == "tune"


@needs_shared_data("kitti2015_scans")
def test_the_drives_are_the_datas_own():
    from lsn.data.kitti import read_mapping

    rows = read_mapping(DATA / "kitti2015_scans" / "mapping.txt")
    by_drive: dict[str, list[str]] = {}
    for name, _, drive, _ in rows:
        by_drive.setdefault(drive.removesuffix("_sync"), []).append(name)
    assert by_drive == {d: list(f) for d, f in validation.SCAN_DRIVES.items()}


@needs_shared_data("kitti2015_scans")
def test_driving_frames_with_their_scans():
    found = validation_scenes(names=["kitti2015_scans/000018_10"])
    assert [s.name for s in found] == [f"kitti2015_scans/000018_10@scan{n}" for n in
                                       ("", "32", "16")]
    full, half, quarter = found
    assert all(s.group == "kitti2015_scans/2011_09_26_drive_0013" for s in found)
    assert full.points.shape == (18843, 4) and full.split == "tune" and full.seed is None
    # thinned by beam: about a half and a quarter of the points, each a subset of the scan
    assert 0.45 < len(half.points) / len(full.points) < 0.55
    assert 0.2 < len(quarter.points) / len(full.points) < 0.3
    rows = {tuple(p) for p in full.points.tolist()}
    assert all(tuple(p) in rows for p in quarter.points[::97].tolist())
    # the map is the scan projected with the day's calibration (what lsn.fuse does with it)
    from lsn.data.geometry import lidar_to_disparity

    again = lidar_to_disparity(full.points, full.calibration, *full.gt.shape)[0]
    np.testing.assert_array_equal(again, full.lidar_left)
    assert full.lidar_input()["calibration"] is full.calibration
    known = (full.lidar_left > 0) & (full.gt > 0)
    error = np.abs(full.lidar_left[known] - full.gt[known])
    assert np.median(error) < 0.3 and (error < 3).mean() > 0.9  # the README's check
    assert full.objects.shape == full.gt.shape and set(np.unique(full.objects)) == {0, 1}
    report = validation_scenes(split="report", names=["kitti2015_scans/000046_10@scan"])[0]
    assert report.split == "report" and report.group.endswith("drive_0017")


def test_the_splits_share_no_scene_and_each_has_every_kind():
    assert not set(TUNE_SCENES) & set(REPORT_SCENES)
    assert len(set(TUNE_SCENES + REPORT_SCENES)) == len(TUNE_SCENES) + len(REPORT_SCENES) == 65
    assert len(GROUND_TRUTH_SCENES) == 23 and len(validation.SCAN_SCENES) == 40
    for split in (TUNE_SCENES, REPORT_SCENES):
        kinds = [s.partition("/")[0] for s in split]
        assert kinds.count("kitti_object") == 1  # one of the two real scans each
        assert any(k in ("kitti2012", "kitti2015") for k in kinds)  # driving
        assert any(k.startswith("middlebury") for k in kinds)  # indoor
    new = [s for s in REPORT_SCENES if s not in validation.SEEN_BEFORE_THE_SPLIT]
    assert len(new) == 13 + 19
    assert all(s.startswith(("middlebury", "kitti2015_scans/")) for s in new)
    tune, report = scene_names(), scene_names(split="report")
    assert not {n.partition("@")[0] for n in tune} & {n.partition("@")[0] for n in report}
    assert sorted(scene_names(split="all")) == sorted(tune + report)
    assert split_of("kitti2015/000046_10@16") == "report" and split_of("eth3d/terrace_2s") == "tune"


def test_choosing_code_reads_only_the_tune_split():
    """The tune split is the default, and nothing in lsn/ but the protocol names the report
    split: a default chosen in lsn/ cannot have read it."""
    for fn in (validation_scenes, scene_names):
        assert inspect.signature(fn).parameters["split"].default == "tune"
    package = Path(lsn.__file__).parent
    protocol = {"validation_scenes", "scene_names"}
    for path in package.rglob("*.py"):
        if path == Path(validation.__file__):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            name = getattr(node, "id", getattr(node, "attr", None))
            assert name not in ("REPORT_SCENES", "SPLITS", "SEEN_BEFORE_THE_SPLIT", "split_of"), (
                f"{path}:{node.lineno} reads {name}")
            if isinstance(node, ast.Call):
                called = getattr(node.func, "id", getattr(node.func, "attr", None))
                for keyword in node.keywords if called in protocol else ():
                    assert keyword.arg != "split" or (
                        isinstance(keyword.value, ast.Constant) and keyword.value.value == "tune"
                    ), f"{path}:{node.lineno} calls {called} with a split other than tune"


@needs_data
def test_both_splits_at_native_size(scenes):
    assert len(scenes) == 23 * 2 + 2 * 3
    assert sum(name.endswith("@holdout") for name in scenes) == 2
    for scene in scenes.values():
        height, width = scene.gt.shape
        assert scene.left.shape == scene.right.shape == (height, width, 3), scene.name
        assert scene.left.dtype == np.uint8 and scene.lidar_left.dtype == np.float32
        assert scene.lidar_left.shape == (height, width) and scene.gt.dtype == np.float32
        assert scene.focal > 0 and scene.baseline > 0
        assert (scene.gt > 0).any() and float(scene.gt.min()) >= 0
        assert describe(scene).startswith(f"{scene.name}: {height} x {width} (H x W), Lidar ")
    assert scenes["middlebury2003/cones@64"].gt.shape == (375, 450)
    assert scenes["kitti2012/000070_10@16"].gt.shape == (376, 1241)
    assert scenes["middlebury2001/map@64"].gt.shape == (216, 284)
    assert scenes["middlebury2005_2006_third/Dolls@16"].gt.shape == (370, 463)
    assert {s.split for s in scenes.values()} == {"tune", "report"}
    # third size: value / 3; the 2001 originals leave a 10 px border out, as their evaluation
    dolls, sawtooth = scenes["middlebury2005_2006_third/Dolls@64"], scenes[
        "middlebury2001/sawtooth@64"]
    assert 60 < dolls.gt.max() < 80 and 15 < sawtooth.gt.max() < 20
    assert not sawtooth.gt[:10].any() and (sawtooth.gt[10:-10, 10:-10] > 0).all()
    with_noc = {s.scene for s in scenes.values() if s.gt_noc is not None}
    assert with_noc == {s for s in GROUND_TRUTH_SCENES
                        if not s.startswith(("eth3d", "kitti2015"))}
    for scene in scenes.values():
        if scene.gt_noc is not None:  # a subset of the judged pixels, the same values there
            noc = scene.gt_noc > 0
            assert (scene.gt[noc] > 0).all() and 0.7 < noc.sum() / (scene.gt > 0).sum() < 1


@needs_data
def test_simulated_lidar_density_and_labels(scenes):
    for base in GROUND_TRUTH_SCENES:
        dense, sparse = scenes[f"{base}@64"], scenes[f"{base}@16"]
        assert (dense.lines, sparse.lines) == (64, 16)
        density = [float((s.lidar_left > 0).mean()) for s in (dense, sparse)]
        assert 0.02 < density[0] < 0.2 and 0.005 < density[1] < 0.05, (base, density)
        assert density[0] > 3 * density[1], (base, density)
        for scene in (dense, sparse):
            points = scene.lidar_left > 0
            wrong = scene.lidar_wrong
            assert wrong.dtype == np.bool_ and wrong.shape == points.shape
            assert not (wrong & ~points).any()  # labels only on input points
            assert 0 < wrong[points].mean() < 0.6, scene.name
            # An input point labelled right is within the simulator's tolerance of the truth.
            right = points & ~wrong & (scene.gt > 0)
            assert np.abs(scene.lidar_left - scene.gt)[right].max() <= 1.0


@needs_data
def test_held_out_beams_partition_the_real_scan(scenes):
    objects = KittiObject(DATA / "kitti_object")
    for frame in ("000000", "000001"):
        scene = scenes[f"kitti_object/{frame}@holdout"]
        assert scene.lines == 64 and scene.lidar_wrong is None and scene.seed is None
        for n in (32, 16):  # thinned: fewer of the same points, judged on the same beams
            thin = scenes[f"kitti_object/{frame}@holdout{n}"]
            assert thin.lines == n and np.array_equal(thin.gt, scene.gt)
            share = (thin.lidar_left > 0).sum() / (scene.lidar_left > 0).sum()
            assert abs(share - n / 64) < 0.1, (n, share)
            # the full scan's z-buffer kept the nearest of a pixel's points (where the full scan
            # removed a hidden point, the thin one may lack the neighbours that hide it)
            kept = (thin.lidar_left > 0) & (scene.lidar_left > 0)
            assert (thin.lidar_left[kept] <= scene.lidar_left[kept]).all()
            assert (thin.lidar_left[kept] == scene.lidar_left[kept]).mean() > 0.99
        lidar, gt = scene.lidar_left > 0, scene.gt > 0
        assert not (lidar & gt).any()  # no judged pixel is given
        assert 0.02 < lidar.mean() < 0.05 and 0.003 < gt.mean() < 0.02
        whole = objects[objects.names.index(frame)]["lidar_left"][0].numpy()
        full = whole > 0
        # the truth is what the whole scan's hidden-point test keeps, as it kept it
        np.testing.assert_allclose(scene.gt[gt], whole[gt], atol=1e-4)
        # together: the whole scan, but for the points the whole scan's nearer points hide and
        # remove (lsn.data.visibility) that the held-out beams or the input alone keep
        assert not (full & ~(lidar | gt)).any()
        assert ((lidar | gt) & ~full).sum() < 0.02 * full.sum()
    every_other = validation_scenes(names=["kitti_object/000000"], holdout_every=2)[0]
    assert (every_other.gt > 0).mean() > 2 * (scenes["kitti_object/000000@holdout"].gt > 0).mean()


@needs_data
def test_reproducible_seeds_per_scene(scenes):
    again = validation_scenes(names=["middlebury2001/venus"])
    assert [s.name for s in again] == ["middlebury2001/venus@64", "middlebury2001/venus@16"]
    for scene in again:  # the seed follows the name, not the order of loading
        np.testing.assert_array_equal(scene.lidar_left, scenes[scene.name].lidar_left)
        np.testing.assert_array_equal(scene.lidar_wrong, scenes[scene.name].lidar_wrong)
        np.testing.assert_array_equal(scene.left, scenes[scene.name].left)
    other = validation_scenes(names=["middlebury2001/venus@64"], seed=1)[0]
    assert not np.array_equal(other.lidar_left, again[0].lidar_left)
    assert not np.array_equal(again[0].lidar_left > 0, again[1].lidar_left > 0)
    only = validation_scenes(names=["eth3d/terrace_2s"], lines=(32,))
    assert [s.name for s in only] == ["eth3d/terrace_2s@32"] and only[0].lines == 32


@needs_data
def test_another_error_model_names_its_scenes():
    names = scene_names(noise="scanner-outliers")
    assert names[0] == "middlebury2001/venus@64~scanner-outliers"
    assert "kitti_object/000000@holdout" in names  # real scans are as they are
    outliers = validation_scenes(names=["middlebury2003/cones@64~scanner-outliers"],
                                 noise="scanner-outliers")[0]
    usual = validation_scenes(names=["middlebury2003/cones@64"])[0]
    wrong = [s.lidar_wrong[s.lidar_left > 0].mean() for s in (outliers, usual)]
    assert wrong[0] > wrong[1] + 0.02  # 15% outliers against 3%
    assert split_of(outliers.name) == "tune"
    with pytest.raises(ValueError, match="noise: expected a Lidar noise preset"):
        validation_scenes(names=["middlebury2003/cones"], noise="scaner")


def test_scene_names_and_seeds_are_stable():
    assert scene_names(lines=(8,))[:2] == ["middlebury2001/venus@8", "middlebury2003/cones@8"]
    names = scene_names()
    assert names[names.index("kitti_object/000000@holdout"):][:4] == [
        "kitti_object/000000@holdout", "kitti_object/000000@holdout32",
        "kitti_object/000000@holdout16", "kitti2015_scans/000018_10@scan"]
    assert names[-1] == "kitti2015_scans/000086_10@scan16"
    assert scene_names(split="report", real_lines=(64,))[-1] == "kitti2015_scans/000069_10@scan"
    # CRC-32 of the name, not Python's per-process hash(): the same numbers in every run.
    assert scene_seed(0, "middlebury2001/venus@64").entropy == [0, 3794897975]
    assert lidar_noise_spec(validation.NOISE).outliers.fraction == 0.03


def test_arguments_and_missing_data_are_named(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="names: unknown validation scene"):
        validation_scenes(tmp_path, names=["middlebury2003/conez"])
    with pytest.raises(ValueError, match=r"in the tune split \(kitti2015/000046_10: in the "
                       r"report split; pass split=\)"):
        validation_scenes(tmp_path, names=["kitti2015/000046_10"])
    with pytest.raises(ValueError, match="split: expected one of tune, report, all, got 'test'"):
        validation_scenes(tmp_path, split="test")
    with pytest.raises(ValueError, match="lines: expected beam counts from 1 to 64"):
        validation_scenes(tmp_path, lines=(0,))
    with pytest.raises(ValueError, match="holdout_every: expected an integer >= 2"):
        validation_scenes(tmp_path, holdout_every=1)
    with pytest.raises(FileNotFoundError, match="root: .* lacks the validation folder"):
        validation_scenes(tmp_path)
    (tmp_path / "eth3d").mkdir()
    with pytest.raises(FileNotFoundError, match=r"lacks the validation folder\(s\) \['eth3d'\]"):
        validation_scenes(tmp_path / "missing", names=["eth3d/terrace_2s"])
    monkeypatch.setattr(validation, "sample_data_dir", lambda: None)
    with pytest.raises(FileNotFoundError, match="root: no sample data folder found"):
        validation_scenes()


@needs_data
def test_a_training_frame_gets_held_out_beams_as_sparse_labels(scenes):
    """holdout_scenes on any scan dataset: a kitti_raw_train frame (a training frame, in
    neither split) as the object frames are made, and the object frame as the split has it."""
    from lsn.data.kitti import KittiRaw
    from lsn.data.validation import holdout_scenes

    raw = KittiRaw(DATA / "kitti_raw_train")
    scene, thin = holdout_scenes(raw, 0, real_lines=(64, 16), name="train/frame")
    assert (scene.name, thin.name, scene.split) == ("train/frame@holdout",
                                                     "train/frame@holdout16", "train")
    lidar, gt = scene.lidar_left > 0, scene.gt > 0
    assert not (lidar & gt).any() and 0.02 < lidar.mean() < 0.05 and 0.003 < gt.mean() < 0.02
    assert (thin.lidar_left > 0).sum() < 0.4 * lidar.sum() and np.array_equal(thin.gt, scene.gt)
    objects = KittiObject(DATA / "kitti_object")
    again = holdout_scenes(objects, objects.names.index("000000"), real_lines=(64,),
                           name="kitti_object/000000")[0]
    want = scenes["kitti_object/000000@holdout"]
    assert again.split == "tune" and np.array_equal(again.gt, want.gt)
    assert np.array_equal(again.lidar_left, want.lidar_left)
