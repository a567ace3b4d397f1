"""Colour pictures of the map products: one figure per layer (``<layer>.png``: axes in metres, north up,
a colour bar or legend), an overview of every layer, and the DEM error map (map DEM minus ground-truth
DEM) beside the hazards for the report. Unknown cells are hatched in every panel, a pattern no colour
map or class colour uses."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from ..constants import CLASS_COLORS, CLASS_NAMES, NATURAL_CLASSES  # noqa: E402
from ..viz import colour_labels, save_figure  # noqa: E402
from .grid import Grid  # noqa: E402
from .products import MapProducts  # noqa: E402
from .surface import UNKNOWN_CLASS  # noqa: E402
from .terrain import HAZARD_KEEP_OUT, HAZARD_ROCK, HAZARD_STEEP, HAZARD_UNKNOWN  # noqa: E402

# display colour of a cell by its most important flag (steep < rock < keep-out), traversable green;
# unknown cells are hatched (UNKNOWN_*), whatever their other flags
HAZARD_COLOURS = {0: (70, 170, 80), HAZARD_STEEP: (240, 170, 40), HAZARD_ROCK: (210, 50, 40),
                  HAZARD_KEEP_OUT: (150, 60, 200)}
HAZARD_LABELS = {0: "traversable", HAZARD_STEEP: "steep", HAZARD_ROCK: "rock", HAZARD_KEEP_OUT: "keep-out"}
UNKNOWN_FACE, UNKNOWN_HATCH, UNKNOWN_HATCH_COLOUR = "0.96", "///", "0.7"  # the look of an unknown cell
DEM_ERROR_MAX = 0.10  # m; colour-scale limit of the DEM error map
TERRAIN_PERCENTILES = (2, 98)  # the elevation and roughness colour scales span these of the natural cells
# the elevation colour map: matplotlib's "terrain" without its white top (objects above the terrain's
# range saturate to brown, not to the unknown cells' near-white) and its deep blue bottom
ELEVATION_COLORMAP = ListedColormap(plt.get_cmap("terrain")(np.linspace(0.22, 0.8, 256)), "terrain_band")
# the overview's order, three a row: the two panels with legends share the last column (one margin for both)
LAYER_NAMES = ("elevation", "slope", "classes", "roughness", "obstacle", "hazard")


def hazard_image(hazard: np.ndarray) -> np.ndarray:
    """Hazard flags to RGBA colours (the most important flag wins), unknown cells transparent.
    # [ny, nx] uint8 -> [ny, nx, 4] float in [0, 1]"""
    img = np.empty((*hazard.shape, 4))
    img[:] = (*np.asarray(HAZARD_COLOURS[0]) / 255, 1.0)
    for bit in (HAZARD_STEEP, HAZARD_ROCK, HAZARD_KEEP_OUT):
        img[(hazard & bit) > 0, :3] = np.asarray(HAZARD_COLOURS[bit]) / 255
    img[(hazard & HAZARD_UNKNOWN) > 0, 3] = 0.0
    return img


def class_image(classes: np.ndarray) -> np.ndarray:
    """Class ids to RGBA colours, unknown cells transparent.  # [ny, nx] uint8 -> [ny, nx, 4] float"""
    img = np.concatenate([colour_labels(classes) / 255.0, np.ones((*classes.shape, 1))], -1)
    img[classes == UNKNOWN_CLASS, 3] = 0.0
    return img


def _natural(p: MapProducts, values: np.ndarray) -> np.ndarray:
    """The known ``values [ny, nx]`` of the natural (regolith, rock) cells, or of every cell if none is."""
    known = np.isfinite(values)
    natural = known & np.isin(p.classes, NATURAL_CLASSES)
    return values[natural if natural.any() else known]


def terrain_range(p: MapProducts, values: np.ndarray) -> tuple[float, float]:
    """A colour scale: :data:`TERRAIN_PERCENTILES` of ``values`` over the natural cells, so a lander
    or rover beyond them saturates instead of squeezing the terrain's colours."""
    v = _natural(p, values)
    lo, hi = np.percentile(v, TERRAIN_PERCENTILES) if v.size else (0.0, 1.0)
    return float(lo), float(max(hi, lo + 1e-3))


def _unknown_patch(label: str = "unknown") -> Patch:
    return Patch(facecolor=UNKNOWN_FACE, edgecolor=UNKNOWN_HATCH_COLOUR, hatch=UNKNOWN_HATCH, label=label)


def _map_axes(ax, grid: Grid, title: str) -> None:
    """Title, axis labels in metres, and the hatched background that unknown (transparent) cells show."""
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x east [m]", fontsize=8)
    ax.set_ylabel("y north [m]", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.patch.set_facecolor(UNKNOWN_FACE)
    ax.patch.set_edgecolor(UNKNOWN_HATCH_COLOUR)  # the hatch's colour (the axes patch draws no edge)
    ax.patch.set_hatch(UNKNOWN_HATCH)
    ax.set_xlim(grid.extent[0], grid.extent[2])
    ax.set_ylim(grid.extent[1], grid.extent[3])


def _show(ax, image, grid: Grid, **kwargs):
    return ax.imshow(image, origin="lower", extent=(grid.extent[0], grid.extent[2], grid.extent[1], grid.extent[3]),
                     interpolation="nearest", **kwargs)


def scalar_panel(ax, values: np.ndarray, grid: Grid, cmap, vmin: float, vmax: float, title: str, label: str,
                 extend: str = "neither"):
    """A float layer ``[ny, nx]`` (NaN: unknown, hatched) with its colour bar."""
    cmap = (plt.get_cmap(cmap) if isinstance(cmap, str) else cmap).with_extremes(bad=(0, 0, 0, 0))
    _map_axes(ax, grid, title)
    im = _show(ax, np.ma.masked_invalid(values), grid, cmap=cmap, vmin=vmin, vmax=vmax)
    bar = ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.02, extend=extend)
    bar.set_label(label, fontsize=8)
    bar.ax.tick_params(labelsize=7)
    return im


