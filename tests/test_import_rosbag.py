"""'warpsplat import --format rosbag' on ROS 1 and ROS 2 bags written here with rosbags from the tiny
traverse (stereo images raw and compressed, camera_info, odometry, /tf and /tf_static): frames, poses
and camera come back, poses are interpolated between samples, unrectified pairs are rectified from
camera_info, the result maps, and damaged bags are refused in one line naming the topic or frame."""

from __future__ import annotations

import numpy as np
import pytest
from import_sources import (CAMERA_FRAME, FAST_MAP, LEFT, LEFT_INFO, RIGHT, RIGHT_INFO, T_BASE_CAMERA,
                            assert_gives_back, assert_nothing_left, assert_refused, rectified_reference, run_import,
                            write_bag)
from scipy.spatial.transform import Rotation

from warpsplat.cli import main
from warpsplat.dataset import TraverseDataset

STEREO = ["--left", LEFT, "--right", RIGHT]


@pytest.fixture(scope="module")
def bags(tiny_frames, tmp_path_factory):
    """A ROS 1 bag with raw images and a ROS 2 bag with compressed ones."""
    root = tmp_path_factory.mktemp("bags")
    return {1: write_bag(tiny_frames, root / "rover.bag", ros=1),
            2: write_bag(tiny_frames, root / "rover_ros2", ros=2, compressed=True)}


@pytest.mark.parametrize("ros, poses", [(1, ["--odom", "/odom"]), (2, ["--odom", "/odom"]),
                                        (1, ["--world-frame", "odom"]), (2, ["--world-frame", "odom"])])
def test_import_gives_back_the_frames_poses_and_camera(bags, tiny_frames, tmp_path, ros, poses):
    """Poses from odometry (the body, chained to the camera by /tf_static) or from /tf alone."""
    assert run_import(bags[ros], tmp_path / "out", "rosbag", *STEREO, *poses) == 0
    ds = assert_gives_back(tmp_path / "out", tiny_frames)
    assert ds.meta["source"]["camera_frame"] == CAMERA_FRAME and not ds.meta["source"]["rectified_here"]


def screw(t: np.ndarray) -> np.ndarray:
    """A camera turning at a constant rate about a fixed axis while moving at constant velocity.  # [N, 4, 4]"""
    T = np.tile(np.eye(4), (len(t), 1, 1))
    T[:, :3, :3] = Rotation.from_rotvec(np.outer(t - t[0], [0.05, -0.1, 0.2])).as_matrix() @ T_BASE_CAMERA[:3, :3]
    T[:, :3, 3] = np.array([1.0, 2.0, 0.5]) + np.outer(t - t[0], [0.4, 0.3, 0.0])
    return T


@pytest.mark.parametrize("ros, poses", [(1, ["--odom", "/odom"]), (2, ["--world-frame", "odom"])])
def test_poses_are_interpolated_to_the_image_stamps(tiny_frames, tmp_path, ros, poses):
    """Body poses 0.3 s after each image (1 s apart): the camera's poses at the image stamps are the
    constant-rate motion's (slerp and lerp are exact on it; the body-to-camera transform is a pure
    rotation here); the first image, before the first pose, is left out."""
    pose_t = tiny_frames.stamps + 0.3
    base_camera = T_BASE_CAMERA.copy()
    base_camera[:3, 3] = 0.0
    bag = write_bag(tiny_frames, tmp_path / ("bag.bag" if ros == 1 else "bag"), ros=ros, camera_track=(pose_t, screw(pose_t)),
                    base_camera=base_camera)
    assert run_import(bag, tmp_path / "out", "rosbag", *STEREO, *poses, "--max-pose-gap", "1.5") == 0
    ds = TraverseDataset(tmp_path / "out")
    assert len(ds) == 4 and ds.meta["source"]["left_out_without_pose"] == 1
    expected = screw(np.concatenate([pose_t[:1], tiny_frames.stamps[1:]]))[1:]
    np.testing.assert_allclose(ds.c2w.double().numpy(), expected, atol=1e-5, rtol=0)
    np.testing.assert_array_equal(ds.rgb(0).numpy(), tiny_frames.left[1])


def test_an_unrectified_pair_is_rectified_from_camera_info(tiny_frames, tmp_path):
    """camera_info with plumb_bob distortion and a rectifying rotation R: each rectified pixel must show
    the raw image where the distortion model (written out below) puts its ray, and the pose must be
    the rectified camera's, c2w R^T."""
    D = np.array([0.05, -0.02, 0.001, -0.002, 0.0])
    R = Rotation.from_rotvec([0.0, 0.03, 0.01]).as_matrix()
    bag = write_bag(tiny_frames, tmp_path / "raw.bag", distortion=(D, R))
    assert run_import(bag, tmp_path / "out", "rosbag", *STEREO, "--odom", "/odom") == 0
    ds = TraverseDataset(tmp_path / "out")
    assert ds.meta["source"]["rectified_here"]
    rect = np.eye(4)
    rect[:3, :3] = R.T
    np.testing.assert_allclose(ds.c2w.double().numpy(), tiny_frames.c2w @ rect, atol=1e-5, rtol=0)
    K = tiny_frames.K_opencv()
    expected, inside = rectified_reference(tiny_frames.left[2].astype(np.float64), K, D, R, K)
    got = ds.rgb(2).numpy().astype(np.float64)
    assert inside.mean() > 0.8
    diff = np.abs(got - expected)[inside]
    assert diff.mean() < 0.5 and diff.max() <= 2.0  # OpenCV's remap weighs in 1/32 steps
    assert np.abs(got - tiny_frames.left[2])[inside].mean() > 4 * diff.mean()  # it did move the pixels


