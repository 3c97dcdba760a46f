"""A recording's own calibration (lsn.recordings.calibration, issue 40): the CameraInfo pair
and the tf tree of bags written here, against KITTI's calibration files; REP 103's optical
frames; what a bag lacks named once; the options that replace the bag's calibration."""

import argparse
from dataclasses import replace

import numpy as np
import pytest

from kitti_rig import kitti_raw
from ros_bags import (REP103_LINK_TO_OPTICAL, camera_info_msg, cloud_msg, image_msg,
                      kitti_ros_calibration, tf_msg, write_bag)
from lsn.commands import UsageError, infer
from lsn.recordings.calibration import (LINK_TO_OPTICAL, TransformTree, camera_info_topic,
                                        is_optical)
from lsn.rig import Rig

IMAGE, INFO, CLOUD, TF = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo",
                          "sensor_msgs/msg/PointCloud2", "tf2_msgs/msg/TFMessage")
LEFT, RIGHT = "/stereo/left/image_rect_color", "/stereo/right/image_rect_color"
OPTICAL = "stereo_left_optical_frame"


def pose(rotvec=(0.0, 0.0, 0.0), offset=(0.0, 0.0, 0.0)):
    from scipy.spatial.transform import Rotation

    out = np.eye(4)
    out[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    out[:3, 3] = offset
    return out


def recorded_bag(tmp_path, kind="ros2-mcap", *, tf=None, dynamic=(), infos=None,
                 image_frame=OPTICAL, topics=(LEFT, RIGHT), stamps=(1.0, 1.1)):
    """A bag of tiny images at ``stamps`` (s) on ``topics`` (the left stamped with
    ``image_frame``), a scan each, CameraInfo beside the image topics (``infos``: the
    (left, right) fields, default KITTI's; () for none), ``tf`` on /tf_static once and
    ``dynamic`` [(stamp, transforms)] on /tf."""
    rgb = np.zeros((12, 20, 3), np.uint8)
    points = np.zeros((3, 4), np.float32)
    kitti_left, kitti_right, kitti_tf = kitti_ros_calibration()
    infos = (kitti_left, kitti_right) if infos is None else infos
    tf = kitti_tf if tf is None else tf
    out = [("/tf_static", TF, stamps[0] - 0.5, lambda ts: tf_msg(ts, stamps[0] - 0.5, tf))]
    out = out if tf else []
    out += [("/tf", TF, s, lambda ts, s=s, t=t: tf_msg(ts, s, t)) for s, t in dynamic]
    for stamp in stamps:
        out += [(topics[0], IMAGE, stamp, lambda ts, s=stamp: image_msg(ts, s, rgb,
                                                                      frame_id=image_frame)),
                (topics[1], IMAGE, stamp, lambda ts, s=stamp: image_msg(ts, s, rgb)),
                ("/velodyne_points", CLOUD, stamp + 0.01,
                 lambda ts, s=stamp + 0.01: cloud_msg(ts, s, points))]
        for topic, info in zip(topics, infos):
            out.append((camera_info_topic(topic, IMAGE), INFO, stamp,
                        lambda ts, s=stamp, i=info: camera_info_msg(ts, s, frame_id=image_frame,
                                                                    **i)))
    return write_bag(tmp_path / ("rec.bag" if kind == "ros1" else "rec"), kind, out)


def bag_frames(bag, *options, topics=(LEFT, RIGHT), opened=None):
    """``lsn infer``'s frames of ``bag`` with ``options`` (infer._bag_frames; ``opened``, a
    list, gets the open bag)."""
    parser = argparse.ArgumentParser()
    infer.add_arguments(parser)
    args = parser.parse_args(["--bag", str(bag), "--left", topics[0], "--right", topics[1],
                              "--lidar", "/velodyne_points", *map(str, options)])
    return infer._bag_frames(args, opened)


def assert_projects_as_kitti(calibration, atol=1e-3):
    """The scan lands where KITTI's own calibration puts it, in both views (P T: px per m
    of the homogeneous point; 1e-3 of 700 px is float rounding of KITTI's 7 digits)."""
    kitti = kitti_raw()[3]
    for view in ("left", "right"):
        np.testing.assert_allclose(calibration.lidar_projection(view),
                                   kitti.lidar_projection(view), atol=atol)
    assert calibration.focal == kitti.focal
    assert calibration.baseline == pytest.approx(kitti.baseline, abs=1e-12)


def test_camera_info_beside_the_image_topic():
    assert camera_info_topic("/x/left/image_rect_color", IMAGE) == "/x/left/camera_info"
    assert camera_info_topic("/x/left/image_raw/compressed",
                             "sensor_msgs/msg/CompressedImage") == "/x/left/camera_info"
    assert camera_info_topic("/image_raw", IMAGE) == "/camera_info"
    assert is_optical("/zed_left_camera_optical_frame") and is_optical("cam_optical")
    assert not is_optical("camera_link") and not is_optical("optical_bench")


def test_link_to_optical_is_rep_103():
    """What drivers publish for camera_link -> camera_optical_frame; a point 5 m ahead of the
    camera, 1 m to its left and 2 m up is, in the optical frame, at z 5, x -1, y -2."""
    from scipy.spatial.transform import Rotation

    np.testing.assert_allclose(LINK_TO_OPTICAL[:3, :3],
                               Rotation.from_quat(REP103_LINK_TO_OPTICAL[1]).as_matrix(),
                               atol=1e-15)
    in_optical = np.linalg.inv(LINK_TO_OPTICAL) @ [5.0, 1.0, 2.0, 1.0]
    np.testing.assert_allclose(in_optical, [-1.0, -2.0, 5.0, 1.0], atol=1e-15)


def test_tree_chains_up_and_down():
    """base -> lidar, base -> arm -> camera: lidar to camera goes up to base and down; the
    reverse is its inverse; a frame of another tree is not connected; a loop is named."""
    tree = TransformTree()
    base_lidar, base_arm, arm_camera = (pose((0, 0, 0.3), (1, 0, 2)),
                                        pose((0.1, 0, 0), (0, 0.5, 1)),
                                        pose((0, -0.2, 0), (0.1, 0, 0)))
    tree.add("base", "/lidar", base_lidar, 0, True)
    tree.add("/base", "arm", base_arm, 0, True)
    tree.add("arm", "camera", arm_camera, 0, True)
    tree.add("map", "odom", pose(), 0, True)
    assert tree.chain("camera", "lidar") == ["lidar", "base", "arm", "camera"]
    want = np.linalg.inv(base_arm @ arm_camera) @ base_lidar
    np.testing.assert_allclose(tree.transform("camera", "/lidar"), want, atol=1e-12)
    np.testing.assert_allclose(tree.transform("lidar", "camera"), np.linalg.inv(want),
                               atol=1e-12)
    assert tree.is_static(tree.chain("camera", "lidar"))
    assert tree.chain("camera", "odom") is None and tree.chain("camera", "nowhere") is None
    tree.add("camera", "base", pose(), 0, True)
    with pytest.raises(ValueError, match="tf: the frames .* form a loop"):
        tree.chain("camera", "lidar")


def test_tf_is_interpolated_between_its_samples():
    """A /tf transform halfway between two samples: half the way and half the turn; before
    the first and after the last: those samples."""
    tree = TransformTree()
    tree.add("odom", "base", pose((0, 0, 0.4), (2.0, 0, 0)), 2_000_000_000, False)
    tree.add("odom", "base", pose((0, 0, 0.0), (0.0, 0, 0)), 1_000_000_000, False)
    assert not tree.is_static(["base", "odom"])
    np.testing.assert_allclose(tree.transform("odom", "base", 1_500_000_000),
                               pose((0, 0, 0.2), (1.0, 0, 0)), atol=1e-12)
    np.testing.assert_allclose(tree.transform("odom", "base", 0), pose(), atol=1e-12)
    np.testing.assert_allclose(tree.transform("odom", "base", 9_000_000_000),
                               pose((0, 0, 0.4), (2.0, 0, 0)), atol=1e-12)


@pytest.mark.parametrize("kind", ["ros1", "ros2-sqlite3", "ros2-mcap"])
@pytest.mark.parametrize("tree", ["link", "optical", "image in the link frame"])
def test_kitti_calibration_from_camera_info_and_tf(tmp_path, kind, tree, capsys):
    """KITTI's calibration written as a driver publishes it, read back: the scan projects as
    KITTI's files project it, whether the tree goes through the camera's link frame to its
    optical frame, straight to the optical frame, or ends at the link frame the image is
    stamped with (REP 103: the optical frame rotated from it, not the link frame itself)."""
    left, right, tf = kitti_ros_calibration(link=tree != "optical")
    image_frame = OPTICAL
    if tree == "image in the link frame":
        tf, image_frame = tf[:2], "stereo_left_link"  # no link -> optical transform
    frames = bag_frames(recorded_bag(tmp_path, kind, tf=tf, infos=(left, right),
                                     image_frame=image_frame))
    assert len(frames) == 2 and frames[0].rig is None
    assert frames[0].calibration is frames[1].calibration  # /tf_static: one for all
    assert_projects_as_kitti(frames[0].calibration)
    out = capsys.readouterr().out
    assert ("calibration from the bag: cameras /stereo/left/camera_info, /stereo/right/"
            "camera_info: rectified images (their topics are named image_rect*)") in out
    chain = {"link": f"velodyne -> base_link -> stereo_left_link -> {OPTICAL} by",
             "optical": f"velodyne -> base_link -> {OPTICAL} by /tf_static",
             "image in the link frame": "velodyne -> base_link -> stereo_left_link -> its "
                                        "optical frame (REP 103"}[tree]
    assert chain in out, out


def test_the_bag_is_opened_once_for_its_frames_and_calibration(tmp_path, monkeypatch):
    """lsn infer's frames of a recording and its calibration come through one opened reader
    (one AnyReader made, whatever reads: pairing, CameraInfo and tf, a frame's messages,
    the left image's frame_id), and the calibration is the one read from the path."""
    from lsn.recordings import bag as bags
    from lsn.recordings.calibration import read_recorded_calibration
    from lsn.recordings.writer import header_frame_id

    AnyReader, made = bags._rosbags(), []

    class Counted(AnyReader):
        def __init__(self, paths, *args, **kwargs):
            made.append(paths)
            super().__init__(paths, *args, **kwargs)

    path, opened = recorded_bag(tmp_path), []
    monkeypatch.setattr(bags, "_rosbags", lambda: Counted)
    frames = bag_frames(path, opened=opened)
    left, _, scan = frames[1].source()
    assert header_frame_id(opened[0], LEFT) == OPTICAL
    assert len(made) == 1 and left.shape == (12, 20, 3) and scan.shape == (3, 4)
    opened[0].close()
    through = read_recorded_calibration(path, LEFT, RIGHT, "/velodyne_points")  # its own
    assert len(made) == 2
    np.testing.assert_array_equal(frames[0].calibration.T_velo_to_cam,
                                  through.lidar_to_camera(0))
    np.testing.assert_array_equal(frames[0].calibration.P_left, through.left.P)


def test_taking_the_link_frame_for_the_optical_one_misses_the_image(tmp_path):
    """The mix-up REP 103 prevents: points ahead of the car are ahead of the camera in its
    optical frame (z 10-20 m) as lsn composes it from the link frame; had the link frame been
    taken for the optical one, their z (the depth a projection divides by) would be the link
    frame's height axis, within 4 m of 0: nowhere in the image."""
    _, _, tf = kitti_ros_calibration()
    frames = bag_frames(recorded_bag(tmp_path, tf=tf[:2], image_frame="stereo_left_link"))
    calibration = frames[0].calibration
    ahead = np.array([[10.0, 0.0, -1.0, 1.0], [20.0, 3.0, -1.0, 1.0]])  # Velodyne: x forward
    optical = (calibration.velo_to_rect @ ahead.T).T
    assert (optical[:, 2] > 9).all() and (np.abs(optical[:, 0]) < 4).all()
    link = (LINK_TO_OPTICAL @ optical.T).T  # the same points in the link frame's axes
    assert (np.abs(link[:, 2]) < 4).all() and (link[:, 0] > 9).all()


def test_raw_images_are_rectified_with_their_camera_info(tmp_path):
    """Raw image topics with distortion in their CameraInfo: the Rig of the pair, ROS's own
    rectification (R, P), equal to the rig it was written from; the tf is its Lidar."""
    _, raw, rotations, _ = kitti_raw()
    rig = Rig.from_opencv(**raw, rectification=rotations)
    infos = [dict(size=rig.size, K=K, D=D, R=R, P=P) for K, D, R, P in (
        (rig.K_left, rig.D_left, rig.R1, rig.P1), (rig.K_right, rig.D_right, rig.R2, rig.P2))]
    tf = [("base_link", "velodyne", pose()),
          ("base_link", OPTICAL, np.linalg.inv(rig.T_lidar_to_left))]
    topics = ("/stereo/left/image_raw", "/stereo/right/image_raw")
    frames = bag_frames(recorded_bag(tmp_path, tf=tf, infos=infos, topics=topics),
                        topics=topics)
    got = frames[0].rig
    assert frames[0].calibration is None and isinstance(got, Rig)
    for name in ("K_left", "D_left", "K_right", "D_right", "R1", "R2", "P1", "P2",
                 "T_lidar_to_left"):
        np.testing.assert_allclose(getattr(got, name), getattr(rig, name), atol=1e-9,
                                   err_msg=name)
    for view in ("left", "right"):  # R, T from ROS's rectification: KITTI's within 1e-6
        np.testing.assert_allclose(got.calibration.lidar_projection(view),
                                   rig.calibration.lidar_projection(view), atol=1e-3)
    # --rectified: the same topics used as they are, with their P
    frames = bag_frames(recorded_bag(tmp_path / "again", tf=tf, infos=infos, topics=topics),
                        "--rectified", topics=topics)
    assert frames[0].rig is None
    np.testing.assert_allclose(frames[0].calibration.P_left, rig.P1)


def test_undistorted_camera_info_is_rectified(tmp_path, capsys):
    """Topics not named image_rect, CameraInfo with P and D all 0: used as they are."""
    left, right, tf = kitti_ros_calibration()
    topics = ("/stereo/left/image", "/stereo/right/image")
    zero = [dict(info, D=np.zeros(5)) for info in (left, right)]
    frames = bag_frames(recorded_bag(tmp_path, tf=tf, infos=zero, topics=topics), topics=topics)
    assert_projects_as_kitti(frames[0].calibration)
    assert "rectified images (their CameraInfo have P and no distortion)" in (
        capsys.readouterr().out)


def test_tf_looked_up_at_each_frame(tmp_path, capsys):
    """The Velodyne's transform on /tf, moving (a Lidar on a turning mount): each frame's at
    its left stamp, interpolated between the samples around it."""
    left, right, tf = kitti_ros_calibration()
    static, (_, _, base_from_velo) = tf[1:], tf[0]
    moved = base_from_velo @ pose(offset=(0.0, 0.4, 0.0))
    dynamic = [(0.9, [("base_link", "velodyne", base_from_velo)]),
               (1.3, [("base_link", "velodyne", moved)])]
    frames = bag_frames(recorded_bag(tmp_path, "ros1", tf=static, dynamic=dynamic))
    first, second = (f.calibration.T_velo_to_cam for f in frames)
    # frame 1.0 s is a quarter of the way from 0.9 to 1.3 s (0.1 m along the Velodyne's y),
    # frame 1.1 s half of it (0.2 m): moved back, each projects as KITTI's
    for frame, moved_by in zip(frames, (0.1, 0.2)):
        back = frame.calibration.T_velo_to_cam @ pose(offset=(0.0, -moved_by, 0.0))
        assert_projects_as_kitti(replace(frame.calibration, T_velo_to_cam=back))
    np.testing.assert_allclose((np.linalg.inv(first) @ second)[:3, 3], [0.0, 0.1, 0.0],
                               atol=1e-9)
    assert "by /tf at each frame's left stamp" in capsys.readouterr().out


def test_options_replace_the_bags_calibration(tmp_path, capsys):
    """--lidar-extrinsic replaces the tf; --rig without a Lidar takes the bag's tf; --calib
    reads nothing from the bag; --left-info / --rectified with --rig or --calib are refused."""
    from lsn.rig import write_rig

    root, raw, rotations, _ = kitti_raw()
    # KITTI's calib_velo_to_cam.txt, composed to camera 2 by its CameraInfo's K (lsn.rig),
    # where the bag has no tf
    frames = bag_frames(recorded_bag(tmp_path / "no_tf", tf=[]), "--lidar-extrinsic",
                        root / "calib_velo_to_cam.txt")
    assert_projects_as_kitti(frames[0].calibration)
    assert "Lidar -> left camera of --lidar-extrinsic" in capsys.readouterr().out
    bag = recorded_bag(tmp_path)
    from_tf = bag_frames(bag)[0].calibration.T_velo_to_cam
    rig_file = tmp_path / "rig.yaml"
    write_rig(rig_file, Rig.from_opencv(**{**raw, "T_lidar_to_left": None},
                                        rectification=rotations))
    capsys.readouterr()
    frames = bag_frames(bag, "--rig", rig_file)
    assert frames[0].calibration is None and frames[0].rig.K_left[0, 0] == raw["K1"][0, 0]
    np.testing.assert_allclose(frames[0].rig.T_lidar_to_left, from_tf)
    assert "calibration from the bag: the rig of --rig; Lidar velodyne" in (
        capsys.readouterr().out)
    frames = bag_frames(bag, "--calib", root)
    assert frames[0].calibration is None and frames[0].rig is None
    assert "calibration from the bag" not in capsys.readouterr().out
    with pytest.raises(UsageError, match=r"--rectified: the cameras' calibration is "
                                         r"--calib's: give one"):
        bag_frames(bag, "--calib", root, "--rectified")
    with pytest.raises(UsageError, match=r"--left-info: the cameras' calibration is "
                                         r"--rig's"):
        bag_frames(bag, "--rig", rig_file, "--left-info", "/x")


def test_what_the_bag_lacks_is_named(tmp_path):
    """No CameraInfo, no transform between the cloud's and the image's frames, a CameraInfo
    topic that is not one, an uncalibrated camera: one error each, naming it."""
    with pytest.raises(UsageError, match=r"--lidar: projecting the scan needs the cameras' "
                                         r"calibration; the bag has no sensor_msgs/CameraInfo "
                                         r"on '/stereo/left/camera_info' and '/stereo/right/"
                                         r"camera_info' \(the bag's CameraInfo topics: none\)"):
        bag_frames(recorded_bag(tmp_path / "a", infos=()))
    _, _, tf = kitti_ros_calibration()
    with pytest.raises(ValueError, match=r"--lidar: no transform from the cloud's frame "
                                         r"'velodyne' to the left image's frame "
                                         rf"'{OPTICAL}' in the bag's /tf_static or /tf \('velo"
                                         r"dyne' in none of its transforms; its frames: "
                                         r"base_link, stereo_left_link, stereo_left_optical"):
        bag_frames(recorded_bag(tmp_path / "b", tf=tf[1:]))
    bag = recorded_bag(tmp_path / "c")
    with pytest.raises(ValueError, match=r"--left-info: topic '/velodyne_points' is "
                                         r"sensor_msgs/msg/PointCloud2; expected sensor_msgs/"
                                         r"msg/CameraInfo. The bag's CameraInfo topics: "
                                         r"/stereo/left/camera_info, /stereo/right/camera_info"):
        bag_frames(bag, "--left-info", "/velodyne_points")
    left, right, _ = kitti_ros_calibration()
    with pytest.raises(ValueError, match=r"--right-info '/stereo/right/camera_info': expected "
                                         r"a calibrated camera, got K all 0"):
        bag_frames(recorded_bag(tmp_path / "d", infos=(left, dict(right, K=np.zeros((3, 3))))))
