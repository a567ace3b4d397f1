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

from ..constants import (FIGURE_DEPTH_ERROR_MAX, FIGURE_ERROR_FRAMES, FIGURE_TOP_DOWN_MIN_POINT_PX,  # noqa: E402
                         FIGURE_TOP_DOWN_PIXELS, MAPPING_MAX_DEPTH, SKY)
from ..dataset import TraverseDataset  # noqa: E402
from ..viz import class_legend, colour_labels, depth_colormap, save_figure  # noqa: E402
from .evaluate import LoadedRun, cloud_view, map_view, run_frames  # noqa: E402

BACKGROUND = 0.08  # grey level of cells holding no point


def top_down_raster(xyz: np.ndarray, labels: np.ndarray, extent: tuple, cell: float,
                    z_range: tuple[float, float], point_cells: int = 1) -> np.ndarray:
    """The top-most point of each cell, in its class colour shaded by height (low dark, high light);
    each point covers ``point_cells x point_cells`` cells (odd; > 1 makes sparse maps legible).

    ``xyz [N, 3]``, ``labels [N]``, ``extent = (xmin, ymin, xmax, ymax)`` -> ``[ny, nx, 3]`` float in
    [0, 1], row 0 at ``ymin`` (draw with ``origin="lower"``)."""
    xmin, ymin, xmax, ymax = extent
    nx, ny = max(1, int(np.ceil((xmax - xmin) / cell))), max(1, int(np.ceil((ymax - ymin) / cell)))
    image = np.full((ny * nx, 3), BACKGROUND)
    j0 = np.floor((xyz[:, 0] - xmin) / cell).astype(np.int64)
    i0 = np.floor((xyz[:, 1] - ymin) / cell).astype(np.int64)
    r = max(int(point_cells), 1) // 2
    offsets = [(di, dj) for di in range(-r, r + 1) for dj in range(-r, r + 1)]
    i = np.concatenate([i0 + di for di, _ in offsets])
    j = np.concatenate([j0 + dj for _, dj in offsets])
    z_all, lab_all = np.tile(xyz[:, 2], len(offsets)), np.tile(labels, len(offsets))
    inside = (j >= 0) & (j < nx) & (i >= 0) & (i < ny)
    idx, z, lab = (i * nx + j)[inside], z_all[inside], lab_all[inside]
    order = np.lexsort((z, idx))  # by cell, then height: the last of each cell is its top-most point
    idx, z, lab = idx[order], z[order], lab[order]
    last = np.append(idx[1:] != idx[:-1], True) if len(idx) else np.zeros(0, dtype=bool)
    lo, hi = z_range
    shade = 0.45 + 0.55 * np.clip((z[last] - lo) / max(hi - lo, 1e-9), 0, 1)
    image[idx[last]] = colour_labels(lab[last]).astype(np.float64) / 255.0 * shade[:, None]
    return image.reshape(ny, nx, 3)


