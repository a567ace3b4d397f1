"""The ground truth the run scores share, read from a data set: its surface samples a chunk at a time
(:func:`ground_truth_chunks`) and the DEMs of the natural surface (:func:`natural_dems`: object
footprints masked; the LAC DEM also restricted to the seen area)."""

from __future__ import annotations

import functools

import numpy as np
from scipy.spatial import cKDTree

from ..constants import DEM_MASK_RADIUS, NATURAL_CLASSES
from ..dataset import TraverseDataset
from ..dem import Dem
from .surface_metrics import PointChunks


def _within(points_xy, nodes_xy: np.ndarray, radius: float) -> np.ndarray:
    """[Q] bool: a point of ``points_xy`` (``[P, 2]``, or an iterable of such chunks) lies within
    ``radius`` of each node ``[Q, 2]``."""
    found = np.zeros(len(nodes_xy), dtype=bool)
    for chunk in ([points_xy] if isinstance(points_xy, np.ndarray) else points_xy):
        if len(chunk):
            dist, _ = cKDTree(chunk).query(nodes_xy, k=1, distance_upper_bound=radius, workers=-1)
            found |= np.isfinite(dist)
    return found


def natural_dem_pair(dem: Dem, gt_xyz, gt_labels=None, radius: float = DEM_MASK_RADIUS,
                     natural=NATURAL_CLASSES) -> tuple[Dem, Dem]:
    """The ground-truth DEM (natural surface) with object footprints unknown, and the same restricted
    to the seen area, from one pass over the samples: nodes within ``radius`` (x, y) of a ground-truth
    sample whose class is not ``natural`` (the lander, rover, astronaut) are NaN in both; in the second,
    the nodes farther than ``radius`` from every sample are NaN too (the area the cameras saw, over
    which the LAC score is counted). ``gt_xyz [M, 3]`` with ``gt_labels [M]``, or a
    :class:`~.surface_metrics.PointChunks` read a chunk at a time."""
    chunks = gt_xyz if isinstance(gt_xyz, PointChunks) else PointChunks.from_array(gt_xyz, gt_labels)
    nodes = dem.xy().reshape(-1, 2).numpy()
    objects, seen = np.zeros(len(nodes), dtype=bool), np.zeros(len(nodes), dtype=bool)
    for xyz, lab in chunks:
        objects |= _within(xyz[~np.isin(lab, natural), :2], nodes, radius)
        seen |= _within(xyz[:, :2], nodes, radius)
    heights = dem.heights.cpu().numpy().astype(np.float64).reshape(-1)
    plain, seen_only = np.where(objects, np.nan, heights), np.where(objects | ~seen, np.nan, heights)
    return tuple(Dem(h.reshape(dem.shape), dem.x0, dem.y0, dem.spacing) for h in (plain, seen_only))


def natural_dem(dem: Dem, gt_xyz, gt_labels=None, radius: float = DEM_MASK_RADIUS,
                natural=NATURAL_CLASSES, seen_only: bool = False) -> Dem:
    """One of :func:`natural_dem_pair`'s DEMs: the plain one, or with ``seen_only`` the seen area's."""
    return natural_dem_pair(dem, gt_xyz, gt_labels, radius, natural)[1 if seen_only else 0]


@functools.lru_cache(maxsize=2)
def _natural_dems(root: str, gt_version: int) -> tuple[Dem, Dem]:
    """The height and LAC DEMs of a data set (``gt_version``: its samples' file time, so a new data set
    in the same folder is not served from the cache): every run of one data set shares them."""
    ds = TraverseDataset(root, check_files=False)
    chunks, dem = ground_truth_chunks(ds), ds.gt_dem()
    return natural_dem_pair(dem, chunks)


def natural_dems(ds: TraverseDataset) -> tuple[Dem, Dem]:
    """The data set's height and LAC DEMs (:func:`natural_dem_pair`), made once per data set from its
    ground truth read a chunk at a time, in one pass."""
    return _natural_dems(str(ds.root), (ds.root / ds.meta["gt_points"]["file"]).stat().st_mtime_ns)


def ground_truth_chunks(ds: TraverseDataset) -> PointChunks:
    """The data set's ground-truth samples, memory-mapped and read a chunk at a time."""
    cols = ds.gt_point_columns()
    return PointChunks(cols["x"], cols["y"], cols["z"], cols["label"])
