"""The world's square tiles and their level of detail (LOD), set by the distance from the cameras' path.

Tile (i, j) covers ``[x0 + j T, x0 + (j+1) T] x [y0 + i T, y0 + (i+1) T]`` (row i runs north). Level 0
is the finest. Items too small to be resolved by a coarse level (small craters, small rocks) are only
made where every tile they touch is fine enough: see :meth:`TileGrid.box_max_level`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass
class TileGrid:
    x0: float  # m, west edge of the world
    y0: float  # m, south edge
    tile_size: float  # m
    levels: np.ndarray  # [ny, nx] int, LOD level of each tile
    spacings: tuple  # m, vertex spacing of each level

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.levels.shape)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the world."""
        ny, nx = self.shape
        return (self.x0, self.y0, self.x0 + nx * self.tile_size, self.y0 + ny * self.tile_size)

    def tile_index(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Row and column of the tile holding each point, clipped to the world.  # [N], [N] -> [N], [N]"""
        ny, nx = self.shape
        i = np.clip(np.floor((np.asarray(y) - self.y0) / self.tile_size).astype(np.int64), 0, ny - 1)
        j = np.clip(np.floor((np.asarray(x) - self.x0) / self.tile_size).astype(np.int64), 0, nx - 1)
        return i, j

    def box_max_level(self, xmin, ymin, xmax, ymax) -> np.ndarray:
        """Coarsest level among the tiles each axis-aligned box touches.  # [N] x4 -> [N] int"""
        i0, j0 = self.tile_index(xmin, ymin)
        i1, j1 = self.tile_index(xmax, ymax)
        out = np.zeros(np.shape(i0), dtype=np.int64)
        for k in range(len(self.spacings) - 1):
            coarser = np.pad((self.levels > k).astype(np.int64), ((1, 0), (1, 0))).cumsum(0).cumsum(1)
            count = coarser[i1 + 1, j1 + 1] - coarser[i0, j1 + 1] - coarser[i1 + 1, j0] + coarser[i0, j0]
            out += count > 0
        return out

    def coarsest_level_for(self, sizes, resolve: float) -> np.ndarray:
        """For items of these sizes, the coarsest level whose spacing is <= size / resolve (-1: none)."""
        sp = np.asarray(self.spacings)
        return np.searchsorted(sp, np.asarray(sizes) / resolve, side="right") - 1


def make_tile_grid(tile_size: float, spacings, radii, margin: float, focus_xy: np.ndarray,
                   extent_xy: np.ndarray) -> TileGrid:
    """Tiles covering ``extent_xy`` (points, ``[M, 2]``) plus ``margin``; each tile takes the finest
    level whose radius reaches it from the nearest focus point (``[K, 2]``, e.g. camera positions)."""
    focus_xy = np.asarray(focus_xy, dtype=np.float64).reshape(-1, 2)
    extent_xy = np.concatenate([np.asarray(extent_xy, dtype=np.float64).reshape(-1, 2), focus_xy])
    lo = np.floor((extent_xy.min(0) - margin) / tile_size) * tile_size
    hi = np.ceil((extent_xy.max(0) + margin) / tile_size) * tile_size
    nx, ny = np.round((hi - lo) / tile_size).astype(int)
    jj, ii = np.meshgrid(np.arange(nx), np.arange(ny))
    centres = np.stack([lo[0] + (jj + 0.5) * tile_size, lo[1] + (ii + 0.5) * tile_size], -1).reshape(-1, 2)
    dist, _ = cKDTree(focus_xy).query(centres)
    dist = np.maximum(dist - tile_size * np.sqrt(0.5), 0.0)  # nearest point of the tile, conservatively
    levels = np.searchsorted(np.asarray(radii, dtype=np.float64), dist, side="right").reshape(ny, nx)
    return TileGrid(float(lo[0]), float(lo[1]), float(tile_size), levels, tuple(spacings))


VIEW_SAMPLES_PER_SIDE = 5  # points per tile side tested against the cameras' view (corners included)
VIEW_ANGLE_SLACK_DEG = 5.0  # widening of each camera's horizontal field of view for the test
VIEW_NEAR_TILES = 2.0  # tiles within this many tile sides of a camera always count as seen


def tiles_in_view(tiles: TileGrid, c2w: np.ndarray, K: np.ndarray, width: int, height: int,
                  max_depth: float) -> np.ndarray:
    """Which tiles the cameras ``c2w [C, 4, 4]`` may see within the z-depth ``max_depth``, judged from
    above (conservative): a tile counts when a point of a grid over it lies within a camera's
    horizontal field of view (widened by ``VIEW_ANGLE_SLACK_DEG``) and its reach (the longest ray to
    ``max_depth``, plus half a tile's diagonal), or within ``VIEW_NEAR_TILES`` tile sides of it; and
    the neighbours of such tiles (a seen tile's edges are then stitched as in the whole world, and a
    rock on it lies within the marked tiles).  # -> [ny, nx] bool"""
    c2w = np.asarray(c2w, dtype=np.float64).reshape(-1, 4, 4)
    u = np.concatenate([np.linspace(0, width, 9), np.full(9, width), np.linspace(0, width, 9), np.zeros(9)])
    v = np.concatenate([np.zeros(9), np.linspace(0, height, 9), np.full(9, height), np.linspace(0, height, 9)])
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)  # [B, 3], z = 1
    reach = max_depth * float(np.linalg.norm(rays, axis=1).max()) + tiles.tile_size * np.sqrt(0.5)
    ny, nx = tiles.shape
    frac = (np.arange(VIEW_SAMPLES_PER_SIDE) / (VIEW_SAMPLES_PER_SIDE - 1)) * tiles.tile_size
    sx = (tiles.x0 + tiles.tile_size * np.arange(nx)[:, None] + frac[None]).ravel()  # [nx * S]
    sy = (tiles.y0 + tiles.tile_size * np.arange(ny)[:, None] + frac[None]).ravel()  # [ny * S]
    X, Y = np.meshgrid(sx, sy)  # [ny * S, nx * S]
    seen = np.zeros(X.shape, dtype=bool)
    slack = np.radians(VIEW_ANGLE_SLACK_DEG)
    for pose in c2w:
        world = rays @ pose[:3, :3].T  # [B, 3] ray directions in the world
        forward = np.arctan2(pose[1, 2], pose[0, 2])
        bearings = np.angle(np.exp(1j * (np.arctan2(world[:, 1], world[:, 0]) - forward)))
        half = float(np.abs(bearings).max()) + slack
        dx, dy = X - pose[0, 3], Y - pose[1, 3]
        dist = np.hypot(dx, dy)
        rel = np.abs(np.angle(np.exp(1j * (np.arctan2(dy, dx) - forward))))
        seen |= ((dist <= reach) & (rel <= half)) | (dist <= VIEW_NEAR_TILES * tiles.tile_size)
    S = VIEW_SAMPLES_PER_SIDE
    seen = np.pad(seen.reshape(ny, S, nx, S).any(axis=(1, 3)), 1)
    return np.logical_or.reduce([seen[1 + di:ny + 1 + di, 1 + dj:nx + 1 + dj]
                                 for di in (-1, 0, 1) for dj in (-1, 0, 1)])
