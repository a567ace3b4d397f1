"""Exact k-nearest-neighbour distances on a ``wp.HashGrid``, for the initial scale of new Gaussians.

The search starts at a radius (given, or about 1.5 point spacings estimated from the bounding box),
keeps the queries whose k-th neighbour lies within it (exact, see ``warpsplat.kernels.neighbours``)
and retries the rest with a doubled radius, until the radius spans the whole bounding box, where every
point is visited. Neighbours are the OTHER points of ``points`` plus, optionally, a ``reference`` set
(new points against the existing map and themselves).

Fewer than ``k`` other points: ``knn_distances`` pads with ``inf``; ``knn_mean_distance`` averages
over the neighbours there are, and returns ``fallback`` for a point with none at all.
"""

from __future__ import annotations

import math

import torch
import warp as wp

from .._warp import device_of, on_torch_stream, to_wp
from ..constants import KNN_NEIGHBOURS
from ..kernels import neighbours as kn
from ..ops.checks import check_finite, check_tensor

_SPACINGS_PER_RADIUS = 1.5  # default starting radius, in estimated point spacings
_MAX_GRID_DIM = 128  # hash-grid cells per axis, at most
_FLOAT32_EPS = 2.0**-23  # float32 relative rounding step


def _check_k(k) -> int:
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise ValueError(f"k must be a positive int, got {k!r}")
    return k


def estimated_spacing(extent: list[float], count: int) -> float:
    """Typical distance between ``count`` points spread over a box of side lengths ``extent`` [3].

    For each dimension d = 1, 2, 3 the points could fill the box's d largest sides: spacing
    ``(product of those sides / count)^(1/d)``. The largest of the three fits the data's own
    dimension (a line, a surface such as terrain, a volume), the others underestimate it.
    """
    sides = sorted((float(e) for e in extent), reverse=True)
    spacing, product = 0.0, 1.0
    for d, side in enumerate(sides, start=1):
        product *= side
        spacing = max(spacing, (product / count) ** (1.0 / d))
    return spacing


def knn_distances(
    points: torch.Tensor,
    k: int = KNN_NEIGHBOURS,
    reference: torch.Tensor | None = None,
    radius: float | None = None,
) -> torch.Tensor:
    """Distances [N, k] float32 (ascending) from each of ``points`` [N, 3] to its k nearest other
    points among ``points`` and ``reference`` [R, 3]; ``inf`` where fewer than k exist.

    ``radius`` (m) is where the search starts (default: 1.5 estimated spacings); any value gives the
    same result, a good one (e.g. twice the voxel size of a voxel-filtered cloud) gives it faster.
    """
    check_tensor("points", points, (None, 3))
    k = _check_k(k)
    dev = points.device
    if reference is not None:
        check_tensor("reference", reference, (None, 3), dev)
    _check_radius(radius)
    check_finite({"points": points, "reference": reference})
    n = points.shape[0]
    parts = [points] if reference is None else [points, reference]
    search = torch.cat([t.detach().to(torch.float32) for t in parts]).contiguous()  # [M, 3]
    best = torch.full((n, k), math.inf, dtype=torch.float32, device=dev)
    if n == 0 or search.shape[0] < 2:
        return best
    wp_search, wp_best = to_wp(search, wp.vec3), to_wp(best)

    def launch(grid, pending, r):
        wp.launch(kn.knn_within_radius, dim=pending.shape[0],
                  inputs=[grid.id, wp_search, to_wp(pending), r, wp_best], device=device_of(search))
        return best[pending.long(), k - 1]

    _growing_radius_search(search, n, radius, launch)
    return best


