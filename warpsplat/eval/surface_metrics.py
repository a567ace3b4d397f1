"""Surface metrics of a reconstructed point cloud against a ground-truth surface and height grid.

Definitions (``R`` the reconstruction, N points; ``G`` the ground-truth samples, M points, each with a
class; ``d(x, S)`` the Euclidean distance from ``x`` to its nearest neighbour in ``S``; ``t`` the
threshold, 5 cm by default):

- ``accuracy``     = (1/N) sum_{r in R} d(r, G)                 [m]
- ``completeness`` = (1/M) sum_{g in G} d(g, R)                 [m]
- ``precision``    = (1/N) #{r : d(r, G) < t}                   (fraction in [0, 1])
- ``recall``       = (1/M) #{g : d(g, R) < t}                   (fraction in [0, 1])
- ``fscore``       = 2 P R / (P + R), 0 when P = R = 0
- ``height_error`` = mean over r of |z_r - z_gt(x_r, y_r)|, with ``z_gt`` the ground-truth
  :class:`~warpsplat.dem.Dem` interpolated bilinearly; points outside the grid (or over a NaN node) are left
  out of this mean only (``n_height`` counts the points that entered it).

Per ground-truth class: a reconstructed point takes the class of its nearest ground-truth point, so
accuracy, precision and height error of class c are means over the points of R nearest to a class-c
sample; completeness and recall of class c are means over the class-c samples of G. A class with no
points on one side has NaN for the metrics of that side (and a NaN F-score).

The ground truth is read in chunks (:class:`PointChunks`, e.g. memory-mapped from the data set's
PLY), so a traverse's tens of millions of samples never sit in memory at once; the result equals
the unchunked one (sums of the same distances).

Nearest neighbours come from a Warp hash grid on the GPU when one is present
(:func:`warpsplat.mapping.neighbours.nearest_neighbour`, float32, exact up to its rounding) and from
``scipy.spatial.cKDTree`` on all CPU cores otherwise; both are O(N + M) to O((N + M) log) and fine for
tens of millions of points.

The Lunar Autonomy Challenge map score is in :func:`lac_map_score`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from scipy.spatial import cKDTree

from ..constants import (CLASS_NAMES, GT_CHUNK_MARGIN, GT_CHUNK_POINTS, LAC_CELL_SIZE, LAC_HEIGHT_TOLERANCE,
                         SURFACE_DISTANCE_THRESHOLD)
from ..dem import Dem


@dataclass(frozen=True)
class SurfaceScores:
    """Surface metrics of one point set (overall or one class); see the module docstring."""

    accuracy: float  # m
    completeness: float  # m
    precision: float  # fraction
    recall: float  # fraction
    fscore: float  # fraction
    height_error: float  # m
    n_rec: int  # reconstructed points scored
    n_gt: int  # ground-truth points scored
    n_height: int  # reconstructed points with a ground-truth height under them


@dataclass(frozen=True)
class SurfaceReport:
    """Overall and per-class surface metrics at one distance threshold."""

    overall: SurfaceScores
    per_class: dict[str, SurfaceScores] = field(default_factory=dict)
    threshold: float = SURFACE_DISTANCE_THRESHOLD

    def as_dict(self) -> dict:
        return asdict(self)


def _point_array(x, name: str, kinds: str = "a torch.Tensor or numpy.ndarray", rows: str = "N") -> np.ndarray:
    """``x`` (array or tensor) as a numpy point array, its type and shape checked.  # [N, >=3]"""
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    if not isinstance(x, np.ndarray):
        raise TypeError(f"{name} must be {kinds}, got {type(x).__name__}")
    if x.ndim != 2 or x.shape[1] < 3:
        raise ValueError(f"{name} must have shape [{rows}, 3], got {x.shape}")
    return x


def _as_array(x, name: str) -> np.ndarray:
    """A finite float64 point array.  # [N, 3]"""
    x = _point_array(x, name).astype(np.float64, copy=False)
    if not np.isfinite(x).all():
        raise ValueError(f"{name} contains non-finite values")
    return x


