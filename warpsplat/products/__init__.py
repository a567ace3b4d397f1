"""Map products for a rover planner: elevation model, class, slope, roughness, hazards (rasters from a
Gaussian map's density), written as .npy + JSON, GeoTIFF and PNG."""

from ..lazy import lazy_exports

lazy_exports(__name__, {  # submodule: the names it gives, imported on first use
    ".grid": "Grid",
    ".products": "MapProducts map_grid map_products products_from_raster",
    ".surface": "HeightRaster rasterize_gaussians rasterize_map rasterize_points",
    ".terrain": "HazardConfig",
})
