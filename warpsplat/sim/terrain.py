"""The elevation model: multi-scale gradient noise plus simple craters from an equilibrium population.

Craters follow the cumulative size-frequency distribution N(>D) = c D^-2 per m^2 (small lunar craters
near equilibrium; c = 10^-1.1 after Trask). Each is a simple bowl, depth/diameter 0.2 when fresh, with
a raised rim and an ejecta blanket falling off as (R/r)^3 out to 2R; degraded craters are shallower.
``HeightField.height`` evaluates the one surface anywhere; ``HeightField.tile_heights`` on a tile grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .config import TerrainConfig
from .noise import fractal, octaves
from .tiles import TileGrid

EJECTA_EXTENT = 2.0  # the ejecta blanket reaches this many crater radii
PATH_CRATER_CLEARANCE = 1.0  # m between the path and the rim of a crater too large to drive through
OBJECT_CRATER_MIN_DIAMETER = 0.5  # m; craters at least this large keep clear of the objects' footprints


@dataclass
class Craters:
    x: np.ndarray  # [C] m
    y: np.ndarray  # [C] m
    diameter: np.ndarray  # [C] m
    depth: np.ndarray  # [C] m, rim crest to floor
    rim: np.ndarray  # [C] m, rim height above the surroundings

    def __len__(self) -> int:
        return int(self.x.shape[0])

    @property
    def reach(self) -> np.ndarray:
        """Radius beyond which a crater leaves the surface untouched.  # [C]"""
        return 0.5 * EJECTA_EXTENT * self.diameter


def crater_relief(r: np.ndarray, radius: float, depth: float, rim: float) -> np.ndarray:
    """Height change of a simple crater at distance ``r`` from its centre.  # [...] -> [...]"""
    t = np.asarray(r) / radius
    bowl = rim - depth * (1.0 - t * t)
    tail = (1.0 / EJECTA_EXTENT) ** 3
    ejecta = rim * (np.maximum(t, 1.0) ** -3 - tail) / (1.0 - tail)
    return np.where(t < 1.0, bowl, np.where(t < EJECTA_EXTENT, ejecta, 0.0))


def sample_craters(cfg: TerrainConfig, rng: np.random.Generator, tiles: TileGrid, path_xy: np.ndarray,
                   keepouts: np.ndarray) -> Craters:
    """Craters over the world where the mesh resolves them, clear of the path (large ones) and of the
    objects' footprints (``keepouts [K, 3]``: x, y, radius)."""
    xmin, ymin, xmax, ymax = tiles.bounds
    dmin, dmax = cfg.crater_min_diameter, cfg.crater_max_diameter
    span = dmin ** -2 - dmax ** -2
    n = rng.poisson((xmax - xmin) * (ymax - ymin) * cfg.crater_density * span)
    diameter = (dmin ** -2 - rng.random(n) * span) ** -0.5  # inverse of the cumulative N(>D)
    x = rng.uniform(xmin, xmax, n)
    y = rng.uniform(ymin, ymax, n)
    # degraded craters outnumber fresh ones on an equilibrium surface: freshness skewed low
    fresh = cfg.crater_min_freshness + (1.0 - cfg.crater_min_freshness) * rng.random(n) ** 2
    reach = 0.5 * EJECTA_EXTENT * diameter
    keep = tiles.box_max_level(x - reach, y - reach, x + reach, y + reach) <= tiles.coarsest_level_for(
        diameter, cfg.crater_resolve)
    if len(path_xy):
        dist, _ = cKDTree(path_xy).query(np.stack([x, y], -1))
        keep &= (diameter <= cfg.crater_path_max_diameter) | (dist > 0.5 * diameter + PATH_CRATER_CLEARANCE)
    for ox, oy, orad in np.asarray(keepouts, dtype=np.float64).reshape(-1, 3):
        clear = np.hypot(x - ox, y - oy) > reach + orad
        keep &= clear | (diameter < OBJECT_CRATER_MIN_DIAMETER)
    return Craters(x[keep], y[keep], diameter[keep], (cfg.crater_depth_ratio * diameter * fresh)[keep],
                   (cfg.crater_rim_ratio * diameter * fresh)[keep])


