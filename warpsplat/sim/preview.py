"""Pictures for people: a contact sheet (RGB, depth, labels of a few frames) and a top-down map."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from ..constants import CLASS_COLORS, CLASS_NAMES, MAPPING_MAX_DEPTH, REGOLITH  # noqa: E402

MAP_MAX_PIXELS = 900  # longest side of the top-down map's height grid
SHEET_FRAMES = 4


def colour_labels(labels: np.ndarray) -> np.ndarray:
    """Class ids to display colours.  # [H, W] -> [H, W, 3] uint8"""
    return np.asarray(CLASS_COLORS, dtype=np.uint8)[np.clip(labels, 0, len(CLASS_COLORS) - 1)]


def _legend(fig) -> None:
    handles = [Patch(color=np.asarray(c) / 255.0, label=n) for n, c in zip(CLASS_NAMES, CLASS_COLORS)]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), frameon=False, fontsize=8)


def contact_sheet(path: Path, rows: list, title: str, max_depth: float = MAPPING_MAX_DEPTH) -> Path:
    """Save a grid of (caption, rgb [H, W, 3], depth [H, W], labels [H, W]) rows as a PNG."""
    fig, axes = plt.subplots(len(rows), 3, figsize=(10.5, 2.7 * len(rows) + 0.6), squeeze=False)
    for ax_row, (caption, rgb, depth, labels) in zip(axes, rows):
        shown = np.where(np.isfinite(depth), depth, np.nan)
        ax_row[0].imshow(rgb)
        cmap = plt.get_cmap("turbo").with_extremes(bad="black")
        im = ax_row[1].imshow(shown, cmap=cmap, vmin=0.0, vmax=max_depth)
        ax_row[2].imshow(colour_labels(labels))
        for ax, what in zip(ax_row, ("left RGB", "depth (m, black: sky)", "labels")):
            ax.set_title(f"{caption}: {what}", fontsize=8)
            ax.axis("off")
        fig.colorbar(im, ax=ax_row[1], fraction=0.035, pad=0.02)
    fig.suptitle(title, fontsize=10)
    _legend(fig)
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def hillshade(height: np.ndarray, label: np.ndarray, normal: np.ndarray, sun: np.ndarray) -> np.ndarray:
    """Shaded relief with non-regolith classes tinted by their colours.  # [ny, nx] ... -> [ny, nx, 3] float"""
    shade = 0.25 + 0.75 * np.clip(normal @ np.asarray(sun, dtype=np.float32), 0.0, 1.0)
    grey = np.repeat(shade[..., None], 3, axis=-1)
    tint = colour_labels(np.maximum(label, 0)).astype(np.float32) / 255.0
    other = (label >= 0) & (label != REGOLITH)
    out = np.where(other[..., None], 0.35 * grey + 0.65 * tint, grey)
    out[~np.isfinite(height)] = 0.0
    return out


def top_down_map(path: Path, relief: np.ndarray, extent: tuple, trajectories: list, title: str,
                 box=None) -> Path:
    """Save the relief (``[ny, nx, 3]``, row 0 south) with trajectories (``(label, xy [N, 2])``) drawn."""
    fig, ax = plt.subplots(figsize=(8, 8 * relief.shape[0] / relief.shape[1] + 0.8))
    ax.imshow(relief, origin="lower", extent=extent, interpolation="bilinear")
    for label, xy in trajectories:
        ax.plot(xy[:, 0], xy[:, 1], "-", color="cyan", lw=1.5, label=label)
        ax.plot(xy[0, 0], xy[0, 1], "o", color="lime", ms=5)
        ax.plot(xy[-1, 0], xy[-1, 1], "s", color="red", ms=5)
    if box is not None:
        x0, y0, x1, y1 = box
        ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], "--", color="white", lw=0.8,
                label="ground-truth area")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
