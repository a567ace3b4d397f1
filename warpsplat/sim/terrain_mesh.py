"""Mesh the height field tile by tile at each tile's level of detail, without cracks.

A tile of level k is a regular grid of ``tile_size / lod_spacings[k]`` cells. Where a neighbour is
coarser, the tile's vertices along the shared edge are moved onto the neighbour's straight edge
segments (linear interpolation between the coarse vertices, which both tiles share), so the two
meshes meet exactly: no cracks and no skirts.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..constants import REGOLITH
from .config import TerrainConfig
from .geometry import NATURAL, MeshPart
from .noise import fractal, octaves
from .rng import stream
from .terrain import HeightField

SPECKLE_LEVELS = 2  # per-triangle albedo jitter on this many of the finest levels
SPECKLE_CLIP = 2.5  # jitter is a normal deviate clipped to +- this
ALBEDO_MAX_WAVELENGTH = 8.0  # m, the albedo noise's octaves span these wavelengths
ALBEDO_MIN_WAVELENGTH = 0.25  # m


@lru_cache(maxsize=16)
def _grid_faces(n: int) -> np.ndarray:
    """Two counter-clockwise (seen from +z) triangles per cell of an (n+1) x (n+1) vertex grid.  # [2 n^2, 3]"""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    v00 = (i * (n + 1) + j).ravel()
    v01, v10 = v00 + 1, v00 + n + 1
    v11 = v10 + 1
    return np.concatenate([np.stack([v00, v01, v11], 1), np.stack([v00, v11, v10], 1)]).astype(np.int32)


def _stitch_edge(edge: np.ndarray, ratio: int) -> np.ndarray:
    """Heights along an edge of n+1 vertices replaced by the interpolation of every ``ratio``-th one."""
    n = edge.shape[0] - 1
    coarse = edge[::ratio]
    return np.interp(np.arange(n + 1) / ratio, np.arange(coarse.shape[0]), coarse)


