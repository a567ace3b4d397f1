"""The ground-truth rocks of a split, for rock recall by size and range (issue 28).

A rock is an 8-connected component of a frame's ground-truth rock mask, where two neighbouring rock
pixels whose z-depths differ by more than ``jump`` times the nearer one are not connected (a rock in
front of another is two rocks). Its diameter is that of the circle of its visible metric area
``A = sum_pixels z^2 / (fx fy)`` (``sqrt(4 A / pi)``; ``sqrt(4 n / pi) z / f`` for n pixels at one
depth), its range its median z-depth. What is seen is measured: a rock partly buried, hidden or cut by
the image border (``border``) counts by its visible part, a lower bound of its size; rocks touching
at one depth merge into one. A rock seen in k frames counts k times.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ...constants import ROCK, SEG_ROCK_DEPTH_JUMP

NEIGHBOURS = ((0, 1), (1, -1), (1, 0), (1, 1))  # (dy, dx): with their opposites, the 8 neighbours


@dataclass
class SplitRocks:
    """The rocks of N frames of ``frame_size = H * W`` pixels: ``pixels [P]`` int64 sorted flat indices
    into the frames' ``[N * H * W]`` pixels, ``rock [P]`` int64 the rock of each pixel, and per rock
    ``diameter [R]`` m, ``range [R]`` m (median z-depth), ``border [R]`` bool (touches the image border)."""

    pixels: np.ndarray
    rock: np.ndarray
    diameter: np.ndarray
    range: np.ndarray
    border: np.ndarray
    frame_size: int

    def __len__(self) -> int:
        return int(self.diameter.shape[0])

    def pixel_counts(self) -> np.ndarray:
        """Pixels of each rock.  # [R] int64"""
        return np.bincount(self.rock, minlength=len(self))


def _links(mask: np.ndarray, depth: np.ndarray, jump: float):
    """(a, b) flat pixel indices of the connected neighbour pairs of ``mask [H, W]``."""
    H, W = mask.shape
    flat = np.arange(H * W).reshape(H, W)
    out_a, out_b = [], []
    for dy, dx in NEIGHBOURS:
        a = (slice(0, H - dy), slice(max(0, -dx), W - max(0, dx)))
        b = (slice(dy, H), slice(max(0, dx), W - max(0, -dx)))
        za, zb = depth[a], depth[b]
        linked = mask[a] & mask[b] & (np.abs(za - zb) <= jump * np.minimum(za, zb))
        out_a.append(flat[a][linked])
        out_b.append(flat[b][linked])
    return np.concatenate(out_a), np.concatenate(out_b)


def frame_rocks(labels: np.ndarray, depth: np.ndarray, fx: float, fy: float,
                jump: float = SEG_ROCK_DEPTH_JUMP) -> SplitRocks:
    """The rocks of one frame: ``labels [H, W]`` class ids, ``depth [H, W]`` z-depth (m), focal lengths
    in pixels. Rock pixels without a finite positive depth are left out."""
    labels, depth = np.asarray(labels), np.asarray(depth, dtype=np.float64)
    if labels.shape != depth.shape or labels.ndim != 2:
        raise ValueError(f"labels and depth must both be [H, W], got {labels.shape} and {depth.shape}")
    H, W = labels.shape
    mask = (labels == ROCK) & np.isfinite(depth) & (depth > 0)
    pixels = np.flatnonzero(mask)
    node = np.full(H * W, -1, dtype=np.int64)
    node[pixels] = np.arange(pixels.size)
    a, b = _links(mask, np.where(mask, depth, 0.0), jump)
    graph = coo_matrix((np.ones(a.size), (node[a], node[b])), shape=(pixels.size, pixels.size))
    count, rock = connected_components(graph, directed=False) if pixels.size else (0, np.zeros(0, np.int64))
    rock = rock.astype(np.int64)
    z = depth.reshape(-1)[pixels]
    area = np.bincount(rock, weights=z * z / (fx * fy), minlength=count)
    ys, xs = np.divmod(pixels, W)
    edge = (ys == 0) | (ys == H - 1) | (xs == 0) | (xs == W - 1)
    median = ndimage.median(z, labels=rock + 1, index=np.arange(1, count + 1)) if count else []
    return SplitRocks(pixels.astype(np.int64), rock, np.sqrt(4 * area / np.pi), np.asarray(median, np.float64),
                      np.bincount(rock, weights=edge, minlength=count) > 0, H * W)


def split_rocks(labels: np.ndarray, depth: np.ndarray, focal: np.ndarray,
                jump: float = SEG_ROCK_DEPTH_JUMP) -> SplitRocks:
    """The rocks of N frames: ``labels [N, H, W]``, ``depth [N, H, W]`` (m), ``focal [N, 2]`` (fx, fy) px."""
    labels, depth, focal = np.asarray(labels), np.asarray(depth), np.asarray(focal, dtype=np.float64)
    if labels.ndim != 3 or depth.shape != labels.shape or focal.shape != (labels.shape[0], 2):
        raise ValueError(f"labels, depth, focal must be [N, H, W], [N, H, W], [N, 2], got {labels.shape}, "
                         f"{depth.shape}, {focal.shape}")
    parts = [frame_rocks(labels[i], depth[i], focal[i, 0], focal[i, 1], jump) for i in range(labels.shape[0])]
    size = labels.shape[1] * labels.shape[2]
    offsets = np.cumsum([0] + [len(p) for p in parts])
    cat = (lambda xs, dtype: np.concatenate(xs).astype(dtype) if xs else np.zeros(0, dtype))
    return SplitRocks(cat([p.pixels + i * size for i, p in enumerate(parts)], np.int64),
                      cat([p.rock + offsets[i] for i, p in enumerate(parts)], np.int64),
                      cat([p.diameter for p in parts], np.float64), cat([p.range for p in parts], np.float64),
                      cat([p.border for p in parts], bool), size)
