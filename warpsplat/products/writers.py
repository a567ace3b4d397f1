"""Files of the map products: float32 / uint8 ``.npy`` per layer with a JSON sidecar (``dem.json``)
holding the georeference, one GeoTIFF per layer (``tifffile``), and colour PNGs.

Georeference: the run's world frame (x east, y north, z up, metres; a local frame, no datum).
``.npy`` rows run along +y (row 0 is the southern edge, as :class:`~.grid.Grid`); GeoTIFF rows run
north to south as GeoTIFF readers expect (row 0 is the northern edge), with ``ModelPixelScaleTag``
``(c, c, 0)``, ``ModelTiepointTag`` pixel ``(0, 0)`` (its corner: PixelIsArea) at ``(xmin, ymax)``, and
GeoKeys of a user-defined projected frame in metres. NaN is the GDAL no-data value of float layers.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..constants import CLASS_NAMES
from .grid import Grid
from .products import FLOAT_LAYERS, INT_LAYERS, MapProducts
from .terrain import HAZARD_NAMES

SIDECAR = "dem.json"
FORMAT = "warpsplat.dem"
MODEL_PIXEL_SCALE, MODEL_TIEPOINT, GEO_KEY_DIRECTORY, GDAL_NODATA = 33550, 33922, 34735, 42113
# GeoKeys: version 1.1.0, 4 keys: model type projected, raster PixelIsArea, user-defined CRS, metres
GEO_KEYS = (1, 1, 0, 4, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, 32767, 3076, 0, 1, 9001)


def _geotiff_tags(grid: Grid, nodata: bool) -> list:
    c = grid.cell_size
    _, _, _, ymax = grid.extent
    tags = [(MODEL_PIXEL_SCALE, "d", 3, (c, c, 0.0), True),
            (MODEL_TIEPOINT, "d", 6, (0.0, 0.0, 0.0, grid.x0, ymax, 0.0), True),
            (GEO_KEY_DIRECTORY, "H", len(GEO_KEYS), GEO_KEYS, True)]
    if nodata:
        tags.append((GDAL_NODATA, "s", 0, "nan", True))
    return tags


def write_geotiff(path, layer: np.ndarray, grid: Grid) -> Path:
    """One layer ``[ny, nx]`` (rows along +y) as a GeoTIFF (rows north to south)."""
    import tifffile

    if layer.shape != grid.shape:
        raise ValueError(f"layer must have the grid's shape {grid.shape}, got {layer.shape}")
    data = np.ascontiguousarray(layer[::-1])
    tifffile.imwrite(path, data, extratags=_geotiff_tags(grid, data.dtype.kind == "f"))
    return Path(path)


def read_geotiff(path) -> tuple[np.ndarray, Grid]:
    """A layer written by :func:`write_geotiff` and its grid (rows along +y again)."""
    import tifffile

    with tifffile.TiffFile(path) as tif:
        page = tif.pages[0]
        data = page.asarray()
        scale = page.tags[MODEL_PIXEL_SCALE].value
        tie = page.tags[MODEL_TIEPOINT].value
    ny, nx = data.shape
    c = float(scale[0])
    return data[::-1].copy(), Grid(float(tie[3]), float(tie[4]) - ny * c, c, nx, ny)


# what each DEM surface is, as the sidecar says it
SURFACE_RULES = {
    "means+density": "each cell's height is the mean height of the Gaussians' means in it, each weighted by "
                     "1 / (its depth variance + DEM_VARIANCE_FLOOR) where the map carries the variance; a cell "
                     "with none takes the map's density seen from above (top-down composited footprints)",
    "means": "each cell's height is the mean height of the Gaussians' means in it, each weighted by 1 / (its "
             "depth variance + DEM_VARIANCE_FLOOR) where the map carries the variance (unknown where none lies)",
    "density": "the map's density seen from above: the top-down composited footprints of every Gaussian",
}


def sidecar(products: MapProducts, source: str = "") -> dict:
    """The JSON sidecar: grid, frame, layers (file, dtype, units), classes, hazard flags, limits."""
    layers = {name: {"npy": f"{name}.npy", "tif": f"{name}.tif", "dtype": "float32", "units": u, "description": d}
              for name, (u, d) in FLOAT_LAYERS.items()}
    layers.update({name: {"npy": f"{name}.npy", "tif": f"{name}.tif", "dtype": "uint8", "units": u, "description": d}
                   for name, (u, d) in INT_LAYERS.items()})
    known = np.isfinite(products.elevation)
    return {"format": FORMAT, "version": 1, "source": source, "surface": products.surface,
            "surface_rule": SURFACE_RULES.get(products.surface, ""), "grid": products.grid.to_dict(),
            "extent": list(products.grid.extent),
            "frame": "the run's world frame: x east, y north, z up, metres (local, no datum)",
            "registration": "cell [i, j] covers x in [x0 + j c, x0 + (j+1) c), y in [y0 + i c, y0 + (i+1) c); "
                            ".npy row 0 is the south edge, GeoTIFF row 0 the north edge",
            "layers": layers, "class_names": list(CLASS_NAMES),
            "hazard_flags": {str(bit): name for bit, name in HAZARD_NAMES.items()},
            "hazard_limits": {k: getattr(products.config, k) for k in products.config.__dataclass_fields__},
            "summary": {"cells": int(known.size), "known_cells": int(known.sum()),
                        "traversable_fraction_of_known": float(products.traversable[known].mean()) if known.any() else None}}


def write_products(out_dir, products: MapProducts, source: str = "", pngs: bool = True) -> dict:
    """Write every layer as ``.npy`` and GeoTIFF, the sidecar and (``pngs``) colour PNGs into ``out_dir``;
    returns ``{name: path}`` of what was written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = {}
    for name, layer in products.layers().items():
        data = layer.astype(np.float32 if name in FLOAT_LAYERS else np.uint8)
        np.save(out / f"{name}.npy", data)
        written[f"{name}.tif"] = write_geotiff(out / f"{name}.tif", data, products.grid)
        written[f"{name}.npy"] = out / f"{name}.npy"
    (out / SIDECAR).write_text(json.dumps(sidecar(products, source), indent=2) + "\n")
    written[SIDECAR] = out / SIDECAR
    if pngs:
        from .pictures import write_pictures

        written.update(write_pictures(out, products))
    return written
