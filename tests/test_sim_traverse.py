"""Traverse and spiral trajectories, the rover's attitude on the terrain, the stereo rig's poses."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from warpsplat.camera import check_rigid
from warpsplat.sim.config import CameraConfig, ObjectsConfig, SimConfig, TraverseConfig, WorldConfig
from warpsplat.sim.trajectory import Path2D, rig_poses, rover_frames, spiral_xy, traverse_path
from warpsplat.sim.traverse import plan_traverse


class Plane:
    """An analytic height field z = a x + b y + c (stands in for HeightField)."""

    def __init__(self, a=0.0, b=0.0, c=0.0):
        self.a, self.b, self.c = a, b, c

    def height(self, x, y):
        return self.a * np.asarray(x) + self.b * np.asarray(y) + self.c


def test_frames_are_a_constant_speed_apart_and_the_arc_circles_the_lander():
    cfg = TraverseConfig(length=60.0, speed=0.5, frame_rate=1.0, approach=15.0, orbit_radius=8.0,
                         orbit_angle_deg=180.0, curvature_smoothing=1.0)
    path, lander = traverse_path(cfg)
    assert path.xy.shape == (cfg.num_frames, 2) == (121, 2)
    np.testing.assert_allclose(path.timestamps, np.arange(121) / 1.0)
    step = np.linalg.norm(np.diff(path.xy, axis=0), axis=1)
    chord_min = 2 * 8.0 * np.sin(0.5 / (2 * 8.0))  # a chord of the tightest arc
    assert (step <= 0.5 + 1e-6).all() and (step >= chord_min - 1e-4).all()
    np.testing.assert_allclose(path.xy[0], [0, 0], atol=1e-12)
    assert abs(path.heading[0]) < 1e-9
    # the arc: points between approach + 2 sigma and its end - 2 sigma lie orbit_radius from the lander
    s = np.arange(121) * 0.5
    arc = (s > 15.0 + 2.0) & (s < 15.0 + 8.0 * np.pi - 2.0)
    np.testing.assert_allclose(np.linalg.norm(path.xy[arc] - lander, axis=1), 8.0, rtol=0.01)
    # after the arc the rover heads back west: a 180 degree turn, and the heading is smooth
    np.testing.assert_allclose(path.heading[-1], np.pi, atol=1e-6)
    fd = np.arctan2(np.diff(path.xy[:, 1]), np.diff(path.xy[:, 0]))
    mid = 0.5 * (path.heading[1:] + path.heading[:-1])
    np.testing.assert_allclose(np.unwrap(fd), mid, atol=2e-3)
    assert np.abs(np.diff(path.heading)).max() <= 0.5 / 8.0 + 1e-6


def test_rover_sits_on_a_sloped_plane_with_its_up_axis_along_the_normal():
    a, b = 0.1, -0.2
    path = Path2D(np.array([[1.0, 2.0], [3.0, -1.0]]), np.array([0.3, 2.0]), np.zeros(2))
    centre, F, L, up = rover_frames(Plane(a, b, 0.5), path, 1.2, 1.0)
    normal = np.array([-a, -b, 1.0]) / np.linalg.norm([-a, -b, 1.0])
    np.testing.assert_allclose(up, np.tile(normal, (2, 1)), atol=1e-12)
    np.testing.assert_allclose(centre[:, 2], a * path.xy[:, 0] + b * path.xy[:, 1] + 0.5, atol=1e-12)
    for v in (F, L):
        np.testing.assert_allclose((v * up).sum(1), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.cross(F, L), up, atol=1e-12)
    heading = np.arctan2(F[:, 1], F[:, 0])
    np.testing.assert_allclose(heading, path.heading, atol=1e-12)


def test_stereo_rig_poses_on_flat_ground():
    cam = CameraConfig(baseline=0.3, mast_height=1.5, pitch_deg=20.0, max_pan_deg=0.0)
    path = Path2D(np.array([[0.0, 0.0], [1.0, 0.5]]), np.array([0.0, 0.7]), np.zeros(2))
    left, right = rig_poses(Plane(c=0.25), path, cam, TraverseConfig())
    for T in np.concatenate([left, right]):
        check_rigid(torch.tensor(T), "pose")
    np.testing.assert_allclose(right[:, :3, :3], left[:, :3, :3])
    np.testing.assert_allclose(right[:, :3, 3] - left[:, :3, 3], 0.3 * left[:, :3, 0], atol=1e-12)
    mid = 0.5 * (left[:, :3, 3] + right[:, :3, 3])
    np.testing.assert_allclose(mid[:, :2], path.xy, atol=1e-12)
    np.testing.assert_allclose(mid[:, 2], 0.25 + 1.5, atol=1e-12)
    forward = left[:, :3, 2]
    np.testing.assert_allclose(forward[:, 2], -np.sin(np.radians(20.0)), atol=1e-12)
    np.testing.assert_allclose(np.arctan2(forward[:, 1], forward[:, 0]), path.heading, atol=1e-12)
    np.testing.assert_allclose(left[:, 2, 0], 0.0, atol=1e-12)  # no roll: image x stays horizontal


def test_mast_pans_towards_a_near_target_up_to_the_limit():
    path = Path2D(np.array([[0.0, 0.0], [0.0, 0.0]]), np.array([0.0, 0.0]), np.zeros(2))
    cam = CameraConfig(pitch_deg=0.0, max_pan_deg=40.0, pan_range=(15.0, 25.0))
    near = rig_poses(Plane(), path, cam, TraverseConfig(), target_xy=(3.0, 3.0))[0]
    bearing = np.degrees(np.arctan2(near[:, 1, 2], near[:, 0, 2]))
    np.testing.assert_allclose(bearing, 40.0, atol=1e-9)  # 45 degrees wanted, clipped to 40
    cam.max_pan_deg = 90.0
    free = rig_poses(Plane(), path, cam, TraverseConfig(), target_xy=(3.0, 3.0))[0]
    np.testing.assert_allclose(np.degrees(np.arctan2(free[:, 1, 2], free[:, 0, 2])), 45.0, atol=1e-9)
    far = rig_poses(Plane(), path, cam, TraverseConfig(), target_xy=(30.0, 30.0))[0]
    np.testing.assert_allclose(far[:, 1, 2], 0.0, atol=1e-12)  # beyond pan_range: looks ahead


def test_spiral_closes_in_on_the_target():
    xy = spiral_xy((2.0, -1.0), 30, (10.0, 3.0), 1.5, np.random.default_rng(0))
    r = np.linalg.norm(xy - [2.0, -1.0], axis=1)
    np.testing.assert_allclose(r, np.linspace(10.0, 3.0, 30), atol=1e-9)
    angle = np.unwrap(np.arctan2(xy[:, 1] + 1.0, xy[:, 0] - 2.0))
    np.testing.assert_allclose(angle[-1] - angle[0], 1.5 * 2 * np.pi, atol=1e-9)


def test_objects_on_the_path_are_refused_with_a_clear_message():
    # the lander stands at (20, 10); this offset puts the rover at the path's start
    objects = ObjectsConfig(rover_offset=(float(np.hypot(20.0, 10.0)), 0.0))
    cfg = SimConfig(world=WorldConfig(objects=objects),
                    traverse=TraverseConfig(length=20.0, approach=20.0, orbit_radius=10.0, orbit_angle_deg=0.0))
    with pytest.raises(ValueError, match="rover"):
        plan_traverse(cfg)
    with pytest.raises(ValueError, match="speed"):
        TraverseConfig(speed=0.0)
    with pytest.raises(ValueError, match="hfov_deg"):
        CameraConfig(hfov_deg=180.0)