NEAREST_BACKENDS = ("auto", "kdtree", "grid")


def nearest_index(points, backend: str = "auto"):
    """A search structure over ``points [P, 3]``, built once: ``query(q [Q, 3]) -> (distances [Q],
    indices [Q])``, the nearest of ``points`` to each query point (inf and index P with no points).
    ``backend``: "kdtree" (scipy, float64, all cores), "grid" (Warp hash grid on the GPU when present,
    else on the CPU; float32) or "auto" (the grid on a GPU, else the k-d tree)."""
    if backend not in NEAREST_BACKENDS:
        raise ValueError(f"backend must be one of {NEAREST_BACKENDS}, got {backend!r}")
    p = _as_array(points, "points")
    if backend == "grid" or (backend == "auto" and torch.cuda.is_available()):
        from ..mapping.neighbours import nearest_neighbour

        device = "cuda" if torch.cuda.is_available() else "cpu"
        p_dev = torch.from_numpy(p).to(device, torch.float32)

        def query_grid(q: np.ndarray):
            if len(p) == 0:
                return np.full(len(q), np.inf), np.full(len(q), len(p), dtype=np.int64)
            dist, idx = nearest_neighbour(torch.from_numpy(q).to(device, torch.float32), p_dev)
            return dist.double().cpu().numpy(), idx.cpu().numpy()

        search = query_grid
    else:
        tree = cKDTree(p, balanced_tree=False, compact_nodes=False)  # fast build for large clouds

        def search(q: np.ndarray):
            dist, idx = tree.query(q, k=1, workers=-1)
            return dist, idx.astype(np.int64)

    def query(q) -> tuple[np.ndarray, np.ndarray]:
        q = _as_array(q, "query")
        if len(q) == 0:
            return np.zeros(0), np.zeros(0, dtype=np.int64)
        return search(q)

    return query


def nearest_distances(query, points, backend: str = "auto") -> tuple[np.ndarray, np.ndarray]:
    """Distance from each query point to its nearest neighbour in ``points``, and that neighbour's index.

    ``query [Q, 3], points [P, 3] -> (distances [Q], indices [Q])``; with no points the distances are
    inf (and the indices P). ``backend`` as in :func:`nearest_index`.
    """
    if backend not in NEAREST_BACKENDS:
        raise ValueError(f"backend must be one of {NEAREST_BACKENDS}, got {backend!r}")
    q = _as_array(query, "query")
    return nearest_index(points, backend)(q)


def _mean(x: np.ndarray) -> float:
    return float(x.mean()) if len(x) else float("nan")


class PointChunks:
    """A ground-truth cloud read in chunks of consecutive samples: columns ``x, y, z [M]`` and class ids
    ``labels [M]`` (or None), numpy arrays or memory maps (:func:`warpsplat.ply.read_ply` with
    ``mmap=True``), so only one chunk at a time is in memory as float64."""

    def __init__(self, x, y, z, labels=None, chunk_points: int = GT_CHUNK_POINTS):
        if isinstance(chunk_points, bool) or not isinstance(chunk_points, int) or chunk_points < 1:
            raise ValueError(f"chunk_points must be an int >= 1, got {chunk_points!r}")
        self.columns = (x, y, z)
        if not len(x) == len(y) == len(z):
            raise ValueError("x, y, z must have one length")
        self.labels = labels
        self.chunk_points = chunk_points

    @classmethod
    def from_array(cls, points, labels=None, chunk_points: int = GT_CHUNK_POINTS) -> "PointChunks":
        """From ``points [M, 3]`` (array or tensor) and ``labels [M]``."""
        points = _point_array(points, "gt", "a torch.Tensor, numpy.ndarray or PointChunks", "M")
        if isinstance(labels, torch.Tensor):
            labels = labels.cpu().numpy()
        return cls(points[:, 0], points[:, 1], points[:, 2], labels, chunk_points)

    def __len__(self) -> int:
        return len(self.columns[0])

    def __iter__(self):
        """``(points [C, 3] float64, labels [C] int64 or None)`` per chunk, in order."""
        for start in range(0, len(self), self.chunk_points):
            end = start + self.chunk_points
            xyz = np.stack([np.asarray(c[start:end], dtype=np.float64) for c in self.columns], axis=1)
            if not np.isfinite(xyz).all():
                raise ValueError("gt contains non-finite values")
            yield xyz, None if self.labels is None else np.asarray(self.labels[start:end]).astype(np.int64)