def nearest_neighbour(queries: torch.Tensor, points: torch.Tensor,
                      radius: float | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Distance [Q] float32 from each of ``queries`` [Q, 3] to its nearest neighbour in ``points``
    [M, 3], and that neighbour's index [Q] int64 (inf and -1 when ``points`` is empty).

    Exact (float32 coordinates) whatever the starting ``radius`` (default: 1.5 estimated spacings of
    ``points``); equidistant neighbours resolve to the lowest index. On CUDA this replaces a k-d tree
    for the evaluation's tens of millions of points.
    """
    check_tensor("queries", queries, (None, 3))
    check_tensor("points", points, (None, 3), queries.device)
    _check_radius(radius)
    check_finite({"queries": queries, "points": points})
    dev = queries.device
    q = queries.detach().to(torch.float32).contiguous()
    search = points.detach().to(torch.float32).contiguous()
    dist = torch.full((q.shape[0],), math.inf, dtype=torch.float32, device=dev)
    index = torch.full((q.shape[0],), -1, dtype=torch.int32, device=dev)
    if q.shape[0] == 0 or search.shape[0] == 0:
        return dist, index.long()
    wp_search, wp_q, wp_dist, wp_index = to_wp(search, wp.vec3), to_wp(q, wp.vec3), to_wp(dist), to_wp(index)

    def launch(grid, pending, r):
        wp.launch(kn.nearest_within_radius, dim=pending.shape[0],
                  inputs=[grid.id, wp_search, wp_q, to_wp(pending), r, wp_dist, wp_index],
                  device=device_of(search))
        return dist[pending.long()]

    # the queries' own box must lie inside the search's for the full radius to visit every point
    _growing_radius_search(search, q.shape[0], radius, launch, extra=q)
    return dist, index.long()


def _check_radius(radius) -> None:
    if radius is not None:
        if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not 0.0 < radius < math.inf:
            raise ValueError(f"radius must be a positive finite number, got {radius!r}")


def _growing_radius_search(search: torch.Tensor, n_queries: int, radius, launch, extra=None) -> None:
    """Run ``launch(grid, pending [P] int32, r) -> found distance [P]`` over a hash grid of ``search``
    [M, 3] with a radius doubling from ``radius`` until every pending query's distance is within it
    (then exact) or the radius spans the box of ``search`` (and of ``extra`` [Q, 3], the queries)."""
    dev = search.device
    box = search if extra is None else torch.cat([search, extra])
    lo, hi = torch.aminmax(box, dim=0)
    extent = (hi - lo).tolist()
    ulp = _FLOAT32_EPS * max(abs(v) for v in lo.tolist() + hi.tolist())  # float32 rounding of coordinates
    # a radius that spans the bounding box (and its rounding), so the query visits every point
    full_radius = max(1.001 * math.sqrt(sum(e * e for e in extent)) + 4.0 * ulp, 1.0e-6)
    s_lo, s_hi = torch.aminmax(search, dim=0)
    spacing = estimated_spacing((s_hi - s_lo).tolist(), search.shape[0])
    r = min(radius if radius is not None else _SPACINGS_PER_RADIUS * spacing, full_radius)
    r = r if r > 0.0 else full_radius
    dim = int(min(_MAX_GRID_DIM, max(1, math.ceil(search.shape[0] ** (1.0 / 3.0)))))
    pending = torch.arange(n_queries, dtype=torch.int32, device=dev)
    wp_search = to_wp(search, wp.vec3)
    with on_torch_stream(dev):
        grid = wp.HashGrid(dim, dim, dim, device=device_of(search))
        while pending.numel():
            grid.build(wp_search, r)
            found = launch(grid, pending, r)
            if r >= full_radius:
                break
            # exact where the distance found is within the radius, less the float32 rounding of the
            # query box (p +- r) and of the distances
            accept = r - (4.0 * ulp + 1.0e-6 * r)
            pending = pending[found > accept]
            r = min(2.0 * r, full_radius)


def knn_mean_distance(
    points: torch.Tensor,
    k: int = KNN_NEIGHBOURS,
    reference: torch.Tensor | None = None,
    radius: float | None = None,
    fallback: float = math.nan,
) -> torch.Tensor:
    """Mean distance [N] float32 from each of ``points`` [N, 3] to its k nearest other points among
    ``points`` and ``reference`` [R, 3] (see ``knn_distances``). With fewer than k other points the
    mean runs over those there are; a point with none gets ``fallback``."""
    if isinstance(fallback, bool) or not isinstance(fallback, (int, float)):
        raise TypeError(f"fallback must be a number, got {type(fallback).__name__}")
    d = knn_distances(points, k, reference, radius)
    found = torch.isfinite(d)
    count = found.sum(dim=1)
    mean = torch.where(found, d, torch.zeros_like(d)).sum(dim=1) / count.clamp(min=1)
    return torch.where(count > 0, mean, torch.full_like(mean, float(fallback)))
