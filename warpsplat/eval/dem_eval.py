"""Elevation-model scores of a run, on the rasters of the map products (one DEM code path): each
method's DEM (3DGS: :func:`warpsplat.products.rasterize_map` of the export's surface, its means per
cell, each weighted by its depth variance as the export weighs them, filled by its density, and of
each surface apart; point cloud: the mean height per cell) against the ground-truth DEM of the natural
surface, and the LAC score of the same rasters on the LAC cells. The report shows the 3DGS DEM error
map and its hazard map."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np

from ..constants import DEM_CELL_SIZE, DEM_SURFACE, DEM_SURFACES, NUM_CLASSES
from ..dem import Dem
from ..products.grid import Grid
from ..products.products import products_from_raster
from ..products.surface import map_extent, means_filled_by_density, rasterize_map, rasterize_points
from .ground_truth import natural_dems
from .surface_metrics import dem_error, lac_grid, lac_score_of_raster


def eval_grid(run, dem: Dem, cell_size: float = DEM_CELL_SIZE) -> Grid:
    """``cell_size`` cells over the part of the ground-truth DEM the 3DGS map covers."""
    mx0, my0, mx1, my1 = map_extent(run.mapper.map.means)
    dx0, dy0, dx1, dy1 = dem.extent
    x0, y0, x1, y1 = max(mx0, dx0), max(my0, dy0), min(mx1, dx1), min(my1, dy1)
    if x1 <= x0 or y1 <= y0:
        raise ValueError(f"the map (xy box {mx0:.2f}..{mx1:.2f}, {my0:.2f}..{my1:.2f}) lies outside the "
                         f"ground-truth DEM {dem.extent}")
    return Grid.covering((x0, y0, x1, y1), cell_size)


def method_rasters(run, grid: Grid, surface: str = DEM_SURFACE) -> dict:
    """``{"3dgs": HeightRaster, "point_cloud": HeightRaster}`` on ``grid``, the 3DGS one read from
    ``surface`` (the export's, ``DEM_SURFACES``)."""
    cloud = run.baseline.cloud
    return {"3dgs": rasterize_map(run.mapper.map, grid, surface=surface, variance=run.mapper.depth_variance()),
            "point_cloud": rasterize_points(cloud.points.cpu().numpy(), cloud.labels.cpu().numpy(), grid, NUM_CLASSES)}


def _dem_scores(raster, grid: Grid, on_lac, lac_cells: Grid, height_dem: Dem, lac_dem: Dem) -> dict:
    _, summary = dem_error(raster.height, grid, height_dem)
    return {"dem": {**summary, "cell_size": grid.cell_size},
            "lac": asdict(lac_score_of_raster(on_lac.height, lac_cells, lac_dem))}


def score_dems(run, height_dem: Dem, lac_dem: Dem) -> dict:
    """Per method ``{"dem": dem_error summary + cell size, "lac": LAC score of its raster}``; for 3DGS
    of the export's surface (``DEM_SURFACE``, named under ``"dem_surface"``), and of every surface under
    ``"dem_surfaces"``."""
    grid = eval_grid(run, height_dem)
    lac_cells = lac_grid(lac_dem)
    cloud = run.baseline.cloud
    xyz, labels = cloud.points.cpu().numpy(), cloud.labels.cpu().numpy()
    out = {"point_cloud": _dem_scores(rasterize_points(xyz, labels, grid, NUM_CLASSES), grid,
                                      rasterize_points(xyz, labels, lac_cells, NUM_CLASSES), lac_cells,
                                      height_dem, lac_dem)}
    variance = run.mapper.depth_variance()

    def rasters(on: Grid) -> dict:  # each surface once: means+density is made of the other two
        means = rasterize_map(run.mapper.map, on, surface="means", variance=variance)
        density = rasterize_map(run.mapper.map, on, surface="density")
        return {"means": means, "density": density, "means+density": means_filled_by_density(means, density)}

    on_grid, on_lac = rasters(grid), rasters(lac_cells)
    surfaces = {s: _dem_scores(on_grid[s], grid, on_lac[s], lac_cells, height_dem, lac_dem) for s in DEM_SURFACES}
    out["3dgs"] = {**surfaces[DEM_SURFACE], "dem_surface": DEM_SURFACE, "dem_surfaces": surfaces}
    return out


def dem_figures(run, ds, out_dir, prefix: str = "", title: str = "") -> dict:
    """``{"dem_error_and_hazards": png}``: the 3DGS DEM minus the ground-truth DEM, beside its hazard map."""
    from ..products.pictures import dem_error_figure
    from .titles import titled

    height_dem, _ = natural_dems(ds)  # its ground truth read a chunk at a time
    grid = eval_grid(run, height_dem)
    raster = method_rasters(run, grid)["3dgs"]
    err, _ = dem_error(raster.height, grid, height_dem)
    path = Path(out_dir) / f"{prefix}dem_error_and_hazards.png"
    what = f"3DGS elevation model ({grid.cell_size * 100:g} cm cells)"
    return {"dem_error_and_hazards": dem_error_figure(path, err, products_from_raster(raster, surface=DEM_SURFACE),
                                                      titled(title, what))}