def _check_classes(cls, n: int) -> None:
    if cls.shape != (n,) or not np.issubdtype(cls.dtype, np.integer):
        raise ValueError(f"gt_classes must be integer class ids of shape ({n},), got {cls.dtype} {cls.shape}")


def _nearest_to_gt(rec: np.ndarray, gt: PointChunks, margin: float = GT_CHUNK_MARGIN, backend: str = "auto"):
    """Each reconstructed point's nearest ground-truth distance and that sample's class (-1: no
    labels), over the chunks of ``gt``: a point is searched in the chunks whose box (plus ``margin``)
    holds it, then, if nothing was found within ``margin``, in every chunk (so the result is exact).
    ``rec [N, 3]`` -> ``[N]``, ``[N]``."""
    best = np.full(len(rec), np.inf)
    best_cls = np.full(len(rec), -1, dtype=np.int64)

    def search(sel: np.ndarray, xyz: np.ndarray, lab) -> None:
        if len(sel) == 0:
            return
        d, i = nearest_distances(rec[sel], xyz, backend)
        better = d < best[sel]
        best[sel[better]] = d[better]
        if lab is not None:
            best_cls[sel[better]] = lab[i[better]]

    for xyz, lab in gt:
        lo, hi = xyz.min(axis=0) - margin, xyz.max(axis=0) + margin
        search(np.nonzero(((rec >= lo) & (rec <= hi)).all(axis=1))[0], xyz, lab)
    far = np.nonzero(~(best <= margin))[0]
    if len(far):
        for xyz, lab in gt:
            search(far, xyz, lab)
    return best, best_cls


def surface_scores(
    rec,
    gt,
    gt_classes=None,
    dem: Dem | None = None,
    threshold: float = SURFACE_DISTANCE_THRESHOLD,
    class_names=CLASS_NAMES,
    backend: str = "auto",
) -> SurfaceReport:
    """Accuracy, completeness, precision/recall/F-score and height error, overall and per GT class.

    ``rec [N, 3]`` reconstructed points (e.g. Gaussian means of the dense map), ``gt [M, 3]`` ground-truth
    surface samples (or a :class:`PointChunks`, read a chunk at a time: the result is the same),
    ``gt_classes [M]`` their class ids (indices into ``class_names``; optional, or in the chunks),
    ``dem`` the ground-truth height grid (optional: height errors are NaN without it). Per-class
    entries are given for the classes present in ``gt_classes``. ``backend``: the nearest-neighbour
    search (:func:`nearest_index`; "kdtree" for float64 distances on any host).
    """
    return surface_scores_and_classes(rec, gt, gt_classes, dem, threshold, class_names, backend)[0]


