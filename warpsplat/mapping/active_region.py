"""The active region of the map (issue 31): which Gaussians an optimiser iteration works on.

An iteration renders a few keyframes; a Gaussian far from all of their cameras cannot change their
renders, so it need not be projected nor stepped. :class:`RegionIndex` is the mapper's spatial index
for that: the map's rows grouped into *chunks*, each a contiguous row range of one insertion batch
(one frame's new Gaussians) that lie in one ground cell (``ACTIVE_CELL_SIZE`` m squares in x, y),
with the (x, y, z) box of its means. The mapper adds a frame's new Gaussians sorted by cell
(:func:`cell_order`), so a frame makes one chunk per cell it seeds. A query (:meth:`RegionIndex.rows`)
tests the chunks' boxes against discs around the cameras, and against each view's frustum (its wedge
on the ground, :func:`view_wedge`, and its far plane at the losses' range, :func:`far_plane`), on the
host (no device sync) and returns their rows. It tests the boxes of blocks of ``ACTIVE_QUERY_BLOCK``
consecutive chunks (a few frames' cells: consecutive frames seed near each other) first, and the chunks
of the blocks it meets after, so its cost grows with the chunks near the views, not with the map (a
block's box holds its chunks', and a box a test keeps keeps every box around it: the same chunks).

The index follows every add, prune and load of the map through its change hook (a prune keeps row
order, so a chunk's range maps to its kept rows by a binary search). Means move (fusion, Adam), so
boxes drift: the rows a query returns are marked dirty, and :meth:`RegionIndex.refresh` recomputes
the boxes of the dirty chunks (the mapper calls it at each prune); between refreshes every box is
widened by ``pad`` m.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
import torch

from ..constants import ACTIVE_BOX_PAD, ACTIVE_CELL_SIZE, ACTIVE_QUERY_BLOCK
from .gaussian_map import GaussianMap, MapChange

_FORMAT = "warpsplat.RegionIndex"


def cell_keys(xy: torch.Tensor, cell_size: float) -> torch.Tensor:
    """One int64 key per point of ``xy [N, 2]`` for its ground cell (equal keys: the same cell).  # -> [N]"""
    c = torch.floor(xy.detach().double() / cell_size).long()
    return (c[:, 0] << 32) + c[:, 1]  # |cell| < 2^31: any world the voxel hash holds


def cell_order(points: torch.Tensor, cell_size: float = ACTIVE_CELL_SIZE) -> torch.Tensor:
    """The permutation [N] int64 that sorts ``points [N, 3]`` by ground cell, stable within a cell."""
    return torch.sort(cell_keys(points[:, :2], cell_size), stable=True).indices


def _runs(keys: np.ndarray) -> np.ndarray:
    """Start offsets of the runs of equal consecutive values of ``keys [n]``, then ``n``.  # -> [R + 1]"""
    if keys.size == 0:
        return np.zeros(1, np.int64)
    change = np.flatnonzero(keys[1:] != keys[:-1]) + 1
    return np.concatenate([[0], change, [keys.size]]).astype(np.int64)


def concat_ranges(starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """``concatenate([arange(s, e) for s, e in zip(starts, ends)])`` without a Python loop.  # -> [sum]"""
    lengths = ends - starts
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, np.int64)
    offsets = np.repeat(starts - np.concatenate([[0], np.cumsum(lengths)[:-1]]), lengths)
    return offsets + np.arange(total, dtype=np.int64)


