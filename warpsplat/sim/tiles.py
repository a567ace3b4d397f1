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