def surface_scores_and_classes(rec, gt, gt_classes=None, dem: Dem | None = None,
                               threshold: float = SURFACE_DISTANCE_THRESHOLD, class_names=CLASS_NAMES,
                               backend: str = "auto"):
    """:func:`surface_scores` and the class of each reconstructed point's nearest ground-truth sample
    (``[N]`` int64; -1 without classes)."""
    rec = _as_array(rec, "rec")
    if dem is not None and not isinstance(dem, Dem):
        raise TypeError(f"dem must be a Dem or None, got {type(dem).__name__}")
    if not isinstance(gt, PointChunks):
        if gt_classes is not None:
            cls = np.asarray(gt_classes.cpu() if isinstance(gt_classes, torch.Tensor) else gt_classes)
            _check_classes(cls, len(gt))
        gt = PointChunks.from_array(gt, gt_classes)
    elif gt_classes is not None:
        raise ValueError("gt_classes: give the classes inside the PointChunks")
    if len(gt) == 0:
        raise ValueError("gt must hold at least one point")
    if not (math.isfinite(threshold) and threshold > 0):
        raise ValueError(f"threshold must be a finite positive distance, got {threshold}")
    K = len(class_names)
    to_rec = nearest_index(rec, backend)  # built once, queried chunk by chunk
    gt_sum, gt_hits, gt_n = np.zeros(K), np.zeros(K, np.int64), np.zeros(K, np.int64)  # per class, GT -> rec
    for xyz, lab in gt:
        if lab is not None and len(lab) and (lab.min() < 0 or lab.max() >= K):
            raise ValueError(f"gt_classes holds ids outside [0, {K}) (class_names has {K})")
        d, _ = to_rec(xyz)  # [C]
        lab = np.zeros(len(xyz), np.int64) if lab is None else lab
        gt_sum += np.bincount(lab, weights=d, minlength=K)
        gt_hits += np.bincount(lab[d < threshold], minlength=K)
        gt_n += np.bincount(lab, minlength=K)
    d_rec, rec_cls = _nearest_to_gt(rec, gt, backend=backend)  # [N]
    h_err = np.abs(rec[:, 2] - dem.sample(rec[:, :2])) if dem is not None else np.full(len(rec), np.nan)
    overall = (gt_sum.sum(), gt_hits.sum(), gt_n.sum())
    report = SurfaceReport(overall=_scores(d_rec, overall, h_err, threshold), threshold=float(threshold))
    if gt.labels is None:
        return report, rec_cls
    for c in np.nonzero(gt_n)[0]:
        on_rec = rec_cls == c
        report.per_class[class_names[c]] = _scores(d_rec[on_rec], (gt_sum[c], gt_hits[c], gt_n[c]), h_err[on_rec],
                                                   threshold)
    return report, rec_cls


def _scores(d_rec: np.ndarray, gt_side: tuple, h_err: np.ndarray, threshold: float) -> SurfaceScores:
    """Metrics from NN distances rec -> GT [N], the GT side's (sum of GT -> rec distances, count under
    the threshold, count) and height errors [N] (NaN = none)."""
    gt_sum, gt_hits, n_gt = gt_side
    precision = _mean(d_rec < threshold)
    recall = gt_hits / n_gt if n_gt else float("nan")
    if math.isnan(precision) or math.isnan(recall):
        fscore = float("nan")
    else:
        fscore = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    h = h_err[np.isfinite(h_err)]
    return SurfaceScores(
        accuracy=_mean(d_rec),
        completeness=float(gt_sum / n_gt) if n_gt else float("nan"),
        precision=precision,
        recall=float(recall),
        fscore=fscore,
        height_error=_mean(h),
        n_rec=len(d_rec),
        n_gt=int(n_gt),
        n_height=len(h),
    )


@dataclass(frozen=True)
class LacMapScore:
    """The Lunar Autonomy Challenge map score and its cell counts (see :func:`lac_map_score`)."""

    score: float  # n_correct / n_cells
    n_cells: int  # cells of the ground-truth area
    n_observed: int  # of those, cells holding reconstructed points
    n_correct: int  # of those, cells whose height error is under the tolerance


def lac_grid(dem: Dem, cell_size: float = LAC_CELL_SIZE):
    """The LAC cells: side ``cell_size`` anchored at the DEM origin, the whole cells inside its extent."""
    from ..products.grid import Grid, check_positive

    cell_size = check_positive("cell_size", cell_size)
    xmin, ymin, xmax, ymax = dem.extent
    ncx = math.floor((xmax - xmin) / cell_size + 1e-9)
    ncy = math.floor((ymax - ymin) / cell_size + 1e-9)
    if ncx < 1 or ncy < 1:
        raise ValueError(f"cell_size {cell_size} m is larger than the DEM extent {dem.extent}")
    return Grid(xmin, ymin, cell_size, ncx, ncy)


