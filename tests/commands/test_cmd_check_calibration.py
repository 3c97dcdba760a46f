"""``lsn check-calibration`` (issue 31): the verdict on a real KITTI frame, its JSON, its
argument errors."""

import json

import numpy as np


def test_the_command_writes_its_json(shared, run_lsn, tmp_path):
    base = shared / "kitti_object" / "training"
    left, right = base / "image_2" / "000001.png", base / "image_3" / "000001.png"
    scan, calib = base / "velodyne" / "000001.bin", base / "calib" / "000001.txt"
    code, out, err = run_lsn("check-calibration", "--left", left, "--right", right, "--lidar",
                             scan, "--calib", calib, "--json", tmp_path / "check.json")
    assert code == 0, err
    assert out.startswith("ok: best correction rotation")
    found = json.loads((tmp_path / "check.json").read_text())
    assert found["verdict"] == "ok" and len(found["rotation_deg"]) == 3
    assert len(found["translation_m"]) == 3
    assert np.asarray(found["T_velo_to_cam_corrected"]).shape == (4, 4)
    code, _, err = run_lsn("check-calibration", "--left", left, "--right", right, "--lidar", scan)
    assert code != 0 and "--calib, --rig: give one" in err
