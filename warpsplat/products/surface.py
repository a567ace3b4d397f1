"""Height rasters: the surface a Gaussian map's density describes, seen from above, and the mean height
of a point set per cell (the point-cloud baseline, and a map's means). :func:`rasterize_map` reads a map
from one of ``DEM_SURFACES`` (by default its means per cell, filled by its density where a cell holds no
mean). They feed the DEM products and the evaluation.

Density surface (:func:`rasterize_gaussians`): at each cell centre ``p = (x, y)`` every Gaussian ``g``
(mean ``mu``, covariance ``S = R diag(s^2) R^T``, opacity ``o``) contributes its footprint opacity
``a_g = min(ALPHA_MAX, o exp(-d^T S_xy^-1 d / 2))`` (``d = p - mu_xy``, the xy marginal, with a blur of
``DEM_BLUR`` cells^2 added to its variance, as 3DGS adds 0.3 px^2) at the height where the vertical line through ``p`` is most likely to
meet it, ``z_g = mu_z + S_z,xy S_xy^-1 d`` (the conditional mean: a tilted flat Gaussian gives its plane,
bounded by ``(1.5 sqrt(m2_max) + 1) sigma_z`` against degenerate Gaussians). The Gaussians are composited from the top down as a renderer looking
straight down would: ``w_g = a_g prod_{h above g} (1 - a_h)``. The cell's height is ``sum w z / sum w``,
its coverage ``sum w`` (``1 - T``) and its class the class of the largest summed weight; cells with
coverage below ``DEM_MIN_COVERAGE`` are unknown (NaN height, class 255). A cell's ``support`` counts
the Gaussians of its class centred in it (the keep-out rule's evidence: :func:`.terrain.keep_out`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from ..constants import (ALPHA_MAX, ALPHA_MIN, DEM_BLUR, DEM_CHUNK_PAIRS, DEM_MIN_COVERAGE, DEM_SURFACE, DEM_SURFACES,
                         DEM_VARIANCE_FLOOR)
from ..mapfile import EMPTY_MAP
from ..reference import quat_to_rotmat
from .grid import Grid

UNKNOWN_CLASS = 255  # class id of a cell with no surface


@dataclass(frozen=True)
class HeightRaster:
    """A surface read from a map on a :class:`Grid`: ``height`` [m] (NaN: unknown), ``coverage`` in
    [0, 1], majority ``classes`` (uint8, ``UNKNOWN_CLASS`` where unknown) and ``support``, the map
    elements (Gaussians / points) of the cell's class whose centre lies in the cell, all ``[ny, nx]``."""

    grid: Grid
    height: np.ndarray  # [ny, nx] float64
    coverage: np.ndarray  # [ny, nx] float64
    classes: np.ndarray  # [ny, nx] uint8
    support: np.ndarray  # [ny, nx] int64


def _check_gaussians(means, quats, log_scales, opacity_logits, labels):
    n = means.shape[0] if isinstance(means, torch.Tensor) and means.dim() == 2 else -1
    for name, x, tail in (("means", means, (3,)), ("quats", quats, (4,)), ("log_scales", log_scales, (3,)),
                          ("opacity_logits", opacity_logits, ()), ("labels", labels, ())):
        if not isinstance(x, torch.Tensor):
            raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
        if tuple(x.shape) != (n, *tail):
            raise ValueError(f"{name} must have shape [N{''.join(', ' + str(t) for t in tail)}], got {tuple(x.shape)}")
    if n == 0:
        raise ValueError(f"{EMPTY_MAP}: it has no surface")