@pytest.mark.parametrize("ros", [1, 2])
def test_the_import_maps_with_stereo_depth(bags, tmp_path, ros):
    assert run_import(bags[ros], tmp_path / "data", "rosbag", *STEREO, "--odom", "/odom", "--max-frames", "3") == 0
    run = tmp_path / "run"
    assert main(["map", str(tmp_path / "data"), "--out", str(run), "--depth", "sgbm", "--semantics", "manet",
                 *FAST_MAP]) == 0
    assert (run / "map.ply").is_file()


def test_every_and_max_frames_thin_the_bag(bags, tiny_frames, tmp_path):
    assert run_import(bags[2], tmp_path / "out", "rosbag", *STEREO, "--odom", "/odom", "--every", "2",
                      "--max-frames", "2") == 0
    assert_gives_back(tmp_path / "out", tiny_frames, frames=[0, 2])


def test_a_missing_topic_lists_the_bags_topics(bags, tmp_path, capsys):
    err = assert_refused(capsys, run_import(bags[1], tmp_path / "out", "rosbag", "--left", "/cam/left", "--right",
                                            RIGHT, "--odom", "/odom"), "--left /cam/left", "no such topic")
    for topic in (LEFT, RIGHT, LEFT_INFO, "/odom", "/tf_static", "sensor_msgs/msg/Image"):
        assert topic in err
    assert_nothing_left(tmp_path / "out")


def test_a_truncated_bag_is_refused(bags, tmp_path, capsys):
    data = bags[1].read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: len(data) // 2])
    assert_refused(capsys, run_import(cut, tmp_path / "out", "rosbag", *STEREO, "--odom", "/odom"), str(cut),
                   "cannot be read as a ROS bag")
    assert_nothing_left(tmp_path / "out")


@pytest.mark.parametrize("poses, frame", [(["--odom", "/odom"], "frame 'base_link' on --odom /odom"),
                                          (["--world-frame", "odom"], "frame 'base_link' (parent 'odom', /tf)")])
def test_a_pose_gap_beyond_the_bound_names_the_frame(tiny_frames, tmp_path, capsys, poses, frame):
    pose_t = tiny_frames.stamps + 0.3  # 1 s between poses
    bag = write_bag(tiny_frames, tmp_path / "sparse.bag", camera_track=(pose_t, screw(pose_t)))
    assert_refused(capsys, run_import(bag, tmp_path / "out", "rosbag", *STEREO, *poses, "--max-pose-gap", "0.5"),
                   frame, "1.000 s apart", "--max-pose-gap 0.5")
    assert_nothing_left(tmp_path / "out")


def test_missing_camera_info_unsorted_stamps_and_no_pose_source_are_named(tiny_frames, tmp_path, capsys):
    bag = write_bag(tiny_frames, tmp_path / "noinfo.bag", drop_right_info=True)
    assert_refused(capsys, run_import(bag, tmp_path / "out", "rosbag", *STEREO, "--odom", "/odom"), RIGHT_INFO,
                   "no camera_info", "--baseline")
    # the same pair with the camera given as options instead (ROS's principal point: pixel centres at integers)
    K = tiny_frames.K_opencv()
    assert run_import(bag, tmp_path / "out", "rosbag", *STEREO, "--odom", "/odom", "--fx", K[0, 0], "--fy", K[1, 1],
                      "--cx", K[0, 2], "--cy", K[1, 2], "--baseline", tiny_frames.baseline) == 0
    assert_gives_back(tmp_path / "out", tiny_frames)
    stamps = tiny_frames.stamps.copy()
    stamps[[1, 2]] = stamps[[2, 1]]
    unsorted = write_bag(tiny_frames, tmp_path / "unsorted.bag", header_stamps=stamps)
    assert_refused(capsys, run_import(unsorted, tmp_path / "o2", "rosbag", *STEREO, "--odom", "/odom"),
                   f"--left {LEFT}", "not sorted")
    assert_refused(capsys, run_import(unsorted, tmp_path / "o2", "rosbag", *STEREO), "--odom", "--world-frame")
    assert_nothing_left(tmp_path / "o2")


def test_odometry_without_a_transform_to_the_camera_says_what_to_record(bags, tmp_path, capsys):
    assert_refused(capsys, run_import(bags[1], tmp_path / "out", "rosbag", *STEREO, "--odom", "/odom",
                                      "--camera-frame", "mast_camera"),
                   "--odom /odom", "'base_link'", "'mast_camera'", "/tf_static", "--camera-frame")
    assert_nothing_left(tmp_path / "out")


def test_cameras_of_two_sizes_are_refused(tiny_frames, tmp_path, capsys):
    import dataclasses

    import cv2

    small = dataclasses.replace(tiny_frames, right=[cv2.resize(r, (32, 24)) for r in tiny_frames.right])
    bag = write_bag(small, tmp_path / "sizes.bag", drop_right_info=True)
    K = tiny_frames.K_opencv()
    camera = ["--fx", K[0, 0], "--fy", K[1, 1], "--cx", K[0, 2], "--cy", K[1, 2], "--baseline", 0.3]
    assert_refused(capsys, run_import(bag, tmp_path / "out", "rosbag", *STEREO, "--odom", "/odom", *camera),
                   f"--right {RIGHT}", "32x24", "64x48", "one size")
    assert_nothing_left(tmp_path / "out")
