"""The error breakdown as a picture: precision (and recall) of 3DGS against the point cloud by the range
of the nearest mapped view, bars side by side, each bin's share of the points under it."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..viz import save_figure  # noqa: E402
from .breakdown import UNSEEN  # noqa: E402

METHOD_NAMES = {"3dgs": "3DGS", "point_cloud": "point cloud"}
METHOD_COLOURS = {"3dgs": "#d9541e", "point_cloud": "#6f7f8f"}
RATES = (("precision", "rec_share", "precision at 5 cm [%]", "of the map's elements"),
         ("recall", "gt_share", "recall at 5 cm [%]", "of the ground-truth samples"))


def range_rows(breakdown: dict, key: str = "range") -> dict[str, list[dict]]:
    """``{method: rows}`` of one binning of :func:`~.breakdown.run_breakdown`'s dict, without the
    'unseen' bin (no view: no range); the methods in ``METHOD_NAMES``' order."""
    return {m: [r for r in breakdown[m][key] if r["bin"] != UNSEEN] for m in METHOD_NAMES if m in breakdown}


def range_precision_figure(path, rows: dict[str, list[dict]], title: str = "") -> "Path":
    """Bars of precision (left) and recall (right) per bin for each method; under each bar its bin's
    share of the points. ``rows``: ``{method: [{"bin", "precision", "rec_share", "recall", "gt_share"}]}``
    (rates and shares as fractions, None where a bin is empty)."""
    methods = list(rows)
    bins = [r["bin"] for r in rows[methods[0]]]
    x = np.arange(len(bins))
    width = 0.8 / max(1, len(methods))
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), layout="constrained")
    for ax, (rate, share, label, of) in zip(axes, RATES):
        for k, m in enumerate(methods):
            by_bin = {r["bin"]: r for r in rows[m]}
            values = [100 * (by_bin.get(b, {}).get(rate) or 0.0) for b in bins]
            shares = [by_bin.get(b, {}).get(share) for b in bins]
            pos = x + (k - (len(methods) - 1) / 2) * width
            bars = ax.bar(pos, values, width, label=METHOD_NAMES.get(m, m), color=METHOD_COLOURS.get(m))
            for bar, v, s in zip(bars, values, shares):
                ax.text(bar.get_x() + bar.get_width() / 2, v + 1, f"{v:.0f}", ha="center", va="bottom", fontsize=7)
                if s is not None:
                    ax.text(bar.get_x() + bar.get_width() / 2, 2, f"{100 * s:.0f} %", ha="center", va="bottom",
                            fontsize=6, color="white", rotation=90)
        ax.set_xticks(x, bins)
        ax.set_ylim(0, 110)
        ax.set_xlabel("range of the nearest mapped view")
        ax.set_ylabel(label)
        ax.set_title(f"{rate} (inside the bars: the bin's share {of})", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(loc="lower left", fontsize=8)
    fig.suptitle(title or "3DGS against the point cloud by range", fontsize=10)
    return save_figure(fig, path, dpi=100)