def rasterize_gaussians(means: torch.Tensor, quats: torch.Tensor, log_scales: torch.Tensor,
                        opacity_logits: torch.Tensor, labels: torch.Tensor, grid: Grid,
                        num_classes: int, min_coverage: float = DEM_MIN_COVERAGE) -> HeightRaster:
    """The top-down density surface of Gaussians on ``grid`` (see the module docstring).

    ``means [N, 3]``, ``quats [N, 4]`` (w, x, y, z), ``log_scales [N, 3]``, ``opacity_logits [N]``,
    ``labels [N]`` class ids in ``[0, num_classes)``. Computed in float64 on the tensors' device."""
    _check_gaussians(means, quats, log_scales, opacity_logits, labels)
    if not isinstance(grid, Grid):
        raise TypeError(f"grid must be a Grid, got {type(grid).__name__}")
    dev, f64 = means.device, torch.float64
    mu = means.detach().to(f64)
    R = quat_to_rotmat(quats.detach().to(f64))
    M = R * torch.exp(log_scales.detach().to(f64))[:, None, :]
    S = M @ M.transpose(1, 2)  # [N, 3, 3]
    opacity = torch.sigmoid(opacity_logits.detach().to(f64))
    c = grid.cell_size
    blur = DEM_BLUR * c * c
    sxx, sxy, syy = S[:, 0, 0], S[:, 0, 1], S[:, 1, 1]
    # conditional slope from the unblurred marginal (regularised for vertical Gaussians)
    eps = (1e-3 * c) ** 2
    det = (sxx + eps) * (syy + eps) - sxy**2
    gx = (S[:, 2, 0] * (syy + eps) - S[:, 2, 1] * sxy) / det  # dz/dx
    gy = (S[:, 2, 1] * (sxx + eps) - S[:, 2, 0] * sxy) / det  # dz/dy
    sigma_z = S[:, 2, 2].sqrt()
    # footprint conic from the blurred marginal, extent out to where alpha falls below ALPHA_MIN
    a, b, cc = sxx + blur, sxy, syy + blur
    bdet = a * cc - b * b
    conic = torch.stack([cc / bdet, -b / bdet, a / bdet], 1)  # [N, 3]
    m2_max = 2.0 * torch.log((opacity / ALPHA_MIN).clamp(min=1.0))
    keep = m2_max > 0
    rx, ry = (m2_max * a).sqrt(), (m2_max * cc).sqrt()
    j0 = torch.floor((mu[:, 0] - rx - grid.x0) / c - 0.5).clamp(0, grid.nx - 1).long()
    j1 = torch.floor((mu[:, 0] + rx - grid.x0) / c - 0.5).clamp(-1, grid.nx - 1).long() + 1
    i0 = torch.floor((mu[:, 1] - ry - grid.y0) / c - 0.5).clamp(0, grid.ny - 1).long()
    i1 = torch.floor((mu[:, 1] + ry - grid.y0) / c - 0.5).clamp(-1, grid.ny - 1).long() + 1
    w_cells = (j1 - j0).clamp(min=0)
    total = int(torch.where(keep, w_cells * (i1 - i0).clamp(min=0), 0).sum())
    n_cells = grid.nx * grid.ny
    cover = torch.zeros(n_cells, dtype=f64, device=dev)
    zsum = torch.zeros(n_cells, dtype=f64, device=dev)
    votes = torch.zeros(n_cells * num_classes, dtype=f64, device=dev)
    labels = labels.detach().to(dev).long()
    band = max(1, grid.ny * DEM_CHUNK_PAIRS // max(total, 1))  # rows per pass: bounded memory
    for b0 in range(0, grid.ny, band):
        bi0, bi1 = i0.clamp(min=b0), i1.clamp(max=b0 + band)
        count = torch.where(keep, w_cells * (bi1 - bi0).clamp(min=0), 0)
        n_pairs = int(count.sum())
        if n_pairs == 0:
            continue
        g = torch.repeat_interleave(torch.arange(len(mu), device=dev), count)  # [P]
        local = torch.arange(n_pairs, device=dev) - torch.repeat_interleave(torch.cumsum(count, 0) - count, count)
        width = w_cells[g].clamp(min=1)
        jj, ii = j0[g] + local % width, bi0[g] + local // width
        dx = grid.x0 + (jj.to(f64) + 0.5) * c - mu[g, 0]
        dy = grid.y0 + (ii.to(f64) + 0.5) * c - mu[g, 1]
        power = 0.5 * (conic[g, 0] * dx * dx + 2 * conic[g, 1] * dx * dy + conic[g, 2] * dy * dy)
        alpha = (opacity[g] * torch.exp(-power)).clamp(max=ALPHA_MAX)
        bound = (1.5 * m2_max[g].sqrt() + 1.0) * sigma_z[g]  # beyond any footprint point's conditional mean
        z = mu[g, 2] + torch.maximum(torch.minimum(gx[g] * dx + gy[g] * dy, bound), -bound)
        hit = alpha >= ALPHA_MIN
        g, z, alpha, cell = g[hit], z[hit], alpha[hit], (ii * grid.nx + jj)[hit]
        weight, cell, g, z = _composite_top_down(z, alpha, cell, g)
        cover.index_add_(0, cell, weight)
        zsum.index_add_(0, cell, weight * z)
        votes.index_add_(0, cell * num_classes + labels[g], weight)
    known = cover >= min_coverage
    height = torch.where(known, zsum / cover.clamp(min=1e-300), math.nan)
    classes = torch.where(known, votes.view(n_cells, num_classes).argmax(1), UNKNOWN_CLASS)
    shape = grid.shape
    classes = classes.cpu().numpy().astype(np.uint8).reshape(shape)
    return HeightRaster(grid, height.cpu().numpy().reshape(shape), cover.cpu().numpy().reshape(shape), classes,
                        class_support(mu[:, :2].cpu().numpy(), labels.cpu().numpy(), grid, classes, num_classes))


def _composite_top_down(z, alpha, cell, g):
    """Per pair (cell, Gaussian) its compositing weight ``T alpha`` in each cell's top-down order; returns
    (weight, cell, g, z) in that order.  # [P] each"""
    order = torch.argsort(-z, stable=True)
    order = order[torch.argsort(cell[order], stable=True)]
    g, z, alpha, cell = g[order], z[order], alpha[order], cell[order]
    log_t = torch.log1p(-alpha)
    csum = torch.cumsum(log_t, 0)
    first = torch.ones_like(cell, dtype=torch.bool)
    first[1:] = cell[1:] != cell[:-1]
    start = torch.cummax(torch.where(first, torch.arange(len(cell), device=cell.device), 0), 0).values
    before = csum[start] - log_t[start]  # the log transmittance above the cell's first Gaussian
    return torch.exp(csum - log_t - before) * alpha, cell, g, z


def depth_weights(variance) -> np.ndarray:
    """Each Gaussian's weight in its cell's mean height: the inverse of its depth variance (``variance [N]``
    m^2, the mapper's fusion state) plus ``DEM_VARIANCE_FLOOR``, so that exact seeds weigh alike.  # [N]"""
    v = np.asarray(variance, dtype=np.float64)
    if v.ndim != 1 or not np.all(v >= 0):
        raise ValueError(f"variance must be a [N] array of numbers >= 0 (m^2), got shape {v.shape}")
    return 1.0 / (v + DEM_VARIANCE_FLOOR)


def rasterize_points(xyz: np.ndarray, labels: np.ndarray, grid: Grid, num_classes: int,
                     weights=None) -> HeightRaster:
    """Mean height and majority class of the points ``xyz [N, 3]`` (classes ``labels [N]``) in each cell,
    each point's height weighted by ``weights [N]`` (> 0; None: alike); NaN height / ``UNKNOWN_CLASS``
    where a cell holds none, coverage 1 where it holds one or more."""
    xyz = np.asarray(xyz, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"xyz must have shape [N, 3], got {xyz.shape}")
    labels = np.asarray(labels).astype(np.int64)
    if labels.shape != (len(xyz),):
        raise ValueError(f"labels must have shape [{len(xyz)}], got {labels.shape}")
    w = np.ones(len(xyz)) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (len(xyz),) or not np.all(w > 0):
        raise ValueError(f"weights must be a [{len(xyz)}] array of positive numbers, got shape {w.shape}")
    flat, inside = grid.cell_of(xyz[:, :2])
    flat, z, lab, w = flat[inside], xyz[inside, 2], labels[inside], w[inside]
    n_cells = grid.nx * grid.ny
    wsum = np.bincount(flat, weights=w, minlength=n_cells)
    zsum = np.bincount(flat, weights=w * z, minlength=n_cells)
    votes = np.bincount(flat * num_classes + lab, minlength=n_cells * num_classes).reshape(n_cells, num_classes)
    has = wsum > 0  # weights are positive: a cell holds a point exactly where its weight sum is
    height = np.where(has, zsum / np.where(has, wsum, 1.0), np.nan)
    classes = np.where(has, votes.argmax(1), UNKNOWN_CLASS).astype(np.uint8)
    support = np.where(has, votes.max(1), 0)  # the points of the majority class
    return HeightRaster(grid, height.reshape(grid.shape), has.astype(np.float64).reshape(grid.shape),
                        classes.reshape(grid.shape), support.reshape(grid.shape))


def class_support(xy: np.ndarray, labels: np.ndarray, grid: Grid, classes: np.ndarray, num_classes: int) -> np.ndarray:
    """Per cell, the elements centred in it (``xy [N, 2]``, ``labels [N]``) whose class is the cell's
    ``classes [ny, nx]`` (0 where the cell's class is ``UNKNOWN_CLASS``).  # -> [ny, nx] int64"""
    flat, inside = grid.cell_of(xy)
    counts = np.bincount(flat[inside] * num_classes + labels[inside], minlength=grid.nx * grid.ny * num_classes)
    cls = classes.reshape(-1).astype(np.int64)
    known = cls < num_classes
    support = np.zeros(len(cls), dtype=np.int64)
    support[known] = counts.reshape(-1, num_classes)[known.nonzero()[0], cls[known]]
    return support.reshape(grid.shape)


def rasterize_map(gmap, grid: Grid, min_coverage: float = DEM_MIN_COVERAGE, surface: str = DEM_SURFACE,
                  variance=None) -> HeightRaster:
    """The height raster of a :class:`~warpsplat.mapping.gaussian_map.GaussianMap` read from ``surface``
    (``DEM_SURFACES``): its means per cell (:func:`rasterize_points`, each weighted by
    :func:`depth_weights` of its depth ``variance [N]`` m^2 when given), its density seen from above
    (:func:`rasterize_gaussians`), or the means where a cell holds one and the density elsewhere."""
    if surface not in DEM_SURFACES:
        raise ValueError(f"surface must be one of {', '.join(DEM_SURFACES)}, got {surface!r}")
    if len(gmap) == 0:
        raise ValueError(f"{EMPTY_MAP}: it has no surface")
    means = None
    if surface != "density":
        weights = None if variance is None else depth_weights(variance)
        means = rasterize_points(gmap.means.detach().cpu().numpy(), gmap.labels().cpu().numpy(), grid, gmap.num_classes,
                                 weights)
        if surface == "means":
            return means
    density = rasterize_gaussians(gmap.means, gmap.quats, gmap.log_scales, gmap.opacity_logits, gmap.labels(), grid,
                                  gmap.num_classes, min_coverage)
    return density if means is None else means_filled_by_density(means, density)


def means_filled_by_density(means: HeightRaster, density: HeightRaster) -> HeightRaster:
    """Height, class and support of ``means`` where it knows a cell's height, of ``density`` elsewhere;
    the coverage is the density's everywhere (the composited opacity; one grid)."""
    if means.grid != density.grid:
        raise ValueError("the two rasters must lie on one grid")
    known = np.isfinite(means.height)
    pick = lambda a, b: np.where(known, a, b)  # noqa: E731
    return HeightRaster(means.grid, pick(means.height, density.height), density.coverage,
                        pick(means.classes, density.classes).astype(np.uint8), pick(means.support, density.support))


def map_extent(means: torch.Tensor, pad: float = 0.0) -> tuple[float, float, float, float]:
    """``(xmin, ymin, xmax, ymax)`` of the means' xy, padded by ``pad`` metres.  # means [N, 3]"""
    if len(means) == 0:
        raise ValueError(f"{EMPTY_MAP}: it has no surface")
    lo = means.detach()[:, :2].min(0).values.tolist()
    hi = means.detach()[:, :2].max(0).values.tolist()
    return lo[0] - pad, lo[1] - pad, hi[0] + pad, hi[1] + pad
