"""Pictures shared by the simulator, the mapping run and the evaluation: class colours, the class
legend, the depth colour map and the (RGB, depth, labels) contact sheet. Matplotlib draws off-screen."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import Colormap  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from .constants import CLASS_COLORS, CLASS_NAMES, MAPPING_MAX_DEPTH  # noqa: E402

DEPTH_COLORMAP = "turbo"
FIGURE_DPI = 110


def save_figure(fig, path, dpi: int = FIGURE_DPI) -> Path:
    """Write ``fig`` as a PNG at ``path`` and close it."""
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return Path(path)


def colour_labels(labels: np.ndarray) -> np.ndarray:
    """Class ids to display colours (ids outside the classes clipped to the nearest).  # [...] -> [..., 3] uint8"""
    return np.asarray(CLASS_COLORS, dtype=np.uint8)[np.clip(labels, 0, len(CLASS_COLORS) - 1)]


def class_legend(fig) -> None:
    """One colour patch per class along the bottom of ``fig`` (leave about 5% of its height free)."""
    handles = [Patch(color=np.asarray(c) / 255.0, label=n) for n, c in zip(CLASS_NAMES, CLASS_COLORS)]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), frameon=False, fontsize=8)


def depth_colormap(bad="black") -> Colormap:
    """The colour map of depth images; ``bad`` (any matplotlib colour) where there is no depth (NaN)."""
    return plt.get_cmap(DEPTH_COLORMAP).with_extremes(bad=bad)


def contact_sheet(path: Path, rows: list, title: str, max_depth: float = MAPPING_MAX_DEPTH) -> Path:
    """Save a grid of (caption, rgb [H, W, 3], depth [H, W], labels [H, W]) rows as a PNG."""
    fig, axes = plt.subplots(len(rows), 3, figsize=(10.5, 2.7 * len(rows) + 0.6), squeeze=False)
    cmap = depth_colormap("black")
    for ax_row, (caption, rgb, depth, labels) in zip(axes, rows):
        shown = np.where(np.isfinite(depth), depth, np.nan)
        ax_row[0].imshow(rgb)
        im = ax_row[1].imshow(shown, cmap=cmap, vmin=0.0, vmax=max_depth)
        ax_row[2].imshow(colour_labels(labels))
        for ax, what in zip(ax_row, ("left RGB", "depth (m, black: sky)", "labels")):
            ax.set_title(f"{caption}: {what}", fontsize=8)
            ax.axis("off")
        fig.colorbar(im, ax=ax_row[1], fraction=0.035, pad=0.02)
    fig.suptitle(title, fontsize=10)
    class_legend(fig)
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    return save_figure(fig, path)
