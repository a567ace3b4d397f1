"""A slice of a traverse (``SimConfig.slice_frames``): its first frames in the whole traverse's world,
meshed in full only where those cameras see. What they see must be the whole world's."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from warpsplat.sim.config import GroundTruthConfig, SimConfig
from warpsplat.sim.groundtruth import seen_surface
from warpsplat.sim.presets import preset
from warpsplat.sim.render import Renderer, SceneMesh
from warpsplat.sim.simulate import camera_matrix, sensor_seeds
from warpsplat.sim.traverse import build_traverse

MAX_DEPTH = 4.0  # m; short, so that the tiny world's crop leaves tiles out


@pytest.fixture(scope="module")
def whole_and_slice():
    tiny = preset("tiny")  # on a longer straight drive, so that the first frames see only part of it
    whole = dataclasses.replace(tiny, traverse=dataclasses.replace(tiny.traverse, length=10.0, approach=10.0),
                                ground_truth=GroundTruthConfig(point_spacing=0.05, dem_spacing=0.1,
                                                               prior_spacing=1.0, max_depth=MAX_DEPTH))
    cut = dataclasses.replace(whole, slice_frames=3)
    return build_traverse(whole, 3), build_traverse(cut, 3), cut


def test_a_slice_has_the_first_frames_and_a_smaller_mesh(whole_and_slice):
    (w_world, w_plan, w_left, w_right), (s_world, s_plan, s_left, s_right), _ = whole_and_slice
    assert w_left.shape[0] == 21 and s_left.shape[0] == 3
    np.testing.assert_array_equal(s_left, w_left[:3])
    np.testing.assert_array_equal(s_right, w_right[:3])
    np.testing.assert_array_equal(s_plan.path.timestamps, w_plan.path.timestamps[:3])
    assert s_world.bounds == w_world.bounds  # the same world, cropped
    assert s_world.part.num_faces < 0.9 * w_world.part.num_faces  # measured: 88 %


def test_what_the_slice_cameras_see_is_the_whole_world(whole_and_slice):
    """Depth and labels of every pixel within the ground truth's depth equal the whole world's, and so
    do the ground-truth samples; the colours too but for shadows cast from coarsened tiles."""
    (w_world, *_), (s_world, _, left, right), cfg = whole_and_slice
    cam = cfg.camera
    K = camera_matrix(cam)
    seeds = sensor_seeds(3, left.shape[0])
    scenes = [SceneMesh(w.part, "cpu") for w in (w_world, s_world)]
    renderers = [Renderer(s, K, cam.width, cam.height, cfg.render) for s in scenes]
    compared = 0
    for i in range(left.shape[0]):
        whole, cut = (r.render(np.stack([left[i], right[i]]), seeds[i]) for r in renderers)
        near = np.isfinite(whole.depth) & (whole.depth < MAX_DEPTH)  # [2, H, W]
        compared += int(near.sum())
        np.testing.assert_array_equal(cut.depth[near], whole.depth[near])
        np.testing.assert_array_equal(cut.labels[near], whole.labels[near])
        same = np.all(cut.rgb == whole.rgb, axis=-1)[near]
        assert same.mean() > 0.99
    assert compared > 0.3 * left.shape[0] * 2 * cam.width * cam.height
    gt = cfg.ground_truth
    want, got = (seen_surface(s, left, K, cam.width, cam.height, gt.point_spacing, gt.max_depth, gt.chunk_points)
                 for s in scenes)
    assert len(want[0]) > 1000
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])


def test_slice_frames_is_checked_against_the_traverse():
    with pytest.raises(ValueError, match="slice_frames"):
        dataclasses.replace(preset("tiny"), slice_frames=6)
    with pytest.raises(ValueError, match="slice_frames"):
        SimConfig(slice_frames=-1)
    assert preset("paper-slice").slice_frames == 21 and preset("paper-slice").camera.width == 1024
