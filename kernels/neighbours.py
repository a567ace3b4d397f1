"""k-nearest-neighbour distances within a search radius, over a ``wp.HashGrid``.

``knn_within_radius`` keeps, per query point, the ``k`` smallest distances to the OTHER points the
hash-grid query visits (every point within ``radius`` of the query, and possibly some further ones).
The result is the exact k-NN whenever the k-th distance found is at most ``radius``: any closer point
lies within the radius, so the query visited it. The wrapper (``warpsplat.mapping.neighbours``) retries
the other queries with a doubled radius.
"""

from __future__ import annotations

import warp as wp


@wp.kernel
def knn_within_radius(
    grid: wp.uint64,  # HashGrid built over ``points`` with cell width >= radius
    points: wp.array(dtype=wp.vec3),  # [M] search set; query q is points[q] itself (excluded)
    queries: wp.array(dtype=wp.int32),  # [P] indices of the query points (< N)
    radius: float,
    best: wp.array2d(dtype=float),  # [N, k] out: ascending distances of the k nearest, inf-padded
):
    q = queries[wp.tid()]
    p = points[q]
    k = best.shape[1]
    for j in range(k):
        best[q, j] = wp.inf
    for other in wp.hash_grid_query(grid, p, radius):
        if other != q:
            d = wp.length(points[other] - p)
            if d < best[q, k - 1]:
                # insertion into the sorted list of the k best, dropping the last
                j = k - 1
                while j > 0:
                    if best[q, j - 1] > d:
                        best[q, j] = best[q, j - 1]
                        j -= 1
                    else:
                        break
                best[q, j] = d


@wp.kernel
def nearest_within_radius(
    grid: wp.uint64,  # HashGrid built over ``points`` with cell width >= radius
    points: wp.array(dtype=wp.vec3),  # [M] search set
    queries: wp.array(dtype=wp.vec3),  # [Q] query positions (a separate set)
    pending: wp.array(dtype=wp.int32),  # [P] indices into ``queries`` still to search
    radius: float,
    best_dist: wp.array(dtype=float),  # [Q] in/out: nearest distance found so far (inf: none)
    best_index: wp.array(dtype=wp.int32),  # [Q] in/out: its index in ``points`` (-1: none)
):
    q = pending[wp.tid()]
    p = queries[q]
    d_best = best_dist[q]
    i_best = best_index[q]
    for other in wp.hash_grid_query(grid, p, radius):
        d = wp.length(points[other] - p)
        # ties go to the lower index, so the answer does not depend on the visiting order
        if d < d_best or (d == d_best and other < i_best):
            d_best = d
            i_best = other
    best_dist[q] = d_best
    best_index[q] = i_best
