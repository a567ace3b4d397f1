"""Build a whole world from one seed: tiles, craters, height field, objects, rocks, and their mesh.

Every random draw comes from a named stream of the seed (:func:`warpsplat.sim.rng.stream`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .config import WorldConfig
from .geometry import MeshPart, concat
from .objects import Placement, contact_points, object_part
from .rng import int_seed, stream
from .rocks import Rocks, rocks_part, sample_rocks
from .terrain import Craters, HeightField, sample_craters
from .terrain_mesh import terrain_part
from .tiles import TileGrid, make_tile_grid


@dataclass
class World:
    part: MeshPart  # every triangle of the world
    heightfield: HeightField
    tiles: TileGrid
    craters: Craters
    rocks: Rocks
    placements: list  # [Placement] with ground z filled in

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return self.tiles.bounds

    def summary(self) -> dict:
        """Counts for meta.json and logs."""
        return {"triangles": self.part.num_faces, "craters": len(self.craters), "rocks": len(self.rocks),
                "tiles": int(self.tiles.levels.size),
                "tiles_per_level": np.bincount(self.tiles.levels.ravel(), minlength=len(self.tiles.spacings)).tolist(),
                "bounds": [float(b) for b in self.bounds]}


def seat(placement: Placement, hf: HeightField) -> Placement:
    """The placement with z set so that its lowest contact point touches the ground."""
    c, s = np.cos(placement.yaw), np.sin(placement.yaw)
    local = contact_points(placement.kind)
    x = placement.position[0] + c * local[:, 0] - s * local[:, 1]
    y = placement.position[1] + s * local[:, 0] + c * local[:, 1]
    z = float(hf.height(x, y).min())
    return Placement(placement.kind, (float(placement.position[0]), float(placement.position[1]), z), placement.yaw)


def check_clearance(placements: list, cameras_xy: np.ndarray, clearance: float) -> None:
    """Raise ``ValueError`` if an object stands within its footprint plus ``clearance`` of a camera."""
    if not len(cameras_xy):
        return
    tree = cKDTree(np.asarray(cameras_xy, dtype=np.float64).reshape(-1, 2))
    for p in placements:
        dist, _ = tree.query(np.asarray(p.position[:2], dtype=np.float64))
        if dist < p.footprint + clearance:
            raise ValueError(f"objects: the {p.kind} at {tuple(round(v, 2) for v in p.position[:2])} stands "
                             f"{dist:.2f} m from the camera path (needs >= {p.footprint + clearance:.2f} m)")


@dataclass
class WorldLayout:
    """Everything of a world but its mesh: the tiles, craters, height field, seated objects and rocks."""

    tiles: TileGrid
    craters: Craters
    heightfield: HeightField
    rocks: Rocks
    placements: list  # [Placement] with ground z filled in


def plan_world(cfg: WorldConfig, seed: int, focus_xy: np.ndarray, placements: list,
               path_xy: np.ndarray) -> WorldLayout:
    """The layout of a world around ``focus_xy [M, 2]`` (fine terrain there), with objects at
    ``placements`` (their z is ignored and set on the ground) and clear of big rocks and craters along
    ``path_xy [K, 2]``."""
    t = cfg.terrain
    focus_xy = np.asarray(focus_xy, dtype=np.float64).reshape(-1, 2)
    path_xy = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
    extent = [focus_xy] + [np.asarray(p.position[:2])[None] + p.footprint * np.array([[-1, -1], [1, 1]])
                           for p in placements]
    tiles = make_tile_grid(t.tile_size, t.lod_spacings, t.lod_radii, t.margin, focus_xy, np.concatenate(extent))
    keepouts = np.array([[p.position[0], p.position[1], p.footprint] for p in placements]).reshape(-1, 3)
    craters = sample_craters(t, stream(seed, "craters"), tiles, path_xy, keepouts)
    hf = HeightField(t, int_seed(stream(seed, "noise")), craters, tiles)
    placed = [seat(p, hf) for p in placements]
    rocks = sample_rocks(cfg.rocks, stream(seed, "rocks"), hf, tiles, path_xy, keepouts)
    return WorldLayout(tiles, craters, hf, rocks, placed)


def mesh_world(layout: WorldLayout, cfg: WorldConfig, seed: int, detail=None) -> World:
    """The world's mesh. ``detail [ny, nx] bool`` (None: every tile) crops it: the tiles it marks are
    meshed as in the whole world (same heights, albedo, speckle and rocks), the others at the coarsest
    level and without rocks (a slice of a large world whose cameras never see those tiles up close)."""
    tiles = layout.tiles
    rock_keep = None
    if detail is not None:
        detail = np.asarray(detail, dtype=bool)
        if detail.shape != tiles.shape:
            raise ValueError(f"detail must have the tile grid's shape {tiles.shape}, got {detail.shape}")
        r = 0.5 * layout.rocks.diameter
        c = layout.rocks.centre
        i0, j0 = tiles.tile_index(c[:, 0] - r, c[:, 1] - r)
        i1, j1 = tiles.tile_index(c[:, 0] + r, c[:, 1] + r)
        rock_keep = detail[i0, j0] & detail[i1, j1] & detail[i0, j1] & detail[i1, j0]
    parts = [terrain_part(layout.heightfield, cfg.terrain, seed, detail),
             rocks_part(layout.rocks, stream(seed, "rock-shapes"), cfg.terrain.albedo, rock_keep)]
    parts += [object_part(p) for p in layout.placements]
    return World(concat(parts), layout.heightfield, tiles, layout.craters, layout.rocks, layout.placements)


def build_world(cfg: WorldConfig, seed: int, focus_xy: np.ndarray, placements: list,
                path_xy: np.ndarray) -> World:
    """A whole world (:func:`plan_world`, then :func:`mesh_world` of every tile)."""
    return mesh_world(plan_world(cfg, seed, focus_xy, placements, path_xy), cfg, seed)
