"""The map products a rover planner consumes, from a Gaussian map (or a point set) on one grid:
elevation, coverage, majority class, slope, roughness, height above ground, hazard flags and
traversability. :func:`map_products` is the one DEM code path: the export and the evaluation use it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..constants import DEM_CELL_SIZE, DEM_MIN_COVERAGE, DEM_PAD, DEM_SURFACE
from ..mapfile import EMPTY_MAP
from .grid import Grid, check_positive
from .surface import HeightRaster, map_extent, rasterize_map
from .terrain import HazardConfig, hazard_flags, height_above_ground, keep_out, roughness, slope_degrees

# name -> (units, description) of each float layer, in file order
FLOAT_LAYERS = {
    "elevation": ("m", "surface height z (NaN: unknown)"),
    "coverage": ("1", "top-down composited opacity of the map's density in the cell (surface 'means': 1 where "
                      "a Gaussian's mean lies in it)"),
    "slope": ("deg", "slope angle atan|grad z|"),
    "roughness": ("m", "RMS residual of the local plane fit"),
    "obstacle": ("m", "height above the local ground (z minus its morphological opening)"),
}
INT_LAYERS = {
    "classes": ("class id", "majority class (255: unknown)"),
    "hazard": ("bit flags", "1 rock, 2 steep, 4 keep-out, 8 unknown; 0 traversable"),
}


@dataclass(frozen=True)
class MapProducts:
    """Every layer ``[ny, nx]`` on ``grid`` (rows along +y, see :class:`Grid`)."""

    grid: Grid
    elevation: np.ndarray  # float64 m
    coverage: np.ndarray  # float64
    classes: np.ndarray  # uint8
    slope: np.ndarray  # float64 deg
    roughness: np.ndarray  # float64 m
    obstacle: np.ndarray  # float64 m
    hazard: np.ndarray  # uint8 flags
    config: HazardConfig
    surface: str = ""  # what the elevation was read from (DEM_SURFACES; "" a point set's cells)

    @property
    def traversable(self) -> np.ndarray:
        """Cells with no hazard flag.  # [ny, nx] bool"""
        return self.hazard == 0

    def layers(self) -> dict:
        """``{name: array}`` of every layer, float layers first."""
        return {name: getattr(self, name) for name in (*FLOAT_LAYERS, *INT_LAYERS)}


def products_from_raster(raster: HeightRaster, config: Optional[HazardConfig] = None, surface: str = "") -> MapProducts:
    """Slope, roughness, obstacles and hazards of a height raster (read from ``surface``)."""
    config = config or HazardConfig()
    z, c = raster.height, raster.grid.cell_size
    slope = slope_degrees(z, c)
    obstacle = height_above_ground(z, c, config.ground_window)
    keep = keep_out(raster.classes, raster.support, c, config.keep_out_radius, config.keep_out_min_gaussians,
                    config.keep_out_min_area)
    hazard = hazard_flags(slope, obstacle, keep, np.isfinite(z), config)
    return MapProducts(raster.grid, z, raster.coverage, raster.classes, slope, roughness(z, c, config.roughness_window),
                       obstacle, hazard, config, surface)


def map_grid(gmap, cell_size: float = DEM_CELL_SIZE, extent=None, pad: float = DEM_PAD) -> Grid:
    """The grid over ``extent`` (default: the map's means, grown by ``pad``) at ``cell_size``."""
    cell_size = check_positive("cell_size", cell_size)
    if len(gmap) == 0:
        raise ValueError(f"{EMPTY_MAP}: it has no surface")
    return Grid.covering(extent if extent is not None else map_extent(gmap.means, pad), cell_size)


def map_products(gmap, cell_size: float = DEM_CELL_SIZE, extent=None, config: Optional[HazardConfig] = None,
                 min_coverage: float = DEM_MIN_COVERAGE, grid: Optional[Grid] = None,
                 surface: str = DEM_SURFACE, variance=None) -> MapProducts:
    """All products of a :class:`~warpsplat.mapping.gaussian_map.GaussianMap` on ``grid`` (default:
    :func:`map_grid` of ``cell_size`` and ``extent``), the elevation read from ``surface`` (``DEM_SURFACES``),
    its means weighted by their depth ``variance [N]`` (m^2) when given (:func:`.surface.rasterize_map`)."""
    grid = grid if grid is not None else map_grid(gmap, cell_size, extent)
    return products_from_raster(rasterize_map(gmap, grid, min_coverage, surface, variance), config, surface)