def legend_panel(ax, rgba: np.ndarray, grid: Grid, title: str, entries: list):
    """An RGBA picture ``[ny, nx, 4]`` (alpha 0: unknown, hatched) with a legend of ``(label, RGB uint8)``
    entries and the unknown pattern, right of the map."""
    _map_axes(ax, grid, title)
    im = _show(ax, rgba, grid)
    handles = [Patch(facecolor=np.asarray(c) / 255, edgecolor="0.4", label=n) for n, c in entries] + [_unknown_patch()]
    ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0,
              frameon=False)
    return im


def draw_layer(ax, p: MapProducts, name: str):
    """Draw the layer ``name`` (one of :data:`LAYER_NAMES`) of ``p`` into ``ax``; returns its image."""
    g, cfg = p.grid, p.config
    if name == "elevation":
        return scalar_panel(ax, p.elevation, g, ELEVATION_COLORMAP, *terrain_range(p, p.elevation), "elevation",
                            "height z [m]", extend="both")
    if name == "classes":
        present = sorted(set(np.unique(p.classes).tolist()) - {UNKNOWN_CLASS})  # sky too, if a cell is (a PLY's labels)
        return legend_panel(ax, class_image(p.classes), g, "majority class",
                            [(CLASS_NAMES[k], CLASS_COLORS[k]) for k in present])
    if name == "slope":
        return scalar_panel(ax, p.slope, g, "magma", 0.0, 2 * cfg.slope_limit,
                            f"slope (hazard above {cfg.slope_limit:g} deg)", "slope [deg]", extend="max")
    if name == "roughness":
        return scalar_panel(ax, p.roughness, g, "viridis", 0.0, terrain_range(p, p.roughness)[1],
                            f"roughness ({cfg.roughness_window * 100:g} cm plane fit)", "RMS residual [m]",
                            extend="max")
    if name == "obstacle":
        return scalar_panel(ax, p.obstacle, g, "cividis", 0.0, 2 * cfg.rock_height,
                            f"height above the local ground (rock above {cfg.rock_height * 100:g} cm)",
                            "height above ground [m]", extend="max")
    if name == "hazard":
        return legend_panel(ax, hazard_image(p.hazard), g, f"hazards (keep-out {cfg.keep_out_radius:g} m)",
                            [(HAZARD_LABELS[k], HAZARD_COLOURS[k]) for k in HAZARD_LABELS])
    raise ValueError(f"name must be one of {LAYER_NAMES}, got {name!r}")


def map_figure(grid: Grid, rows: int, cols: int, panel: float = 4.6):
    """``(fig, axes [rows, cols])`` for map panels ``panel`` inches wide, each with room for its key,
    labels and title (a constrained layout, padded so that a colour bar's end ticks stay on the canvas)."""
    aspect = min(max(grid.ny / grid.nx, 0.4), 2.0)
    fig, axes = plt.subplots(rows, cols, figsize=((panel + 1.7) * cols, (panel * aspect + 0.9) * rows + 0.35),
                             squeeze=False, layout="constrained")
    fig.get_layout_engine().set(h_pad=0.1)
    return fig, axes


def layer_figure(p: MapProducts, name: str):
    """One layer as a figure: the map in metres, north up, with its colour bar or legend."""
    fig, axes = map_figure(p.grid, 1, 1, 5.0)
    draw_layer(axes[0, 0], p, name)
    fig.suptitle(f"map products, {p.grid.cell_size * 100:g} cm cells", fontsize=10)
    return fig


def write_pictures(out_dir, p: MapProducts) -> dict:
    """``<layer>.png`` for every layer of :data:`LAYER_NAMES`, and ``overview.png`` of them all."""
    out = Path(out_dir)
    written = {f"{name}.png": save_figure(layer_figure(p, name), out / f"{name}.png") for name in LAYER_NAMES}
    written["overview.png"] = overview_figure(out / "overview.png", p)
    return written


def overview_figure(path, p: MapProducts, title: str = "") -> Path:
    """Every layer of :data:`LAYER_NAMES`, two rows of three, with colour bars and legends."""
    g = p.grid
    fig, axes = map_figure(g, 2, 3)
    for ax, name in zip(axes.ravel(), LAYER_NAMES):
        draw_layer(ax, p, name)
    fig.suptitle(title or f"map products, {g.cell_size * 100:g} cm cells ({g.nx} x {g.ny})", fontsize=10)
    return save_figure(fig, path)


def dem_error_figure(path, error: np.ndarray, p: MapProducts, title: str = "") -> Path:
    """The DEM error map (map minus ground truth [m], ``[ny, nx]`` on ``p.grid``) beside the hazards of ``p``."""
    fig, axes = map_figure(p.grid, 1, 2, 4.8)
    axes = axes[0]
    finite = error[np.isfinite(error)]
    mae = float(np.abs(finite).mean()) if finite.size else float("nan")
    scalar_panel(axes[0], error, p.grid, "RdBu_r", -DEM_ERROR_MAX, DEM_ERROR_MAX,
                 f"map DEM minus ground-truth DEM (mean |error| {mae * 100:.1f} cm)", "height error [m]",
                 extend="both")
    draw_layer(axes[1], p, "hazard")
    fig.suptitle(title, fontsize=10)
    return save_figure(fig, path)
