"""The simulator's own pictures: a shaded top-down relief of the world with the trajectories drawn.
The contact sheet of a few frames, class colours and legend are shared ones, in :mod:`warpsplat.viz`."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..constants import REGOLITH  # noqa: E402
from ..viz import colour_labels, save_figure  # noqa: E402

MAP_MAX_PIXELS = 900  # longest side of the top-down map's height grid
SHEET_FRAMES = 4  # frames on a data set's contact sheet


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
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)
