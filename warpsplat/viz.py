"""Pictures shared by the simulator, the mapping run and the evaluation: class colours, the class
legend, the depth colour map, the "no map here" overlay, the (RGB, depth, labels) contact sheet and the
(RGB, true labels, a model's labels) segmentation sheet. Matplotlib draws off-screen."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import Colormap  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from .constants import CLASS_COLORS, CLASS_NAMES, MAPPING_MAX_DEPTH, NO_MAP_COLOR, SKY  # noqa: E402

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


def map_classes(*labels: np.ndarray) -> tuple[int, ...]:
    """The class ids a map's legend lists: every class but sky, and sky as well where one of ``labels``
    (arrays of class ids) holds it (a class array from elsewhere, e.g. a PLY's ``label`` column; a map's
    own elements are never sky: :func:`warpsplat.mapping.gaussian_map.surface_class`)."""
    sky = any(bool((np.asarray(lab) == SKY).any()) for lab in labels)
    return tuple(c for c in range(len(CLASS_NAMES)) if c != SKY or sky)


def class_legend(fig, skip=(), extra=()) -> None:
    """One colour patch per class (less the ids in ``skip``), then the ``(name, RGB uint8)`` pairs of
    ``extra``, along the bottom of ``fig`` (outside the axes of a constrained layout; otherwise leave
    about 5% of its height free)."""
    entries = [(n, c) for k, (n, c) in enumerate(zip(CLASS_NAMES, CLASS_COLORS)) if k not in skip] + list(extra)
    handles = [Patch(facecolor=np.asarray(c) / 255.0, edgecolor="0.5", label=n) for n, c in entries]
    loc = "outside lower center" if fig.get_layout_engine() is not None else "lower center"
    fig.legend(handles=handles, loc=loc, ncol=len(handles), frameon=False, fontsize=8)


def depth_colormap(bad="black") -> Colormap:
    """The colour map of depth images; ``bad`` (any matplotlib colour) where there is no depth (NaN)."""
    return plt.get_cmap(DEPTH_COLORMAP).with_extremes(bad=bad)


def paint_no_map(ax, empty: np.ndarray) -> None:
    """Cover the pixels where a rendered map shows nothing (``empty [H, W]`` bool) in ``NO_MAP_COLOR``."""
    overlay = np.zeros(empty.shape + (4,))
    overlay[empty] = tuple(np.asarray(NO_MAP_COLOR) / 255.0) + (1.0,)
    ax.imshow(overlay, interpolation="nearest")


def contact_sheet(path: Path, rows: list, title: str, max_depth: float = MAPPING_MAX_DEPTH) -> Path:
    """Save a grid of rows as a PNG: ``(caption, rgb [H, W, 3], depth [H, W], labels [H, W])`` for
    ground truth (black: sky), or with a fifth element ``empty [H, W]`` bool for a rendered map (those
    pixels in ``NO_MAP_COLOR``, with a "no map here" legend entry). One depth colour bar per row."""
    fig, axes = plt.subplots(len(rows), 3, figsize=(10.5, 2.5 * len(rows) + 0.9), squeeze=False, layout="constrained")
    cmap = depth_colormap("black")
    rendered = False
    for ax_row, (caption, rgb, depth, labels, *rest) in zip(axes, rows):
        empty = rest[0] if rest else None
        shown = np.where(np.isfinite(depth), depth, np.nan)
        ax_row[0].imshow(rgb, interpolation="nearest")
        im = ax_row[1].imshow(shown, cmap=cmap, vmin=0.0, vmax=max_depth, interpolation="nearest")
        ax_row[2].imshow(colour_labels(labels), interpolation="nearest")
        if empty is None:
            names = ("left RGB", "depth (black: sky)", "labels")
        else:
            rendered = True
            names = ("rendered RGB", "rendered depth", "rendered labels")
            for ax in ax_row:
                paint_no_map(ax, empty)
        for ax, what in zip(ax_row, names):
            ax.set_title(f"{caption}: {what}", fontsize=8)
            ax.axis("off")
        fig.colorbar(im, ax=ax_row[1], fraction=0.05, pad=0.02, label="depth [m]")
    fig.suptitle(title, fontsize=10)
    truth = any(len(r) == 4 for r in rows)  # sky appears in ground truth only; a render shows "no map here"
    class_legend(fig, skip=() if truth else (SKY,), extra=[("no map here", NO_MAP_COLOR)] if rendered else ())
    return save_figure(fig, path)


def segmentation_sheet(path: Path, rows: list, title: str) -> Path:
    """Save a grid of rows as a PNG: ``(caption, rgb [H, W, 3], truth [H, W], predicted [H, W], note)`` (class
    ids; ``note``: a line under the model's picture, e.g. its scores), the image beside its true classes and
    a segmentation model's, with the class legend."""
    fig, axes = plt.subplots(len(rows), 3, figsize=(10.5, 2.6 * len(rows) + 0.9), squeeze=False, layout="constrained")
    for ax_row, (caption, rgb, truth, predicted, note) in zip(axes, rows):
        titles = (f"{caption}: left RGB", "true classes", f"the model's classes\n{note}")
        for ax, image, what in zip(ax_row, (rgb, colour_labels(truth), colour_labels(predicted)), titles):
            ax.imshow(image, interpolation="nearest")
            ax.set_title(what, fontsize=8)
            ax.axis("off")
    fig.suptitle(title, fontsize=10)
    class_legend(fig)
    return save_figure(fig, path)
