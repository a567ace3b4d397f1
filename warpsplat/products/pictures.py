"""Colour pictures of the map products: one PNG per layer (north up, one pixel a cell), an overview
figure with colour bars, and the DEM error map (map DEM minus ground-truth DEM) for the report."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from ..viz import class_legend, colour_labels, save_figure  # noqa: E402
from .products import MapProducts  # noqa: E402
from .terrain import HAZARD_KEEP_OUT, HAZARD_ROCK, HAZARD_STEEP, HAZARD_UNKNOWN  # noqa: E402

UNKNOWN_GREY = (40, 40, 40)
# display colour of a cell by its most important flag (unknown < steep < rock < keep-out), traversable green
HAZARD_COLOURS = {0: (70, 170, 80), HAZARD_UNKNOWN: UNKNOWN_GREY, HAZARD_STEEP: (240, 170, 40),
                  HAZARD_ROCK: (210, 50, 40), HAZARD_KEEP_OUT: (150, 60, 200)}
HAZARD_LABELS = {0: "traversable", HAZARD_UNKNOWN: "unknown", HAZARD_STEEP: "steep", HAZARD_ROCK: "rock",
                 HAZARD_KEEP_OUT: "keep-out"}
DEM_ERROR_MAX = 0.10  # m; colour-scale limit of the DEM error map


def hazard_image(hazard: np.ndarray) -> np.ndarray:
    """Hazard flags to colours (the most important flag wins).  # [ny, nx] uint8 -> [ny, nx, 3] uint8"""
    img = np.empty((*hazard.shape, 3), np.uint8)
    img[:] = HAZARD_COLOURS[0]
    for bit in (HAZARD_UNKNOWN, HAZARD_STEEP, HAZARD_ROCK, HAZARD_KEEP_OUT):
        img[(hazard & bit) > 0] = HAZARD_COLOURS[bit]
    return img


def scalar_image(values: np.ndarray, cmap: str, vmin: float, vmax: float) -> np.ndarray:
    """A float layer through a colour map, unknown cells dark grey.  # [ny, nx] -> [ny, nx, 3] uint8"""
    t = np.clip((values - vmin) / max(vmax - vmin, 1e-12), 0, 1)
    img = (plt.get_cmap(cmap)(np.nan_to_num(t))[..., :3] * 255).round().astype(np.uint8)
    img[~np.isfinite(values)] = UNKNOWN_GREY
    return img


def _range(values: np.ndarray, lo=2, hi=98) -> tuple[float, float]:
    v = values[np.isfinite(values)]
    return tuple(np.percentile(v, [lo, hi])) if v.size else (0.0, 1.0)


def layer_images(p: MapProducts) -> dict:
    """RGB pictures ``[ny, nx, 3]`` uint8 of the elevation, classes, slope, roughness and hazards
    (rows along +y: flip for north up)."""
    classes = colour_labels(p.classes).copy()
    classes[p.classes == 255] = UNKNOWN_GREY
    return {"elevation": scalar_image(p.elevation, "terrain", *_range(p.elevation)),
            "classes": classes,
            "slope": scalar_image(p.slope, "magma", 0.0, max(2 * p.config.slope_limit, 1.0)),
            "roughness": scalar_image(p.roughness, "viridis", 0.0, max(_range(p.roughness)[1], 1e-3)),
            "hazard": hazard_image(p.hazard)}


def write_pictures(out_dir, p: MapProducts) -> dict:
    """``<layer>.png`` (north up) for every picture of :func:`layer_images`, and ``overview.png``."""
    out = Path(out_dir)
    written = {}
    for name, img in layer_images(p).items():
        path = out / f"{name}.png"
        plt.imsave(path, img[::-1])
        written[path.name] = path
    written["overview.png"] = overview_figure(out / "overview.png", p)
    return written


def _show(ax, img, grid, title):
    ax.imshow(img, origin="lower", extent=(grid.extent[0], grid.extent[2], grid.extent[1], grid.extent[3]),
              interpolation="nearest")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x east [m]", fontsize=8)
    ax.tick_params(labelsize=7)


def _hazard_legend(ax) -> None:
    ax.legend(handles=[Patch(color=np.asarray(HAZARD_COLOURS[k]) / 255, label=v) for k, v in HAZARD_LABELS.items()],
              fontsize=7, loc="upper right", framealpha=0.8)


def overview_figure(path, p: MapProducts, title: str = "") -> Path:
    """Elevation, classes, slope and hazards side by side with colour bars and legends."""
    g = p.grid
    aspect = g.ny / g.nx
    fig, axes = plt.subplots(1, 4, figsize=(17, 4.2 * min(max(aspect, 0.4), 2.0) + 1.3))
    lo, hi = _range(p.elevation)
    im = axes[0].imshow(p.elevation, origin="lower", cmap=plt.get_cmap("terrain").with_extremes(bad="#282828"),
                        vmin=lo, vmax=hi, extent=(g.extent[0], g.extent[2], g.extent[1], g.extent[3]),
                        interpolation="nearest")
    axes[0].set_title("elevation [m]", fontsize=9)
    axes[0].set_ylabel("y north [m]", fontsize=8)
    fig.colorbar(im, ax=axes[0], fraction=0.04)
    images = layer_images(p)
    _show(axes[1], images["classes"], g, "majority class")
    s = axes[2].imshow(p.slope, origin="lower", cmap=plt.get_cmap("magma").with_extremes(bad="#282828"), vmin=0,
                       vmax=2 * p.config.slope_limit, extent=(g.extent[0], g.extent[2], g.extent[1], g.extent[3]),
                       interpolation="nearest")
    axes[2].set_title(f"slope [deg] (hazard above {p.config.slope_limit:g})", fontsize=9)
    fig.colorbar(s, ax=axes[2], fraction=0.04)
    _show(axes[3], images["hazard"], g, f"hazards (rocks > {p.config.rock_height * 100:g} cm, keep-out "
                                        f"{p.config.keep_out_radius:g} m)")
    _hazard_legend(axes[3])
    for ax in axes:
        ax.tick_params(labelsize=7)
    fig.suptitle(title or f"map products, {g.cell_size * 100:g} cm cells ({g.nx} x {g.ny})", fontsize=10)
    class_legend(fig)
    fig.tight_layout(rect=(0, 0.05, 1, 0.96))
    return save_figure(fig, path)


def dem_error_figure(path, error: np.ndarray, hazard_img: np.ndarray, grid, title: str = "") -> Path:
    """The DEM error map (map minus ground truth [m], ``[ny, nx]``) beside the hazard map."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6))
    ext = (grid.extent[0], grid.extent[2], grid.extent[1], grid.extent[3])
    im = axes[0].imshow(error, origin="lower", cmap=ListedColormap(plt.get_cmap("RdBu_r")(np.linspace(0, 1, 256)))
                        .with_extremes(bad="#282828"), vmin=-DEM_ERROR_MAX, vmax=DEM_ERROR_MAX, extent=ext,
                        interpolation="nearest")
    finite = error[np.isfinite(error)]
    mae = float(np.abs(finite).mean()) if finite.size else float("nan")
    axes[0].set_title(f"map DEM minus ground-truth DEM [m] (mean |error| {mae * 100:.1f} cm)", fontsize=9)
    fig.colorbar(im, ax=axes[0], fraction=0.04)
    _show(axes[1], hazard_img, grid, "hazards")
    _hazard_legend(axes[1])
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)