def top_down_figure(path, gt: tuple, reconstructions: list, camera_xy: np.ndarray,
                    held_out_xy: Optional[np.ndarray] = None, title: str = "", min_cell: float = 0.0) -> Path:
    """Panels from above: ground truth, then each ``(title, xyz [N, 3], labels [N])``, all with the
    camera path ``camera_xy [F, 2]`` (held-out poses ``[H, 2]`` marked). Cells are at least
    ``min_cell`` wide (give 1.5x the ground-truth sample spacing, or its grid shows as stripes); a
    reconstruction's element covers ``FIGURE_TOP_DOWN_MIN_POINT_PX`` cells a side, so sparse maps read."""
    gt_xyz, gt_labels = gt
    xy = np.concatenate([gt_xyz[:, :2], camera_xy])
    pad = 0.5
    extent = (xy[:, 0].min() - pad, xy[:, 1].min() - pad, xy[:, 0].max() + pad, xy[:, 1].max() + pad)
    cell = max(max(extent[2] - extent[0], extent[3] - extent[1]) / FIGURE_TOP_DOWN_PIXELS, min_cell)
    z_range = tuple(np.percentile(gt_xyz[:, 2], [2, 98])) if len(gt_xyz) else (0.0, 1.0)
    panels = [(f"ground truth ({len(gt_xyz):,} samples)", gt_xyz, gt_labels)] + list(reconstructions)
    aspect = (extent[3] - extent[1]) / (extent[2] - extent[0])
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 4.6 * aspect + 1.2), squeeze=False,
                             layout="constrained")
    for k, (ax, (name, xyz, labels)) in enumerate(zip(axes[0], panels)):
        size = 1 if k == 0 else FIGURE_TOP_DOWN_MIN_POINT_PX  # the ground truth is dense already
        ax.imshow(top_down_raster(np.asarray(xyz, np.float64), np.asarray(labels), extent, cell, z_range, size),
                  origin="lower", extent=(extent[0], extent[2], extent[1], extent[3]), interpolation="nearest")
        ax.plot(camera_xy[:, 0], camera_xy[:, 1], "-", color="cyan", lw=1.2, label="camera path")
        ax.plot(camera_xy[0, 0], camera_xy[0, 1], "o", color="lime", ms=4, label="start")
        if held_out_xy is not None and len(held_out_xy):
            ax.plot(held_out_xy[:, 0], held_out_xy[:, 1], "x", color="white", ms=5, label="held-out views")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("x east (m)")
        ax.set_ylabel("y north (m)")
    axes[0][0].legend(loc="upper left", fontsize=7)
    fig.suptitle(title + " (colour: class; brightness: height)", fontsize=10)
    class_legend(fig, skip=(SKY,), extra=[("nothing mapped", (round(BACKGROUND * 255),) * 3)])  # no sky from above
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
                     aspect=40, label="depth (m)")
        if methods:
            fig.colorbar(err_im, ax=axes[:, nd:].ravel().tolist(), location="bottom", fraction=0.06, pad=0.02,
                         aspect=25, label="|depth error| (m)")
    fig.suptitle(f"{title} (grey: no value)", fontsize=10)
    return save_figure(fig, path, dpi=100)


def run_figures(run: LoadedRun, ds: TraverseDataset, out_dir, prefix: str = "", title: str = "") -> dict[str, Path]:
    """Draw a run's figures into ``out_dir`` (names start with ``prefix``) and list the run's own
    pictures: ``{"top_down", "depth_errors", "losses", "partial_novel_views", ...}`` -> paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    frames = run_frames(run, ds)
    gt_xyz, gt_labels = (t.numpy() for t in ds.gt_points())
    cams = ds.c2w[:, :2, 3].numpy()
    shown = sorted(frames["held_out"] + frames["mapped"])
    held = frames["held_out"]
    points, labels = run.baseline.cloud.points, run.baseline.cloud.labels
    figs = {"top_down": top_down_figure(
        out_dir / f"{prefix}top_down.png", (gt_xyz, gt_labels),
        [(f"point cloud ({len(points):,} points)", points.cpu().numpy(), labels.cpu().numpy()),
         (f"3DGS means ({len(run.mapper.map):,} Gaussians)", run.mapper.map.means.detach().cpu().numpy(),
          run.mapper.map.labels().cpu().numpy())],
        cams[shown], cams[held] if held else None, f"{title} from above",
        min_cell=1.5 * float(ds.meta.get("gt_points", {}).get("spacing", 0.0)))}
    picks = held if held else frames["mapped"]
    picks = [picks[int(round(k))] for k in np.linspace(0, len(picks) - 1, min(FIGURE_ERROR_FRAMES, len(picks)))]
    rows = []
    for i in picks:
        f = ds[i]
        rows.append((f"{'held-out' if held else 'mapped'} {i}", f.depth.numpy(),
                     {"3DGS": map_view(run.mapper, f)[0], "point cloud": cloud_view(points, labels, f)[0]}))
    figs["depth_errors"] = depth_error_figure(out_dir / f"{prefix}depth_errors.png", rows,
                                              run.mapper.config.max_depth, f"{title} per-pixel depth error")
    from .dem_eval import dem_figures

    figs.update(dem_figures(run, ds, out_dir, prefix, title))  # DEM error map and hazard map
    own = {"losses": run.run_dir / "losses.png"}
    own.update({p.stem: p for p in sorted((run.run_dir / "renders").glob("*.png"))})
    figs.update({k: p for k, p in own.items() if p.is_file()})
    return figs
