"""Report figures (PNG): ground truth vs point cloud vs 3DGS from above with the camera path, and
per-pixel depth-error maps of held-out views. The run's own pictures (``losses.png``, the novel
views in ``renders/``) are listed by :func:`run_figures` for the report to link, not redrawn."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..constants import (FIGURE_DEPTH_ERROR_MAX, FIGURE_ERROR_FRAMES, FIGURE_HEIGHT_BINS,  # noqa: E402
                         FIGURE_TOP_DOWN_MIN_POINT_PX, FIGURE_TOP_DOWN_PIXELS, MAPPING_MAX_DEPTH, NATURAL_CLASSES,
                         SKY)
from ..dataset import TraverseDataset  # noqa: E402
from ..viz import class_legend, colour_labels, depth_colormap, map_classes, save_figure  # noqa: E402
from .dem_eval import dem_figures  # noqa: E402
from .evaluate import LoadedRun, cloud_view, map_view, run_frames  # noqa: E402
from .ground_truth import ground_truth_chunks  # noqa: E402
from .surface_metrics import PointChunks  # noqa: E402
from .titles import run_title, titled  # noqa: E402

BACKGROUND = 1.0  # grey level of cells holding no point: white, lighter than any shaded class colour
SHADE_LOW = 0.45  # brightness of the lowest heights (the highest get 1): low terrain stays far from BACKGROUND


class TopDownRaster:
    """The top-most point of each cell, gathered a chunk of points at a time (memory: the image, not
    the points); each point covers ``point_cells x point_cells`` cells (odd; > 1 makes sparse maps
    legible). ``extent = (xmin, ymin, xmax, ymax)``, square cells of side ``cell``; row 0 at ``ymin``."""

    def __init__(self, extent: tuple, cell: float, point_cells: int = 1):
        xmin, ymin, xmax, ymax = extent
        self.origin, self.cell = (xmin, ymin), cell
        self.nx, self.ny = max(1, int(np.ceil((xmax - xmin) / cell))), max(1, int(np.ceil((ymax - ymin) / cell)))
        r = max(int(point_cells), 1) // 2
        self.offsets = [(di, dj) for di in range(-r, r + 1) for dj in range(-r, r + 1)]
        self.top = np.full(self.ny * self.nx, -np.inf)  # [ny * nx] height of each cell's top-most point
        self.label = np.zeros(self.ny * self.nx, dtype=np.int64)  # [ny * nx] its class

    def add(self, xyz: np.ndarray, labels: np.ndarray) -> "TopDownRaster":
        """Add ``xyz [N, 3]`` with ``labels [N]``; on equal heights a later point wins (as in one pass)."""
        xyz = np.asarray(xyz, np.float64)
        j0 = np.floor((xyz[:, 0] - self.origin[0]) / self.cell).astype(np.int64)
        i0 = np.floor((xyz[:, 1] - self.origin[1]) / self.cell).astype(np.int64)
        i = np.concatenate([i0 + di for di, _ in self.offsets])
        j = np.concatenate([j0 + dj for _, dj in self.offsets])
        z_all, lab_all = np.tile(xyz[:, 2], len(self.offsets)), np.tile(np.asarray(labels), len(self.offsets))
        inside = (j >= 0) & (j < self.nx) & (i >= 0) & (i < self.ny)
        idx, z, lab = (i * self.nx + j)[inside], z_all[inside], lab_all[inside]
        order = np.lexsort((z, idx))  # by cell, then height: the last of each cell is its top-most point
        idx, z, lab = idx[order], z[order], lab[order]
        last = np.append(idx[1:] != idx[:-1], True) if len(idx) else np.zeros(0, dtype=bool)
        idx, z, lab = idx[last], z[last], lab[last]
        higher = z >= self.top[idx]
        self.top[idx[higher]], self.label[idx[higher]] = z[higher], lab[higher]
        return self

    def image(self, z_range: tuple[float, float]) -> np.ndarray:
        """``[ny, nx, 3]`` float in [0, 1]: the class colour shaded by height (low dark, high light)
        over ``z_range``; ``BACKGROUND`` grey where no point fell (draw with ``origin="lower"``)."""
        image = np.full((self.ny * self.nx, 3), BACKGROUND)
        hit = np.isfinite(self.top)
        lo, hi = z_range
        shade = SHADE_LOW + (1 - SHADE_LOW) * np.clip((self.top[hit] - lo) / max(hi - lo, 1e-9), 0, 1)
        image[hit] = colour_labels(self.label[hit]).astype(np.float64) / 255.0 * shade[:, None]
        return image.reshape(self.ny, self.nx, 3)


def top_down_raster(xyz: np.ndarray, labels: np.ndarray, extent: tuple, cell: float,
                    z_range: tuple[float, float], point_cells: int = 1) -> np.ndarray:
    """:class:`TopDownRaster` of ``xyz [N, 3]``, ``labels [N]`` in one pass -> ``[ny, nx, 3]``."""
    return TopDownRaster(extent, cell, point_cells).add(xyz, labels).image(z_range)


class HeightHistogram:
    """Heights within ``z_lo..z_hi`` counted in ``bins`` bins, a chunk at a time, for percentiles off
    by at most one bin from np.percentile's (whatever the chunks: the counts are integers)."""

    def __init__(self, z_lo: float, z_hi: float, bins: int = FIGURE_HEIGHT_BINS):
        self.edges = np.linspace(z_lo, z_hi, bins + 1)  # [bins + 1]
        self.counts = np.zeros(bins, dtype=np.int64)  # [bins]

    def add(self, z: np.ndarray) -> "HeightHistogram":
        """Count heights ``z [N]``."""
        if self.edges[-1] > self.edges[0]:
            self.counts += np.histogram(z, self.edges)[0]
        return self

    def percentiles(self, q=(2, 98)) -> tuple[float, ...]:
        """The ``q`` percentiles (linear interpolation between order statistics, as np.percentile's),
        each order statistic placed evenly within its bin; ``(z_lo, ...)`` for a flat or empty range."""
        cum, edges = np.cumsum(self.counts), self.edges
        if edges[-1] <= edges[0] or not cum[-1]:
            return tuple(float(edges[0]) for _ in q)

        def sorted_sample(e: int) -> float:  # the e-th lowest height
            k = min(int(np.searchsorted(cum, e, side="right")), len(self.counts) - 1)
            before = cum[k - 1] if k else 0
            return float(edges[k] + (e - before + 0.5) / max(self.counts[k], 1) * (edges[k + 1] - edges[k]))

        out = []
        for rank in np.asarray(q, np.float64) / 100 * (cum[-1] - 1):
            lo, frac = int(np.floor(rank)), rank - np.floor(rank)
            out.append(sorted_sample(lo) + frac * (sorted_sample(min(lo + 1, int(cum[-1]) - 1)) - sorted_sample(lo)))
        return tuple(out)


