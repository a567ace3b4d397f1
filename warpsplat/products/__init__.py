"""Map products for a rover planner: elevation model, class, slope, roughness, hazards (rasters from a
Gaussian map's density), written as .npy + JSON, GeoTIFF and PNG."""

from .grid import Grid
from .products import MapProducts, map_grid, map_products, products_from_raster
from .surface import HeightRaster, rasterize_gaussians, rasterize_map, rasterize_points
from .terrain import HazardConfig

__all__ = ["Grid", "HazardConfig", "HeightRaster", "MapProducts", "map_grid", "map_products",
           "products_from_raster", "rasterize_gaussians", "rasterize_map", "rasterize_points"]