def view_wedge(c2w: torch.Tensor, K: torch.Tensor, width: int, height: int) -> Optional[np.ndarray]:
    """The ground-plane (x, y) wedge a camera's frustum projects to, as the outward normals [2, 2] of its
    two edges through the camera's (x, y); None where the projection is no wedge (a camera looking
    within 90 degrees of straight up or down: its frustum's shadow on the ground spans 180 degrees or more).

    The frustum is the cone of the rays through the image's corners; its projection on the ground plane
    is the cone of their projections, bounded by the two whose directions lie furthest apart.
    """
    pixels = torch.tensor([[0.0, 0.0, 1.0], [width, 0.0, 1.0], [0.0, height, 1.0], [width, height, 1.0],
                           [width / 2, height / 2, 1.0]], dtype=torch.float64)  # the corners, then the centre
    rays = (c2w[:3, :3].double().cpu() @ torch.linalg.solve(K.double().cpu(), pixels.T)).T[:, :2].numpy()
    xy, forward = rays[:4], rays[4]  # [4, 2] the corner rays' ground directions, the optical axis's
    if np.linalg.norm(forward) < 1e-9 or np.any(np.linalg.norm(xy, axis=1) < 1e-9):
        return None  # the axis or a corner ray points straight down or up
    f = forward / np.linalg.norm(forward)
    angles = np.arctan2(xy @ np.array([-f[1], f[0]]), xy @ f)  # each corner ray's bearing from forward, left > 0
    if np.any(np.abs(angles) >= math.pi / 2 - 1e-6):
        return None  # a corner ray points sideways or back: the wedge would span 180 degrees or more
    right = xy[angles.argmin()] / np.linalg.norm(xy[angles.argmin()])
    left = xy[angles.argmax()] / np.linalg.norm(xy[angles.argmax()])
    # outward normals: the right edge's points to its right, the left edge's to its left
    return np.array([[right[1], -right[0]], [-left[1], left[0]]])


def far_plane(c2w: torch.Tensor, depth: float) -> tuple[np.ndarray, np.ndarray, float]:
    """A camera's far plane at z-depth ``depth``: ``(origin [3], axis [3], depth)``, the camera centre and its
    unit optical axis (OpenCV: the camera's +z) in the world. A point ``p`` lies beyond it when
    ``(p - origin) . axis > depth``. With ``depth`` the losses' ``max_depth``, the view scores no surface
    there: its depth, dense and semantic terms stop at ``max_depth`` and its pixels beyond count as
    empty space, which would only push a Gaussian there towards transparency."""
    m = c2w.double().cpu().numpy()
    axis = m[:3, 2] / np.linalg.norm(m[:3, 2])
    return m[:3, 3].copy(), axis, float(depth)


def _boxes_in_views(lo: np.ndarray, hi: np.ndarray, views: list, reach: float) -> np.ndarray:
    """Which boxes ``lo, hi [n, 3]`` come within ``reach`` m (x, y) of a view's centre and are neither
    wholly outside its wedge's edges nor wholly beyond its far plane, for any of ``views`` ((centre [2],
    wedge or None, far or None) each; :meth:`RegionIndex.chunks_within`).  # -> [n] bool"""
    near = np.zeros(len(lo), bool)
    for c, wedge, far in views:
        d = np.maximum(np.maximum(lo[:, :2] - c, c - hi[:, :2]), 0.0)
        hit = (d * d).sum(1) <= reach * reach
        if wedge is not None:
            for n in np.asarray(wedge, np.float64):  # the box corner furthest inside the edge's half-plane
                inner = np.where(n < 0, hi[:, :2], lo[:, :2])
                hit &= (inner - c) @ n <= 0.0
        if far is not None:  # the box corner nearest along the optical axis
            origin, axis, depth = far
            hit &= (np.where(axis < 0, hi, lo) - origin) @ axis <= depth
        near |= hit
    return near