def stitch(Z: np.ndarray, n: int, neighbour_cells: dict) -> np.ndarray:
    """Move the edge vertices of a tile's height grid onto coarser neighbours' edges.

    ``neighbour_cells`` maps ``"south" | "north" | "west" | "east"`` to the neighbour's cells per side.
    """
    Z = Z.copy()
    sides = {"south": (0, slice(None)), "north": (-1, slice(None)),
             "west": (slice(None), 0), "east": (slice(None), -1)}
    for side, m in neighbour_cells.items():
        if m < n:
            Z[sides[side]] = _stitch_edge(Z[sides[side]], n // m)
    return Z


def _neighbour_cells(cells: np.ndarray, i: int, j: int) -> dict:
    ny, nx = cells.shape
    out = {}
    if i > 0:
        out["south"] = cells[i - 1, j]
    if i < ny - 1:
        out["north"] = cells[i + 1, j]
    if j > 0:
        out["west"] = cells[i, j - 1]
    if j < nx - 1:
        out["east"] = cells[i, j + 1]
    return out


def terrain_part(hf: HeightField, cfg: TerrainConfig, seed: int, detail=None) -> MeshPart:
    """The terrain of the whole world as one smooth-shaded part of class regolith. ``detail [ny, nx]
    bool`` (None: all): the tiles meshed at their own level; the others at the coarsest (a crop of
    the world: the detailed tiles' triangles, albedo and speckle are those of the whole world's mesh,
    but along the crop's edge, stitched to coarse neighbours).

    The noise of all tiles is evaluated in one batch (numpy's per-call cost dominates small tiles).
    """
    tiles = hf.tiles
    ny, nx = tiles.shape
    levels = tiles.levels if detail is None else np.where(detail, tiles.levels, len(tiles.spacings) - 1)
    cells = np.round(tiles.tile_size / np.asarray(tiles.spacings)).astype(int)[levels]  # [ny, nx]
    order = [(i, j) for i in range(ny) for j in range(nx)]
    axes = [hf.tile_axes(i, j, int(cells[i, j])) for i, j in order]
    grids = [np.meshgrid(xs, ys) for xs, ys in axes]
    sizes = np.cumsum([0] + [X.size for X, _ in grids])
    noise = hf.noise(np.concatenate([X.ravel() for X, _ in grids]), np.concatenate([Y.ravel() for _, Y in grids]))
    verts, norms, faces, face_levels = [], [], [], []
    offset = 0
    for k, ((i, j), (xs, ys), (X, Y)) in enumerate(zip(order, axes, grids)):
        n = int(cells[i, j])
        Z = hf.add_tile_craters(i, j, xs, ys, noise[sizes[k]:sizes[k + 1]].reshape(X.shape).copy())
        Z = stitch(Z, n, _neighbour_cells(cells, i, j))
        gy, gx = np.gradient(Z, tiles.tile_size / n)
        normal = np.stack([-gx, -gy, np.ones_like(Z)], -1)
        normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
        verts.append(np.stack([X, Y, Z], -1).reshape(-1, 3))
        norms.append(normal.reshape(-1, 3))
        faces.append(_grid_faces(n) + offset)
        face_levels.append(np.full(2 * n * n, levels[i, j]))
        offset += X.size
    vertices, faces, face_levels = np.concatenate(verts), np.concatenate(faces), np.concatenate(face_levels)
    F = faces.shape[0]
    return MeshPart(
        vertices=vertices.astype(np.float32),
        faces=faces.astype(np.int32),
        normals=np.concatenate(norms).astype(np.float32),
        face_class=np.full(F, REGOLITH, dtype=np.int32),
        face_albedo=terrain_albedo((vertices[faces[:, 0]] + vertices[faces[:, 1]] + vertices[faces[:, 2]]) / 3.0,
                                   face_levels, cfg, seed, _speckle_index(tiles, levels)),
        face_limb=np.ones(F, dtype=np.float32),
        face_group=np.full(F, NATURAL, dtype=np.int32),
    ).check()


def _speckle_index(tiles, levels: np.ndarray):
    """Where the speckled (fine) triangles of a mesh meshed at ``levels [ny, nx]`` sit among the whole
    world's (meshed at ``tiles.levels``): ``(index [S] int, count)``, or None when the levels are the
    world's own. Tiles are meshed row by row, each tile's triangles in one block."""
    if np.array_equal(levels, tiles.levels):
        return None
    cells = np.round(tiles.tile_size / np.asarray(tiles.spacings)).astype(int)
    whole = np.where(tiles.levels < SPECKLE_LEVELS, 2 * cells[tiles.levels] ** 2, 0).ravel()  # [tiles]
    start = np.concatenate([[0], np.cumsum(whole)])
    kept = np.nonzero((levels.ravel() < SPECKLE_LEVELS))[0]
    if not np.array_equal(levels.ravel()[kept], tiles.levels.ravel()[kept]):
        raise ValueError(f"detail: a cropped tile's coarsest level must not be speckled (levels < {SPECKLE_LEVELS})"
                         f"; this world has {len(tiles.spacings)} levels")
    index = np.concatenate([np.arange(start[t], start[t + 1]) for t in kept]) if kept.size else np.zeros(0, int)
    return index, int(start[-1])


def terrain_albedo(centres: np.ndarray, levels: np.ndarray, cfg: TerrainConfig, seed: int,
                   speckle_index=None) -> np.ndarray:
    """Per-triangle regolith albedo: large-scale noise, plus speckle on the finest levels.  # [F, 3] -> [F, 3]

    ``speckle_index``: ``(index [S], count)`` of a cropped mesh's fine triangles among the whole world's
    ``count`` (see :func:`_speckle_index`), so that they take the whole world's speckle; None: all."""
    lam = octaves(ALBEDO_MAX_WAVELENGTH, ALBEDO_MIN_WAVELENGTH)
    weights = (lam / lam[0]) ** 0.5
    weights /= weights.sum()
    albedo_seed = int(stream(seed, "albedo").integers(0, 2**31 - 1))
    variation = 1.0 + cfg.albedo_variation * fractal(centres[:, 0], centres[:, 1], albedo_seed, lam, weights)
    fine = levels < SPECKLE_LEVELS
    if cfg.speckle > 0 and fine.any():
        jitter = stream(seed, "speckle").standard_normal(int(fine.sum()) if speckle_index is None
                                                         else speckle_index[1])
        jitter = jitter if speckle_index is None else jitter[speckle_index[0]]
        variation[fine] *= 1.0 + cfg.speckle * np.clip(jitter, -SPECKLE_CLIP, SPECKLE_CLIP)
    return (np.clip(variation, 0.05, None)[:, None] * np.asarray(cfg.albedo)[None]).astype(np.float32)
