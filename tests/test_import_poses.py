"""The pose arithmetic of the importers against closed forms: interpolation along a constant-rate
screw motion, the time-gap bound, TUM-style association, the tf chain, and KITTI's world turned to ours."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from warpsplat.camera import Z_UP_FROM_OPENCV
from warpsplat.importers.poses import PoseTrack, associate, check_sorted, pose_matrix
from warpsplat.importers.tf import TfTree

AXIS = np.array([1.0, 2.0, 2.0]) / 3.0
RATE = 0.4  # rad/s about AXIS
VELOCITY = np.array([0.5, -0.2, 0.1])  # m/s
R0 = Rotation.from_euler("xyz", [10, -20, 30], degrees=True).as_matrix()


def motion(t: float) -> np.ndarray:
    """Closed form: rotation R0 turned by RATE t about AXIS, translation (1, 2, 3) + VELOCITY t.  # [4, 4]"""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(RATE * t * AXIS).as_matrix() @ R0
    T[:3, 3] = np.array([1.0, 2.0, 3.0]) + VELOCITY * t
    return T


def test_interpolation_follows_a_constant_rate_motion_between_samples():
    stamps = np.array([0.0, 0.1, 0.25, 0.3, 0.5])
    track = PoseTrack(stamps, np.stack([motion(t) for t in stamps]), "frame 'body'")
    for t in (0.0, 0.03, 0.1, 0.17, 0.29, 0.41, 0.5):
        np.testing.assert_allclose(track.at(t, max_gap=0.25), motion(t), atol=1e-12)


def test_a_gap_beyond_the_bound_names_the_frame_and_the_times():
    track = PoseTrack([0.0, 0.1, 0.6], [motion(0), motion(0.1), motion(0.6)], "frame 'base_link' on --odom /odom")
    track.at(0.05, max_gap=0.2)
    track.at(0.6, max_gap=0.2)  # on a sample: no gap to bridge
    with pytest.raises(ValueError, match=r"frame 'base_link' on --odom /odom: poses 0\.500 s apart around 0\.3.*"
                                         r"--max-pose-gap 0\.2"):
        track.at(0.3, max_gap=0.2)
    assert not track.covers(0.7) and not track.covers(-0.01)
    with pytest.raises(ValueError, match="no pose at"):
        track.at(0.7, max_gap=1.0)


def test_repeated_stamps_keep_the_last_pose_and_unsorted_ones_are_refused():
    track = PoseTrack.from_samples([(0.0, motion(0)), (1.0, motion(5)), (1.0, motion(1)), (2.0, motion(2))], "tf")
    np.testing.assert_allclose(track.at(1.0, 1.0), motion(1), atol=1e-12)
    with pytest.raises(ValueError, match=r"^topic /x: timestamps are not sorted: entry 2 \(0\.500000 s\) follows 1\.0"):
        check_sorted([0.0, 1.0, 0.5], "topic /x")


def test_quaternions_give_rotations_and_non_unit_ones_are_refused():
    q = Rotation.from_matrix(R0).as_quat()  # x, y, z, w
    np.testing.assert_allclose(pose_matrix([1, 2, 3], q, "p")[:3, :3], R0, atol=1e-12)
    with pytest.raises(ValueError, match=r"^groundtruth.txt:4: not a rigid pose: quaternion .* has norm 2"):
        pose_matrix([0, 0, 0], 2 * q, "groundtruth.txt:4")


def test_association_pairs_closest_stamps_once_as_tum_associate_does():
    # 0.00 could take 0.005 or 0.012; 0.01 is closest to 0.012 -> 0.00 gets 0.005; 0.50 has nothing within 0.02
    a = [0.00, 0.01, 0.50, 1.00]
    b = [0.005, 0.012, 0.999, 2.0]
    assert associate(a, b, 0.02) == [(0, 0), (1, 1), (3, 2)]
    assert associate(a, b[::-1], 0.02) == [(0, 3), (1, 2), (3, 1)]


def test_the_tf_chain_composes_dynamic_and_static_transforms():
    tree = TfTree()
    base_cam = pose_matrix([0.3, 0.0, 1.2], Rotation.from_euler("zyx", [-90, 0, -90], degrees=True).as_quat(), "s")
    for t in (0.0, 0.5, 1.0):
        tree.add("map", "odom", t, motion(0.0), "/tf")
        tree.add("/odom", "base_link", t, motion(t), "/tf")
    tree.add("base_link", "camera", 0.0, base_cam, "/tf_static")
    tree.add("base_link", "imu", 0.0, motion(3.0), "/tf_static")
    np.testing.assert_allclose(tree.lookup("map", "camera", 0.7, 0.5), motion(0.0) @ motion(0.7) @ base_cam, atol=1e-12)
    np.testing.assert_allclose(tree.lookup("imu", "camera", 0.7, 0.5), np.linalg.inv(motion(3.0)) @ base_cam,
                               atol=1e-12)
    with pytest.raises(ValueError, match="no chain from 'camera' to 'elsewhere'"):
        tree.lookup("elsewhere", "camera", 0.5, 0.5)
    with pytest.raises(ValueError, match="frame 'camera' has two parents"):
        tree.add("imu", "camera", 0.0, base_cam, "/tf_static")


def test_kitti_world_turns_to_z_up_with_a_known_answer():
    """KITTI's identity pose looks along its world z (forward); ours must look north (+y) with image
    'down' pointing down (-z), and a drive 5 m forward must go 5 m north."""
    A = np.asarray(Z_UP_FROM_OPENCV)
    assert np.isclose(np.linalg.det(A[:3, :3]), 1.0)
    forward = np.eye(4)
    forward[2, 3] = 5.0  # KITTI: 5 m along z
    ours = A @ forward
    np.testing.assert_allclose(ours[:3, 2], [0, 1, 0])  # optical axis: north
    np.testing.assert_allclose(ours[:3, 1], [0, 0, -1])  # image down: down
    np.testing.assert_allclose(ours[:3, 0], [1, 0, 0])  # image right: east
    np.testing.assert_allclose(ours[:3, 3], [0, 5, 0])
