"""Scene ground truth: surface samples seen by the cameras (against an analytic visibility reference),
their grid, and the elevation models."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh
from scipy.spatial import cKDTree

from warpsplat.camera import intrinsics, look_at
from warpsplat.constants import REGOLITH, ROCK, ROVER
from warpsplat.sim.geometry import ARTIFICIAL, NATURAL, concat, flat_part
from warpsplat.sim.groundtruth import GridSpec, cast_from_above, lattice_chunks, natural_dem, prior_dem, \
    seen_surface, thin_to_grid
from warpsplat.sim.render import SceneMesh

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
W, H = 48, 36
K = intrinsics(36.0, 36.0, W / 2, H / 2).double().numpy()


def ground(half: float, slope=(0.0, 0.0), cls=REGOLITH, n: int = 8):
    """A (tilted) square of n x n cells, z = a x + b y."""
    g = np.linspace(-half, half, n + 1)
    X, Y = np.meshgrid(g, g)
    V = np.stack([X, Y, slope[0] * X + slope[1] * Y], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a = (i * (n + 1) + j).ravel()
    F = np.concatenate([np.stack([a, a + 1, a + n + 2], 1), np.stack([a, a + n + 2, a + n + 1], 1)])
    return flat_part(V, F, cls, (0.2, 0.2, 0.2), 1.0, NATURAL)


def box(lo, hi, cls=ROCK, group=NATURAL):
    m = trimesh.creation.box(bounds=[lo, hi])
    return flat_part(m.vertices, m.faces, cls, (0.3, 0.3, 0.3), 1.0, group)


def test_lattice_covers_each_triangle_within_the_spacing():
    rng = np.random.default_rng(0)
    V = rng.uniform(-1, 1, (30, 3))
    F = rng.integers(0, 30, (10, 3))
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    spacing = 0.1
    pts, fid = map(np.concatenate, zip(*lattice_chunks(V, F, spacing, 500)))
    for f in range(len(F)):
        a, b, c = V[F[f]]
        mine = pts[fid == f].astype(np.float64)
        # on the triangle: barycentric coordinates in [0, 1]
        M = np.stack([b - a, c - a], 1)
        uv, *_ = np.linalg.lstsq(M, (mine - a).T, rcond=None)
        np.testing.assert_allclose(M @ uv, (mine - a).T, atol=1e-5)
        assert (uv > -1e-5).all() and (uv.sum(0) < 1 + 1e-5).all()
        # covering: every point of the triangle is within one spacing of a sample
        w = rng.dirichlet([1, 1, 1], 400)
        probe = w @ np.stack([a, b, c])
        assert cKDTree(mine).query(probe)[0].max() <= spacing


def test_thinning_keeps_exactly_one_point_per_voxel():
    rng = np.random.default_rng(1)
    p = rng.uniform(-2, 2, (5000, 3)).astype(np.float32)
    keep = thin_to_grid(p, 0.5)
    cells = np.floor(p.astype(np.float64) / 0.5).astype(int)
    assert len(keep) == len({tuple(c) for c in cells})
    assert len({tuple(c) for c in cells[keep]}) == len(keep)
    by_class = thin_to_grid(p, 0.5, np.arange(5000) % 2)
    assert len(by_class) == len({(tuple(c), k % 2) for k, c in enumerate(cells)})


@pytest.mark.parametrize("device", DEVICES)
def test_seen_surface_matches_analytic_visibility_behind_a_box(device):
    lo, hi = np.array([-0.5, 1.0, 0.0]), np.array([0.5, 1.6, 1.2])
    part = concat([ground(8.0), box(lo, hi)])
    scene = SceneMesh(part, device)
    c2w = look_at([0.0, -2.0, 1.0], [0.0, 3.0, 0.0]).double().numpy()[None]
    max_depth, spacing = 6.0, 0.05
    pts, cls = seen_surface(scene, c2w, K, W, H, spacing, max_depth, 50_000)
    assert len(pts) > 1000 and set(np.unique(cls)) == {REGOLITH, ROCK}
    o, R = c2w[0, :3, 3], c2w[0, :3, :3]

    def visible(p, margin):
        """Analytic: in the image and the range with a margin, and the box off the segment (slab test)."""
        pc = (p - o) @ R
        z = pc[:, 2]
        u, v = K[0, 0] * pc[:, 0] / z + K[0, 2], K[1, 1] * pc[:, 1] / z + K[1, 2]
        inside = (z > 0.01) & (z < max_depth - margin) & (u > margin * 20) & (u < W - margin * 20) & \
            (v > margin * 20) & (v < H - margin * 20)
        d = p - o
        with np.errstate(divide="ignore", invalid="ignore"):
            t0, t1 = (lo - margin - o) / d, (hi + margin - o) / d
        tmin = np.nanmax(np.minimum(t0, t1), axis=1)
        tmax = np.nanmin(np.maximum(t0, t1), axis=1)
        blocked = (tmax >= tmin) & (tmin < 1 - 1e-3) & (tmax > 0)
        return inside & ~blocked

    assert visible(pts.astype(np.float64), -0.05).all()  # nothing the reference hides (5 cm margin)
    ground_pts = pts[cls == REGOLITH].astype(np.float64)
    rng = np.random.default_rng(2)
    probe = np.concatenate([rng.uniform(-8, 8, (20000, 2)), np.zeros((20000, 1))], 1)
    expect = visible(probe, 0.05)
    hidden = ~visible(probe, -0.05)
    tree = cKDTree(ground_pts)
    assert expect.sum() > 500 and hidden.sum() > 500
    assert tree.query(probe[expect])[0].max() < spacing * np.sqrt(3)  # the seen ground is all there
    assert (tree.query(probe[hidden & ~visible(probe, -0.15)])[0] > spacing).all()  # hidden ground is absent


@pytest.mark.parametrize("device", DEVICES)
def test_dems_see_the_natural_surface_from_above(device):
    slope = (0.05, -0.02)
    part = concat([ground(10.0, slope), box([1.1, 1.1, -0.5], [1.9, 1.9, 0.7], ROCK),
                   box([-2.9, -2.9, -0.1], [-2.1, -2.1, 1.5], ROVER, ARTIFICIAL)])
    scene = SceneMesh(part, device)
    grid = GridSpec.covering(-5.0, -5.0, 5.0, 5.0, 0.25)
    assert grid.shape == (41, 41)
    xy = np.stack(np.meshgrid(grid.x0 + 0.25 * np.arange(41), grid.y0 + 0.25 * np.arange(41)), -1)
    plane_z = slope[0] * xy[..., 0] + slope[1] * xy[..., 1]
    on_rock = (np.abs(xy - 1.5) < 0.4).all(-1)
    on_rover = (np.abs(xy + 2.5) < 0.4).all(-1)
    dem = natural_dem(scene, grid)
    np.testing.assert_allclose(dem[~on_rock], plane_z[~on_rock], atol=1e-5)  # the rover is not terrain
    np.testing.assert_allclose(dem[on_rock], 0.7, atol=1e-5)
    top, label, normal = cast_from_above(scene, grid)
    np.testing.assert_allclose(top[on_rover], 1.5, atol=1e-5)
    assert (label[on_rover] == ROVER).all() and (label[~on_rock & ~on_rover] == REGOLITH).all()
    np.testing.assert_allclose(normal[~on_rock & ~on_rover][:, 2], 1 / np.linalg.norm([*slope, 1]), atol=1e-5)
    outside = cast_from_above(scene, GridSpec(20.0, 20.0, 1.0, (2, 2)))[0]
    assert np.isnan(outside).all()


@pytest.mark.parametrize("device", DEVICES)
def test_prior_is_the_block_mean_plus_noise_of_the_configured_std(device):
    slope = (0.1, 0.04)
    scene = SceneMesh(ground(30.0, slope), device)
    grid = GridSpec.covering(-20.0, -20.0, 20.0, 20.0, 2.0)
    xy = np.stack(np.meshgrid(grid.x0 + 2.0 * np.arange(grid.shape[1]), grid.y0 + 2.0 * np.arange(grid.shape[0])), -1)
    plane_z = slope[0] * xy[..., 0] + slope[1] * xy[..., 1]  # a plane's cell mean is its centre value
    clean = prior_dem(scene, grid, 0.0, np.random.default_rng(0))
    np.testing.assert_allclose(clean, plane_z, atol=1e-5)
    noisy = prior_dem(scene, grid, 0.1, np.random.default_rng(0))
    residual = noisy - plane_z
    assert abs(residual.std() - 0.1) < 0.015 and abs(residual.mean()) < 0.03


def test_seen_surface_equals_the_numpy_original_on_the_tiny_traverse():
    """The torch port (lattice, near triangles, voxel thinning) against the original numpy code."""
    import reference_groundtruth

    from warpsplat.sim.presets import preset
    from warpsplat.sim.simulate import camera_matrix
    from warpsplat.sim.traverse import build_traverse

    cfg = preset("tiny")
    world, _, left, _ = build_traverse(cfg, 1)
    scene = SceneMesh(world.part, "cpu")
    cam, gt = cfg.camera, cfg.ground_truth
    K = camera_matrix(cam)
    args = (left, K, cam.width, cam.height, gt.point_spacing, gt.max_depth, 200_000)  # several chunks
    pts, cls = seen_surface(scene, *args)
    want_pts, want_cls = reference_groundtruth.seen_surface(scene, *args)
    assert len(want_pts) > 1000
    np.testing.assert_array_equal(pts, want_pts)
    np.testing.assert_array_equal(cls, want_cls)
