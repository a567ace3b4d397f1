"""Rocks after the Golombek & Rapp (1997) size-frequency model, as irregular half-buried meshes.

The cumulative fractional area covered by rocks of diameter >= D is F(D) = k exp(-q D); the number of
rocks per m^2 per metre of diameter is therefore n(D) = -F'(D) / (pi D^2 / 4) = 4 k q exp(-q D) / (pi D^2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from ..constants import ROCK
from .config import RockConfig
from .geometry import NATURAL, MeshPart, concat, flat_part
from .terrain import HeightField
from .tiles import TileGrid

# icosphere subdivisions by rock diameter: below each bound, the matching level (else the last + 1)
ROCK_DETAIL_BOUNDS = (0.2, 0.8)
ROCK_DETAIL_LEVELS = (1, 2, 3)
ROCK_BUMPS = 3  # sinusoidal bumps that make a sphere a rock
ROCK_TILT_DEG = 12.0  # max tilt of a rock's axes off the vertical
FOOTPRINT_SAMPLES = 8  # terrain heights sampled around a rock to seat it


def number_density(D: np.ndarray, k: float, q: float) -> np.ndarray:
    """Rocks per m^2 per metre of diameter at diameter D.  # [...] -> [...]"""
    D = np.asarray(D, dtype=np.float64)
    return 4.0 * k * q * np.exp(-q * D) / (np.pi * D * D)


def _cumulative(cfg: RockConfig) -> tuple[np.ndarray, np.ndarray]:
    """Diameters and the number per m^2 of rocks between min_diameter and each of them."""
    D = np.geomspace(cfg.min_diameter, cfg.max_diameter, 2048)
    n = number_density(D, cfg.k, cfg.q)
    steps = 0.5 * (n[1:] + n[:-1]) * np.diff(D)
    return D, np.concatenate([[0.0], np.cumsum(steps)])


@dataclass
class Rocks:
    centre: np.ndarray  # [N, 3] m
    axes: np.ndarray  # [N, 3] semi-axes (m): two horizontal, then the vertical one
    yaw: np.ndarray  # [N] radians
    brightness: np.ndarray  # [N] albedo factor over the regolith

    def __len__(self) -> int:
        return int(self.centre.shape[0])

    @property
    def diameter(self) -> np.ndarray:
        return 2.0 * self.axes[:, 0]


def sample_rocks(cfg: RockConfig, rng: np.random.Generator, hf: HeightField, tiles: TileGrid,
                 path_xy: np.ndarray, keepouts: np.ndarray) -> Rocks:
    """Rocks over the world where the mesh resolves them, seated on the height field; large rocks keep
    clear of the path, all rocks of the objects' footprints (``keepouts [K, 3]``: x, y, radius)."""
    xmin, ymin, xmax, ymax = tiles.bounds
    D_table, N_table = _cumulative(cfg)
    n = rng.poisson((xmax - xmin) * (ymax - ymin) * N_table[-1])
    D = np.interp(rng.random(n) * N_table[-1], N_table, D_table)
    x = rng.uniform(xmin, xmax, n)
    y = rng.uniform(ymin, ymax, n)
    shape = rng.uniform([0.6, 0.35], [1.0, 0.7], (n, 2))
    yaw = rng.uniform(0.0, 2.0 * np.pi, n)
    brightness = rng.uniform(*cfg.brightness, n)
    burial = rng.uniform(*cfg.burial, n)
    r = 0.5 * D
    keep = tiles.box_max_level(x - r, y - r, x + r, y + r) <= tiles.coarsest_level_for(D, cfg.resolve)
    if len(path_xy):
        dist, _ = cKDTree(path_xy).query(np.stack([x, y], -1))
        keep &= (D <= cfg.path_max_diameter) | (dist > cfg.path_clearance + r)
    for ox, oy, orad in np.asarray(keepouts, dtype=np.float64).reshape(-1, 3):
        keep &= np.hypot(x - ox, y - oy) > orad + r
    x, y, r, shape, yaw, brightness, burial = (a[keep] for a in (x, y, r, shape, yaw, brightness, burial))
    axes = np.stack([r, r * shape[:, 0], r * shape[:, 1]], -1)
    ang = np.linspace(0.0, 2.0 * np.pi, FOOTPRINT_SAMPLES, endpoint=False)
    ring_x = x[:, None] + 0.7 * r[:, None] * np.cos(ang)
    ring_y = y[:, None] + 0.7 * r[:, None] * np.sin(ang)
    ground = np.minimum(hf.height(x, y), hf.height(ring_x, ring_y).min(axis=1))
    z = ground + axes[:, 2] * (1.0 - 2.0 * burial)
    return Rocks(np.stack([x, y, z], -1), axes, yaw, brightness)