def _bounds(chunks: PointChunks) -> np.ndarray:
    """``[2, 3]``: the samples' lowest and highest x, y, z, read a chunk at a time."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for xyz, _ in chunks:
        if len(xyz):
            lo, hi = np.minimum(lo, xyz.min(0)), np.maximum(hi, xyz.max(0))
    return np.stack([lo, hi])


def top_down_figure(path, gt, reconstructions: list, camera_xy: np.ndarray,
                    held_out_xy: Optional[np.ndarray] = None, title: str = "", min_cell: float = 0.0) -> Path:
    """Panels from above: ground truth (``(xyz [M, 3], labels [M])`` or a :class:`PointChunks`, read a
    chunk at a time: two passes, never all in memory), then each ``(title, xyz [N, 3], labels [N])``,
    all with the camera path ``camera_xy [F, 2]`` (held-out poses ``[H, 2]`` marked). Cells are at
    least ``min_cell`` wide (give 1.5x the ground-truth sample spacing, or its grid shows as stripes); a
    reconstruction's element covers ``FIGURE_TOP_DOWN_MIN_POINT_PX`` cells a side, so sparse maps read.
    Brightness spans the 2nd..98th height percentiles of the natural (regolith, rock) samples; empty
    cells are white."""
    chunks = gt if isinstance(gt, PointChunks) else PointChunks.from_array(*gt)
    if chunks.labels is None:
        raise ValueError("gt: the ground truth needs its class labels")
    bounds = _bounds(chunks)
    xy = np.concatenate([bounds[:, :2], camera_xy]) if len(chunks) else camera_xy
    pad = 0.5
    extent = (xy[:, 0].min() - pad, xy[:, 1].min() - pad, xy[:, 0].max() + pad, xy[:, 1].max() + pad)
    cell = max(max(extent[2] - extent[0], extent[3] - extent[1]) / FIGURE_TOP_DOWN_PIXELS, min_cell)
    gt_raster = TopDownRaster(extent, cell)  # the ground truth is dense already: one cell a sample
    heights = HeightHistogram(bounds[0, 2], bounds[1, 2]) if len(chunks) else None
    for xyz, labels in chunks:  # the second pass
        gt_raster.add(xyz, labels)
        heights.add(xyz[np.isin(labels, NATURAL_CLASSES), 2])  # the terrain's range: objects above it saturate
    z_range = heights.percentiles((2, 98)) if len(chunks) else (0.0, 1.0)
    panels = [(f"ground truth ({len(chunks):,} samples)", gt_raster.image(z_range))]
    panels += [(name, top_down_raster(xyz, labels, extent, cell, z_range, FIGURE_TOP_DOWN_MIN_POINT_PX))
               for name, xyz, labels in reconstructions]
    aspect = (extent[3] - extent[1]) / (extent[2] - extent[0])
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 4.6 * aspect + 1.2), squeeze=False,
                             layout="constrained")
    for ax, (name, image) in zip(axes[0], panels):
        ax.imshow(image, origin="lower", extent=(extent[0], extent[2], extent[1], extent[3]), interpolation="nearest")
        ax.plot(camera_xy[:, 0], camera_xy[:, 1], "-", color="magenta", lw=1.2, label="camera path")
        ax.plot(camera_xy[0, 0], camera_xy[0, 1], "o", color="lime", mec="black", ms=5, label="start")
        if held_out_xy is not None and len(held_out_xy):
            ax.plot(held_out_xy[:, 0], held_out_xy[:, 1], "X", color="white", mec="black", ms=6,
                    label="held-out views")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("x east [m]")
        ax.set_ylabel("y north [m]")
    axes[0][0].legend(loc="upper left", fontsize=7)
    fig.suptitle(title + " (colour: class; brightness: height)", fontsize=10)
    sky = SKY in map_classes(*(labels for _, _, labels in reconstructions))  # the ground truth holds no sky
    class_legend(fig, skip=() if sky else (SKY,), extra=[("no sample / nothing mapped", (round(BACKGROUND * 255),) * 3)])
    return save_figure(fig, path)


def depth_error_figure(path, rows: list, max_depth: float = MAPPING_MAX_DEPTH, title: str = "") -> Path:
    """One row per view ``(caption, gt depth [H, W], {method: depth [H, W]})``: the ground truth and
    each method's depth (one colour bar under them), then each method's per-pixel |error| (its own
    colour bar); grey: no value or no ground truth."""
    methods = list(rows[0][2]) if rows else []
    nd = 1 + len(methods)  # depth panels, then error panels
    ncol = nd + len(methods)
    fig, axes = plt.subplots(len(rows), ncol, figsize=(2.9 * ncol, 2.3 * len(rows) + 1.4), squeeze=False,
                             layout="constrained")
    depth_cmap = depth_colormap(bad="0.6")
    err_cmap = plt.get_cmap("magma").with_extremes(bad="0.6")
    for ax_row, (caption, gt, preds) in zip(axes, rows):
        gt = np.where(np.isfinite(gt) & (gt > 0) & (gt <= max_depth), gt, np.nan)
        depth_im = ax_row[0].imshow(gt, cmap=depth_cmap, vmin=0, vmax=max_depth, interpolation="nearest")
        ax_row[0].set_title(f"{caption}: ground truth", fontsize=8)
        for k, name in enumerate(methods):
            d = np.where(np.isfinite(preds[name]) & (preds[name] > 0), preds[name], np.nan)
            ax_row[1 + k].imshow(d, cmap=depth_cmap, vmin=0, vmax=max_depth, interpolation="nearest")
            err = np.abs(d - gt)
            err_im = ax_row[nd + k].imshow(err, cmap=err_cmap, vmin=0, vmax=FIGURE_DEPTH_ERROR_MAX,
                                           interpolation="nearest")
            mae = np.nanmean(err) if np.isfinite(err).any() else float("nan")
            ax_row[1 + k].set_title(f"{name} depth", fontsize=8)
            ax_row[nd + k].set_title(f"{name} |error| (mean {mae:.2f} m)", fontsize=8)
        for ax in ax_row:
            ax.axis("off")
    if rows:
        fig.colorbar(depth_im, ax=axes[:, :nd].ravel().tolist(), location="bottom", fraction=0.06, pad=0.02,
                     aspect=40, label="depth [m]")
        if methods:
            fig.colorbar(err_im, ax=axes[:, nd:].ravel().tolist(), location="bottom", fraction=0.06, pad=0.02,
                         aspect=25, extend="max", label="|depth error| [m]")  # larger errors saturate
    fig.suptitle(f"{title} (grey: no value)", fontsize=10)
    return save_figure(fig, path, dpi=100)


def run_figures(run: LoadedRun, ds: TraverseDataset, out_dir, prefix: str = "", title: str = "") -> dict[str, Path]:
    """Draw a run's figures into ``out_dir`` (names start with ``prefix``) and list the run's own
    pictures: ``{"top_down", "depth_errors", "losses", "partial_novel_views", ...}`` -> paths. Titles
    name the run by ``title``, by default its sources in words ("SGBM depth, MANet labels")."""
    title = title or run_title(run.settings, run.run_dir.name)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    frames = run_frames(run, ds)
    cams = ds.c2w[:, :2, 3].numpy()
    shown = sorted(frames["held_out"] + frames["mapped"])
    held = frames["held_out"]
    points, labels = run.baseline.cloud.points, run.baseline.cloud.labels
    figs = {"top_down": top_down_figure(
        out_dir / f"{prefix}top_down.png", ground_truth_chunks(ds),
        [(f"point cloud ({len(points):,} points)", points.cpu().numpy(), labels.cpu().numpy()),
         (f"3DGS means ({len(run.mapper.map):,} Gaussians)", run.mapper.map.means.detach().cpu().numpy(),
          run.mapper.map.labels().cpu().numpy())],
        cams[shown], cams[held] if held else None, titled(title, "from above"),
        min_cell=1.5 * float(ds.meta.get("gt_points", {}).get("spacing", 0.0)))}
    picks = held if held else frames["mapped"]
    picks = [picks[int(round(k))] for k in np.linspace(0, len(picks) - 1, min(FIGURE_ERROR_FRAMES, len(picks)))]
    rows = []
    for i in picks:
        f = ds[i]
        rows.append((f"{'held-out' if held else 'mapped'} {i}", f.depth.numpy(),
                     {"3DGS": map_view(run.mapper, f)[0], "point cloud": cloud_view(points, labels, f)[0]}))
    figs["depth_errors"] = depth_error_figure(out_dir / f"{prefix}depth_errors.png", rows,
                                              run.mapper.config.max_depth, titled(title, "per-pixel depth error"))
    figs.update(dem_figures(run, ds, out_dir, prefix, title))  # DEM error map and hazard map
    own = {"losses": run.run_dir / "losses.png"}
    own.update({p.stem: p for p in sorted((run.run_dir / "renders").glob("*.png"))})
    figs.update({k: p for k, p in own.items() if p.is_file()})
    return figs