class RegionIndex:
    """Chunks of ``gmap``'s rows by insertion batch and ground cell, with their boxes.

    Host arrays, ``C`` chunks in row order: ``starts [C]``, ``ends [C]`` int64 (row range),
    ``lo [C, 3]``, ``hi [C, 3]`` float64 (box of the means, m), ``dirty [C]`` bool (selected or
    moved since the last :meth:`refresh`; new chunks are dirty).
    """

    def __init__(self, gmap: GaussianMap, cell_size: float = ACTIVE_CELL_SIZE, pad: float = ACTIVE_BOX_PAD):
        if not (isinstance(cell_size, (int, float)) and 0 < cell_size < math.inf):
            raise ValueError(f"cell_size must be a positive finite number, got {cell_size!r}")
        self.gmap = gmap
        self.cell_size = float(cell_size)
        self.pad = float(pad)
        self._clear()
        self._handle = gmap.add_change_hook(self._follow)
        if len(gmap):
            self._append(0, len(gmap))

    def _clear(self) -> None:
        self._blocks = None
        self.starts = np.zeros(0, np.int64)
        self.ends = np.zeros(0, np.int64)
        self.lo = np.zeros((0, 3))
        self.hi = np.zeros((0, 3))
        self.dirty = np.zeros(0, bool)

    def __len__(self) -> int:
        """Number of chunks."""
        return int(self.starts.shape[0])

    @property
    def rows_indexed(self) -> int:
        return int((self.ends - self.starts).sum())

    def nbytes(self) -> int:
        """Host bytes of the index (8 + 8 + 24 + 24 + 1 a chunk)."""
        return sum(a.nbytes for a in (self.starts, self.ends, self.lo, self.hi, self.dirty))

    # -- following the map ----------------------------------------------------------------------

    def _append(self, start: int, end: int) -> None:
        """Index rows ``[start, end)`` as chunks of consecutive rows in one cell (one host read)."""
        xyz = self.gmap.means.detach()[start:end].double().cpu()
        keys = cell_keys(xyz[:, :2], self.cell_size).numpy()
        bounds = _runs(keys)
        xyz = xyz.numpy()
        lo = np.minimum.reduceat(xyz, bounds[:-1], axis=0) if keys.size else np.zeros((0, 3))
        hi = np.maximum.reduceat(xyz, bounds[:-1], axis=0) if keys.size else np.zeros((0, 3))
        self.starts = np.concatenate([self.starts, start + bounds[:-1]])
        self.ends = np.concatenate([self.ends, start + bounds[1:]])
        self.lo = np.concatenate([self.lo, lo])
        self.hi = np.concatenate([self.hi, hi])
        self.dirty = np.concatenate([self.dirty, np.ones(bounds.size - 1, bool)])
        self._blocks = None

    def _follow(self, change: MapChange) -> None:
        n_new = int(change.new["means"].shape[0])
        if change.reset:
            self._clear()
            self._append(0, n_new)
            return
        if change.keep is not None:  # rows old[keep] (ascending), then any appended rows
            keep = change.keep.detach().cpu().numpy()
            if keep.dtype == bool:
                keep = np.flatnonzero(keep)
            self.starts = np.searchsorted(keep, self.starts).astype(np.int64)
            self.ends = np.searchsorted(keep, self.ends).astype(np.int64)
            alive = self.ends > self.starts
            self.starts, self.ends = self.starts[alive], self.ends[alive]
            self.lo, self.hi, self.dirty = self.lo[alive], self.hi[alive], self.dirty[alive]
            self._blocks = None
        indexed = self.rows_indexed
        if n_new > indexed:
            self._append(indexed, n_new)

    # -- queries --------------------------------------------------------------------------------

    def chunks_within(self, centres: np.ndarray, reach: float, wedges=None, fars=None) -> np.ndarray:
        """Chunks [S] (ascending) whose padded box comes within ``reach`` m (x, y) of any of
        ``centres [V, 2]`` and, where ``wedges`` (one :func:`view_wedge` or None per centre) gives the
        view's, is not wholly outside one of its two edges, and, where ``fars`` (one :func:`far_plane` or
        None per centre) gives it, not wholly beyond the view's far plane (conservative: a box is kept
        unless an edge or the plane separates it from the view)."""
        centres = np.asarray(centres, np.float64).reshape(-1, 2)
        wedges = [None] * len(centres) if wedges is None else list(wedges)
        fars = [None] * len(centres) if fars is None else list(fars)
        for name, given in (("wedges", wedges), ("fars", fars)):
            if len(given) != len(centres):
                raise ValueError(f"{name} must give one entry (or None) per centre: {len(given)} for {len(centres)}")
        views = list(zip(centres, wedges, fars))
        block_lo, block_hi = self._block_boxes()
        blocks = np.flatnonzero(_boxes_in_views(block_lo - self.pad, block_hi + self.pad, views, reach))
        first = blocks * ACTIVE_QUERY_BLOCK
        candidates = concat_ranges(first, np.minimum(first + ACTIVE_QUERY_BLOCK, len(self)))
        keep = _boxes_in_views(self.lo[candidates] - self.pad, self.hi[candidates] + self.pad, views, reach)
        return candidates[keep]

    def _block_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """The boxes [B, 3] of the blocks of ``ACTIVE_QUERY_BLOCK`` consecutive chunks (kept until the
        chunks change)."""
        if self._blocks is None:
            first = np.arange(0, len(self), ACTIVE_QUERY_BLOCK)
            self._blocks = ((np.minimum.reduceat(self.lo, first, axis=0), np.maximum.reduceat(self.hi, first, axis=0))
                            if len(self) else (np.zeros((0, 3)), np.zeros((0, 3))))
        return self._blocks

    def rows(self, centres: np.ndarray, reach: float, mark: bool = True, wedges=None, fars=None) -> np.ndarray:
        """Rows [M] int64 (ascending) of the chunks within ``reach`` of ``centres [V, 2]`` (and their
        ``wedges`` and ``fars``: :meth:`chunks_within`); ``mark``: their chunks become dirty (their means
        may move)."""
        chunks = self.chunks_within(centres, reach, wedges, fars)
        if mark:
            self.dirty[chunks] = True
        return concat_ranges(self.starts[chunks], self.ends[chunks])

    def dirty_rows(self) -> np.ndarray:
        """Rows [M] int64 (ascending) of the dirty chunks."""
        return concat_ranges(self.starts[self.dirty], self.ends[self.dirty])

    def refresh(self) -> None:
        """Recompute the boxes of the dirty chunks from the means now (one host read), and clean them."""
        chunks = np.flatnonzero(self.dirty)
        if chunks.size == 0:
            return
        starts, ends = self.starts[chunks], self.ends[chunks]
        rows = torch.from_numpy(concat_ranges(starts, ends))
        xyz = self.gmap.means.detach().index_select(0, rows.to(self.gmap.device)).double().cpu().numpy()
        offsets = np.concatenate([[0], np.cumsum(ends - starts)[:-1]])
        self.lo[chunks] = np.minimum.reduceat(xyz, offsets, axis=0)
        self.hi[chunks] = np.maximum.reduceat(xyz, offsets, axis=0)
        self.dirty[:] = False
        self._blocks = None

    # -- checkpoints ----------------------------------------------------------------------------

    def state_dict(self) -> dict:
        return {"format": _FORMAT, "cell_size": self.cell_size, "pad": self.pad, "starts": self.starts.copy(),
                "ends": self.ends.copy(), "lo": self.lo.copy(), "hi": self.hi.copy(), "dirty": self.dirty.copy()}

    def load_state_dict(self, state: Optional[dict]) -> None:
        """The saved chunks (the map already loaded: they must cover its rows); None keeps the index
        rebuilt from the loaded map (a checkpoint from before issue 31)."""
        if state is None:
            return
        if not isinstance(state, dict) or state.get("format") != _FORMAT:
            raise ValueError(f"state must be a {_FORMAT} state dict")
        starts, ends = np.asarray(state["starts"], np.int64), np.asarray(state["ends"], np.int64)
        if int((ends - starts).sum()) != len(self.gmap) or (starts.size and (starts[0] != 0 or ends[-1] != len(self.gmap))):
            raise ValueError(f"region index state covers {int((ends - starts).sum())} rows, the map holds {len(self.gmap)}")
        self.cell_size, self.pad = float(state["cell_size"]), float(state["pad"])
        self.starts, self.ends = starts.copy(), ends.copy()
        self.lo = np.asarray(state["lo"], np.float64).copy()
        self.hi = np.asarray(state["hi"], np.float64).copy()
        self.dirty = np.asarray(state["dirty"], bool).copy()
        self._blocks = None
        if self.lo.shape[1:] == (2,):  # saved with (x, y) boxes (before the far plane): boxes from the map
            self.lo, self.hi = np.pad(self.lo, ((0, 0), (0, 1))), np.pad(self.hi, ((0, 0), (0, 1)))
            worked_on = self.dirty.copy()
            self.dirty[:] = True
            self.refresh()
            self.dirty = worked_on