class HeightField:
    """z = noise(x, y) + sum of crater reliefs; craters are bucketed by the tiles they reach."""

    def __init__(self, cfg: TerrainConfig, noise_seed: int, craters: Craters, tiles: TileGrid):
        self.cfg, self.seed, self.craters, self.tiles = cfg, int(noise_seed), craters, tiles
        self.wavelengths = octaves(cfg.noise_wavelength, cfg.noise_min_wavelength)
        self.amplitudes = cfg.noise_amplitude * (self.wavelengths / cfg.noise_wavelength) ** cfg.roughness
        ny, nx = tiles.shape
        self._buckets: list[list[int]] = [[] for _ in range(ny * nx)]
        c = craters
        i0, j0 = tiles.tile_index(c.x - c.reach, c.y - c.reach)
        i1, j1 = tiles.tile_index(c.x + c.reach, c.y + c.reach)
        for k in range(len(c)):
            for i in range(i0[k], i1[k] + 1):
                for j in range(j0[k], j1[k] + 1):
                    self._buckets[i * nx + j].append(k)

    def noise(self, x, y) -> np.ndarray:
        return fractal(x, y, self.seed, self.wavelengths, self.amplitudes)

    def _add_craters(self, z: np.ndarray, x: np.ndarray, y: np.ndarray, ids) -> None:
        c = self.craters
        for k in ids:
            r = np.hypot(x - c.x[k], y - c.y[k])
            near = r < c.reach[k]
            if near.any():
                z[near] += crater_relief(r[near], 0.5 * c.diameter[k], c.depth[k], c.rim[k])

    def height(self, x, y) -> np.ndarray:
        """Surface height at arbitrary points (rocks and objects excluded).  # [...] -> [...]"""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        shape = np.broadcast(x, y).shape
        x, y = np.broadcast_to(x, shape).ravel(), np.broadcast_to(y, shape).ravel()
        z = self.noise(x, y)
        i, j = self.tiles.tile_index(x, y)
        tile = i * self.tiles.shape[1] + j
        for t in np.unique(tile):
            sel = np.nonzero(tile == t)[0]
            zs = z[sel]
            self._add_craters(zs, x[sel], y[sel], self._buckets[t])
            z[sel] = zs
        return z.reshape(shape)

    def tile_axes(self, i: int, j: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """x and y of tile (i, j)'s grid of n x n cells.  # -> [n+1], [n+1]"""
        T = self.tiles.tile_size
        frac = np.arange(n + 1) / n
        return self.tiles.x0 + T * j + T * frac, self.tiles.y0 + T * i + T * frac

    def add_tile_craters(self, i: int, j: int, xs: np.ndarray, ys: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """Add the craters reaching tile (i, j) to its noise heights ``Z [n+1, n+1]`` (in place)."""
        c = self.craters
        n = xs.shape[0] - 1
        step = self.tiles.tile_size / n
        X, Y = np.meshgrid(xs, ys)
        for k in self._buckets[i * self.tiles.shape[1] + j]:
            reach = c.reach[k]
            a0 = max(int(np.floor((c.x[k] - reach - xs[0]) / step)), 0)
            a1 = min(int(np.ceil((c.x[k] + reach - xs[0]) / step)) + 1, n + 1)
            b0 = max(int(np.floor((c.y[k] - reach - ys[0]) / step)), 0)
            b1 = min(int(np.ceil((c.y[k] + reach - ys[0]) / step)) + 1, n + 1)
            if a0 < a1 and b0 < b1:
                self._add_craters(Z[b0:b1, a0:a1], X[b0:b1, a0:a1], Y[b0:b1, a0:a1], [k])
        return Z

    def tile_heights(self, i: int, j: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Heights on tile (i, j)'s grid of n x n cells.  # -> x [n+1], y [n+1], z [n+1, n+1] (z[row=y, col=x])"""
        xs, ys = self.tile_axes(i, j, n)
        X, Y = np.meshgrid(xs, ys)
        return xs, ys, self.add_tile_craters(i, j, xs, ys, self.noise(X, Y))