def _rotation(yaw: np.ndarray, tilt: np.ndarray, tilt_dir: np.ndarray) -> np.ndarray:
    """Rotations: tilt about a horizontal axis, then yaw about z.  # [N] x3 -> [N, 3, 3]"""
    axis = np.stack([np.cos(tilt_dir), np.sin(tilt_dir), np.zeros_like(tilt_dir)], -1)
    R = np.empty((yaw.shape[0], 3, 3))
    for k in range(yaw.shape[0]):
        c, s = np.cos(yaw[k]), np.sin(yaw[k])
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        a = axis[k]
        K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
        Rt = np.eye(3) + np.sin(tilt[k]) * K + (1.0 - np.cos(tilt[k])) * (K @ K)
        R[k] = Rz @ Rt
    return R


def rocks_part(rocks: Rocks, rng: np.random.Generator, base_albedo, keep=None) -> MeshPart:
    """Flat-shaded rock meshes: bumpy icospheres scaled to each rock's axes; ``keep [N] bool`` (None:
    all) meshes only those rocks, each shaped as among all of them."""
    keep = np.ones(len(rocks), dtype=bool) if keep is None else np.asarray(keep, dtype=bool)
    if not keep.any():
        return flat_part(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), ROCK, base_albedo, 1.0, NATURAL)
    detail = np.asarray(ROCK_DETAIL_LEVELS)[np.searchsorted(ROCK_DETAIL_BOUNDS, rocks.diameter)]
    N = len(rocks)
    w = rng.standard_normal((N, ROCK_BUMPS, 3))
    w /= np.linalg.norm(w, axis=-1, keepdims=True)
    freq = rng.uniform(1.5, 4.0, (N, ROCK_BUMPS))
    phase = rng.uniform(0.0, 2.0 * np.pi, (N, ROCK_BUMPS))
    amp = rng.uniform(0.04, 0.12, (N, ROCK_BUMPS)) / np.arange(1, ROCK_BUMPS + 1)
    R = _rotation(rocks.yaw, np.radians(rng.uniform(0.0, ROCK_TILT_DEG, N)), rng.uniform(0, 2 * np.pi, N))
    jitter = rng.standard_normal(N)
    parts = []
    for level in np.unique(detail):
        sel = np.nonzero((detail == level) & keep)[0]
        if sel.size == 0:
            continue
        sphere = trimesh.creation.icosphere(subdivisions=int(level))
        U = np.asarray(sphere.vertices)  # [V, 3]
        F = np.asarray(sphere.faces)
        proj = np.einsum("vc,nbc->nbv", U, w[sel])  # [n, bumps, V]
        radius = 1.0 + (amp[sel, :, None] * np.sin(freq[sel, :, None] * proj + phase[sel, :, None])).sum(1)
        local = radius[..., None] * U[None] * rocks.axes[sel, None, :]  # [n, V, 3]
        world = np.einsum("nij,nvj->nvi", R[sel], local) + rocks.centre[sel, None, :]
        faces = (F[None] + U.shape[0] * np.arange(sel.size)[:, None, None]).reshape(-1, 3)
        shade = rocks.brightness[sel] * (1.0 + 0.05 * jitter[sel])
        albedo = np.repeat(shade, F.shape[0])[:, None] * np.asarray(base_albedo)[None]
        parts.append(flat_part(world.reshape(-1, 3), faces, ROCK, albedo, 1.0, NATURAL))
    return concat(parts)