def lac_score_of_raster(height: np.ndarray, grid, dem: Dem, tolerance: float = LAC_HEIGHT_TOLERANCE) -> LacMapScore:
    """The LAC score of a height raster ``[ny, nx]`` on ``grid`` (NaN: no height, a failure) against
    ``dem`` at the cell centres (cells where it is NaN are not counted)."""
    if not isinstance(dem, Dem):
        raise TypeError(f"dem must be a Dem, got {type(dem).__name__}")
    if not (math.isfinite(tolerance) and tolerance > 0):
        raise ValueError(f"tolerance must be a finite positive height, got {tolerance}")
    if height.shape != grid.shape:
        raise ValueError(f"height must have the grid's shape {grid.shape}, got {height.shape}")
    h_gt = dem.sample(grid.centres().reshape(-1, 2))
    h_rec = np.asarray(height, np.float64).reshape(-1)
    area = np.isfinite(h_gt)
    observed = area & np.isfinite(h_rec)
    n_correct = int((np.abs(h_rec[observed] - h_gt[observed]) < tolerance).sum())
    n_cells = int(area.sum())
    return LacMapScore(score=n_correct / n_cells if n_cells else float("nan"), n_cells=n_cells,
                       n_observed=int(observed.sum()), n_correct=n_correct)


def lac_map_score(
    rec, dem: Dem, cell_size: float = LAC_CELL_SIZE, tolerance: float = LAC_HEIGHT_TOLERANCE
) -> LacMapScore:
    """Fraction of map cells whose reconstructed height is within ``tolerance`` of the ground truth.

    Cells: :func:`lac_grid` (side ``cell_size`` anchored at the DEM origin; cell ``(i, j)`` covers
    ``x in [x0 + j c, x0 + (j+1) c)``, ``y in [y0 + i c, y0 + (i+1) c)``, the whole cells inside the
    DEM extent). Its ground-truth height is the DEM interpolated at the cell centre; cells where that
    is NaN are outside the ground-truth area and not counted. Its reconstructed height is the mean z
    of the reconstructed points ``rec [N, 3]`` that fall in it (the point raster of
    :func:`warpsplat.products.rasterize_points`, the DEM code path of the map products). A cell is
    correct when ``|h_rec - h_gt| < tolerance``; a cell without reconstructed points counts as a
    failure. Reconstructed points outside the cells are ignored.
    """
    from ..products.surface import rasterize_points

    rec = _as_array(rec, "rec")
    if not isinstance(dem, Dem):
        raise TypeError(f"dem must be a Dem, got {type(dem).__name__}")
    grid = lac_grid(dem, cell_size)
    raster = rasterize_points(rec[:, :3], np.zeros(len(rec), np.int64), grid, 1)
    return lac_score_of_raster(raster.height, grid, dem, tolerance)


def dem_error(height: np.ndarray, grid, dem: Dem) -> tuple[np.ndarray, dict]:
    """The DEM error map (``height`` minus ``dem`` at the cell centres, NaN where either is unknown) and
    its summary: mean |error|, RMSE, median |error| [m] and the cells scored / with ground truth."""
    if not isinstance(dem, Dem):
        raise TypeError(f"dem must be a Dem, got {type(dem).__name__}")
    h_gt = dem.sample(grid.centres().reshape(-1, 2)).reshape(grid.shape)
    err = np.asarray(height, np.float64) - h_gt
    e = np.abs(err[np.isfinite(err)])
    n_gt = int(np.isfinite(h_gt).sum())
    return err, {"mean_abs_error": float(e.mean()) if e.size else float("nan"),
                 "rmse": float(np.sqrt((e**2).mean())) if e.size else float("nan"),
                 "median_abs_error": float(np.median(e)) if e.size else float("nan"),
                 "n_cells": int(e.size), "n_gt_cells": n_gt,
                 "coverage": e.size / n_gt if n_gt else float("nan")}
