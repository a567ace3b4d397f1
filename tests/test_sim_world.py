"""The procedural world: crater and rock size-frequency distributions, crater profiles, crack-free LOD
terrain, objects on the ground, determinism by seed."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.spatial import cKDTree

from warpsplat.constants import CLASS_NAMES, HUMAN, LANDER, REGOLITH, ROCK, ROVER
from warpsplat.sim.config import RockConfig, TerrainConfig, WorldConfig
from warpsplat.sim.geometry import NATURAL
from warpsplat.sim.groundtruth import GridSpec, cast_from_above
from warpsplat.sim.objects import Placement
from warpsplat.sim.render import SceneMesh
from warpsplat.sim.rng import stream
from warpsplat.sim.rocks import sample_rocks
from warpsplat.sim.terrain import Craters, HeightField, crater_relief, sample_craters
from warpsplat.sim.terrain_mesh import terrain_part
from warpsplat.sim.tiles import TileGrid, make_tile_grid
from warpsplat.sim.world import build_world

SMALL_TERRAIN = dict(tile_size=3.2, lod_spacings=(0.05, 0.2, 0.8), lod_radii=(3.0, 8.0), margin=8.0,
                     crater_min_diameter=0.4, crater_max_diameter=6.0)


def flat_grid(size: float, tile: float = 5.0, spacing: float = 0.05) -> TileGrid:
    n = int(size / tile)
    return TileGrid(0.0, 0.0, tile, np.zeros((n, n), dtype=int), (spacing,))


def poisson_ok(count: int, expected: float, sigmas: float = 4.0) -> bool:
    return abs(count - expected) <= sigmas * np.sqrt(expected) + 1


def test_crater_counts_follow_n_greater_than_d_proportional_to_d_minus_2():
    cfg = TerrainConfig(crater_min_diameter=0.3, crater_max_diameter=10.0, crater_density=0.079)
    area = 200.0 * 200.0
    craters = sample_craters(cfg, stream(1, "craters"), flat_grid(200.0), np.zeros((0, 2)), np.zeros((0, 3)))
    for D in (0.5, 1.0, 2.0, 4.0):
        expected = area * 0.079 * (D ** -2 - 10.0 ** -2)  # N(>D) = c D^-2, truncated at the max diameter
        assert poisson_ok(int((craters.diameter > D).sum()), expected), D
    fresh = craters.depth / craters.diameter
    assert fresh.max() <= 0.2 + 1e-12 and fresh.max() > 0.19  # d/D = 0.2 for the freshest
    np.testing.assert_allclose(craters.rim / craters.depth, 0.04 / 0.2)


def test_crater_profile_is_a_bowl_with_a_raised_rim_and_a_continuous_ejecta_blanket():
    R, depth, rim = 2.0, 0.8, 0.16
    r = np.array([0.0, R * (1 - 1e-9), R * (1 + 1e-9), 2 * R * (1 - 1e-9), 2 * R, 3 * R])
    z = crater_relief(r, R, depth, rim)
    np.testing.assert_allclose(z, [rim - depth, rim, rim, 0.0, 0.0, 0.0], atol=1e-7)
    inside = np.linspace(0, R, 50)
    assert np.all(np.diff(crater_relief(inside, R, depth, rim)) > 0)  # rises to the rim
    outside = np.linspace(R, 2 * R, 50)
    assert np.all(np.diff(crater_relief(outside, R, depth, rim)) < 0)  # falls off beyond it


def test_craters_too_small_for_a_coarse_level_are_only_made_on_fine_tiles():
    levels = np.zeros((10, 10), dtype=int)
    levels[:, 5:] = 1  # east half coarse (0.4 m): craters < 8 * 0.4 m only in the west half
    grid = TileGrid(0.0, 0.0, 4.0, levels, (0.05, 0.4))
    cfg = TerrainConfig(crater_min_diameter=0.5, crater_max_diameter=6.0, crater_resolve=8.0)
    c = sample_craters(cfg, stream(2, "craters"), grid, np.zeros((0, 2)), np.zeros((0, 3)))
    small = c.diameter < 3.2
    assert small.sum() > 100 and (~small).sum() > 0
    assert (c.x[small] + c.reach[small] < 20.0).all()  # west half only, ejecta included
    assert (c.x[~small] > 20.0).any()


def test_rock_counts_and_area_follow_golombek():
    k, dmin, dmax = 0.08, 0.05, 1.5
    cfg = RockConfig(k=k, min_diameter=dmin, max_diameter=dmax, path_clearance=0.0)
    q = 1.79 + 0.152 / k
    F = lambda D: k * np.exp(-q * D)  # cumulative fractional area of rocks >= D  # noqa: E731
    n_density = lambda D: q * F(D) / (np.pi * D * D / 4)  # -F'(D) / (pi D^2 / 4)  # noqa: E731
    grid = flat_grid(60.0, 5.0, 0.01)
    flat = HeightField(TerrainConfig(noise_amplitude=0.0), 0, Craters(*[np.zeros(0)] * 5), grid)
    rocks = sample_rocks(cfg, stream(3, "rocks"), flat, grid, np.zeros((0, 2)), np.zeros((0, 3)))
    area = 60.0 * 60.0
    for lo, hi in ((0.05, 0.1), (0.1, 0.2), (0.2, 0.5)):
        expected = area * quad(n_density, lo, hi)[0]
        assert poisson_ok(int(((rocks.diameter >= lo) & (rocks.diameter < hi)).sum()), expected), (lo, hi)
    small = rocks.diameter < 0.2
    covered = (np.pi * rocks.diameter[small] ** 2 / 4).sum() / area
    np.testing.assert_allclose(covered, F(dmin) - F(0.2), rtol=0.05)
    # half-buried: on flat ground at z = 0, the buried fraction of the height is within the configured range
    buried = (rocks.axes[:, 2] - rocks.centre[:, 2]) / (2 * rocks.axes[:, 2])
    assert buried.min() >= cfg.burial[0] - 1e-9 and buried.max() <= cfg.burial[1] + 1e-9


def test_rocks_and_big_craters_keep_clear_of_the_path_and_objects():
    grid = flat_grid(40.0, 4.0, 0.05)
    path = np.stack([np.linspace(5, 35, 200), np.full(200, 20.0)], -1)
    keep = np.array([[20.0, 30.0, 3.0]])
    cfg = RockConfig(k=0.1, min_diameter=0.05, max_diameter=1.5, path_clearance=1.0, path_max_diameter=0.15)
    flat = HeightField(TerrainConfig(noise_amplitude=0.0), 0, Craters(*[np.zeros(0)] * 5), grid)
    rocks = sample_rocks(cfg, stream(4, "rocks"), flat, grid, path, keep)
    d_path = cKDTree(path).query(rocks.centre[:, :2])[0]
    big = rocks.diameter > 0.15
    assert big.any() and (d_path[big] > 1.0 + 0.5 * rocks.diameter[big]).all()
    assert (np.hypot(rocks.centre[:, 0] - 20, rocks.centre[:, 1] - 30) > 3.0 + 0.5 * rocks.diameter).all()
    tc = TerrainConfig(crater_min_diameter=0.3, crater_max_diameter=8.0, crater_density=0.3)
    c = sample_craters(tc, stream(4, "craters"), grid, path, keep)
    d_path = cKDTree(path).query(np.stack([c.x, c.y], -1))[0]
    large = c.diameter > tc.crater_path_max_diameter
    assert large.any() and (d_path[large] > 0.5 * c.diameter[large] + 1.0).all()
    reach_obj = np.hypot(c.x - 20, c.y - 30) - c.reach
    assert (reach_obj[c.diameter >= 0.5] > 3.0).all()


@pytest.fixture(scope="module")
def lod_world():
    cfg = TerrainConfig(**SMALL_TERRAIN, noise_amplitude=0.3, crater_density=0.2)
    path = np.stack([np.linspace(0, 4, 20), np.zeros(20)], -1)
    grid = make_tile_grid(cfg.tile_size, cfg.lod_spacings, cfg.lod_radii, cfg.margin, path, path)
    craters = sample_craters(cfg, stream(5, "craters"), grid, path, np.zeros((0, 3)))
    hf = HeightField(cfg, 123, craters, grid)
    part = terrain_part(hf, cfg, 5)
    return grid, hf, part, path


def test_every_point_near_the_path_is_on_a_finest_level_tile(lod_world):
    grid, _, _, path = lod_world
    rng = np.random.default_rng(0)
    r = rng.uniform(0, 3.0, 2000)
    a = rng.uniform(0, 2 * np.pi, 2000)
    base = path[rng.integers(0, len(path), 2000)]
    pts = base + np.stack([r * np.cos(a), r * np.sin(a)], -1)
    i, j = grid.tile_index(pts[:, 0], pts[:, 1])
    assert (grid.levels[i, j] == 0).all()
    assert len(np.unique(grid.levels)) == 3  # all three levels are exercised


def test_lod_terrain_has_no_cracks_and_matches_the_height_field(lod_world):
    grid, hf, part, _ = lod_world
    assert (part.face_class == REGOLITH).all() and (part.face_group == NATURAL).all()
    # vertices off the tile edges sit exactly on the height field
    xs = part.vertices[:, :2].astype(np.float64)
    T = grid.tile_size
    on_edge = (np.abs(np.remainder(xs - [grid.x0, grid.y0] + 1e-4, T) - 1e-4) < 1e-3).any(axis=1)
    np.testing.assert_allclose(part.vertices[~on_edge, 2], hf.height(xs[~on_edge, 0], xs[~on_edge, 1]),
                               atol=2e-5)
    # vertical rays just either side of every tile boundary: all hit, and the surface is continuous
    scene = SceneMesh(part, "cpu")
    xmin, ymin, xmax, ymax = grid.bounds
    ny, nx = grid.shape
    step = 0.037
    count = int((max(xmax - xmin, ymax - ymin) - 0.03) / step)
    for eps in (-1e-4, 1e-4):
        rows = [cast_from_above(scene, GridSpec(xmin + 0.013, ymin + k * T + eps, step,
                                                (1, int((xmax - xmin - 0.03) / step))))[0] for k in range(1, ny)]
        cols = [cast_from_above(scene, GridSpec(xmin + k * T + eps, ymin + 0.013, step,
                                                (int((ymax - ymin - 0.03) / step), 1)))[0] for k in range(1, nx)]
        side = np.concatenate([np.concatenate(rows).ravel(), np.concatenate(cols).ravel()])
        assert np.isfinite(side).all()  # no ray slips through a crack
        if eps < 0:
            before = side
    assert count > 100 and np.abs(before - side).max() < 2e-3  # no step across a boundary (slope * 2e-4 m)
    level_change = grid.levels[1:] != grid.levels[:-1]
    assert level_change.any()


def test_world_has_every_class_and_objects_stand_on_the_ground():
    cfg = WorldConfig(TerrainConfig(**SMALL_TERRAIN), RockConfig(min_diameter=0.1))
    path = np.stack([np.linspace(0, 3, 10), np.zeros(10)], -1)
    placements = [Placement("lander", (2.0, 7.0, 0.0), 0.3), Placement("rover", (-2.0, 4.0, 0.0), 1.0),
                  Placement("astronaut", (1.0, 3.5, 0.0), 2.0)]
    world = build_world(cfg, 7, path, placements, path)
    present = set(np.unique(world.part.face_class).tolist())
    assert present == {REGOLITH, ROCK, ROVER, HUMAN, LANDER}
    assert len(CLASS_NAMES) - 1 == len(present)  # all but sky, which no triangle carries
    for p in world.placements:
        cls = {"lander": LANDER, "rover": ROVER, "astronaut": HUMAN}[p.kind]
        part_z = world.part.vertices[world.part.faces[world.part.face_class == cls]][..., 2]
        assert abs(part_z.min() - p.position[2]) < 1e-4  # lowest point of the object on its ground height
        assert p.position[2] == pytest.approx(world.heightfield.height(*p.position[:2]), abs=0.5)
    again = build_world(cfg, 7, path, placements, path)
    np.testing.assert_array_equal(again.part.vertices, world.part.vertices)
    np.testing.assert_array_equal(again.part.face_albedo, world.part.face_albedo)
    other = build_world(cfg, 8, path, placements, path)
    assert other.part.vertices.shape != world.part.vertices.shape or not np.array_equal(
        other.part.vertices, world.part.vertices)


def test_configs_reject_bad_values_naming_the_field():
    with pytest.raises(ValueError, match="lod_spacings"):
        TerrainConfig(tile_size=1.0, lod_spacings=(0.3,), lod_radii=())
    with pytest.raises(ValueError, match="lod_radii"):
        TerrainConfig(lod_spacings=(0.02, 0.08), lod_radii=(1.0, 2.0))
    with pytest.raises(ValueError, match="k"):
        RockConfig(k=0.0)
    with pytest.raises(ValueError, match="kind"):
        Placement("tree", (0, 0, 0))
    with pytest.raises(TypeError, match="seed"):
        stream(1.5, "x")
    with pytest.raises(ValueError, match="seed"):
        stream(-1, "x")
