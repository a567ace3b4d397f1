"""What a mapping run writes for people: loss CSV and plot, novel-view renders, timing and memory JSON."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import torch

from ..camera import Camera, look_at, viewmat_from_c2w
from ..constants import (LOSS_AXIS_TAIL_PERCENT, NOVEL_CHASE_BACK, NOVEL_CHASE_UP, NOVEL_LOOK_AHEAD, NOVEL_LOOK_DOWN,
                         NOVEL_SIDE_OFFSET, SKY)
from ..render import RenderOutput
from .gaussian_map import surface_class

RENDER_ALPHA_MIN = 0.5  # pixels with less rendered alpha show as sky / no depth in the pictures


def write_loss_csv(path: Path, rows: list[dict]) -> Path:
    """One row per optimiser iteration, one column per logged term."""
    columns = []
    for row in rows:
        columns += [k for k in row if k not in columns and k != "views"]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    return path


# optimiser-row columns that are not loss terms, or are parts of one (l1 and ssim make up rgb)
_NOT_TERMS = ("iteration", "frames_added", "gaussians", "views", "seconds", "pruned", "l1", "ssim")


def log_axis_limits(values: np.ndarray, tail: float = LOSS_AXIS_TAIL_PERCENT) -> tuple[float, float, int]:
    """(bottom, top, values below bottom) of a log axis over the positive finite ``values`` (any
    shape): from half the ``tail``-th percentile to twice the largest, so that a few outliers (the
    scale-ratio term's first value, 1e-7 while the rest lie above 1e-4) do not stretch it over decades
    that nothing else reaches."""
    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v) & (v > 0)]
    if not len(v):
        return 0.1, 10.0, 0
    bottom = 0.5 * float(np.percentile(v, tail))
    return bottom, 2.0 * float(v.max()), int((v < bottom).sum())


def plot_losses(path: Path, rows: list[dict], frame_rows: list[dict]) -> Path:
    """Every loss term against iterations (log scale, which cannot draw 0: a term's zeros are gaps, and
    a term that stays 0 is listed in the legend as such), with frame arrivals marked; the legend sits
    beside the axes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 4.5), layout="constrained")
    if rows:
        it = np.array([r["iteration"] for r in rows])
        terms = [k for k in rows[0] if k not in _NOT_TERMS]
        series = {term: np.array([r.get(term, np.nan) for r in rows], dtype=float) for term in terms}
        for term, y in series.items():
            if np.isfinite(y).any() and np.nanmax(y) > 0:
                zeros = bool((y <= 0).any())
                ax.plot(it, np.where(y > 0, y, np.nan), label=f"{term} (gaps: 0)" if zeros else term,
                        lw=1.6 if term == "total" else 0.9, marker="." if zeros else None, ms=2)
            else:
                ax.plot([], [], " ", label=f"{term} (0 throughout)")
        ax.set_yscale("log")
        bottom, top, below = log_axis_limits(np.concatenate(list(series.values())) if series else np.zeros(0))
        ax.set_ylim(bottom, top)
    for fr in frame_rows:
        ax.axvline(fr["iteration"], color="0.85", lw=0.5, zorder=0)
    ax.set_xlabel("optimiser iteration (grey lines: frames inserted)")
    ax.set_ylabel("loss (unweighted terms)" + (f"; {below} value(s) below the axis" if rows and below else ""))
    if rows:
        fig.legend(fontsize=8, loc="outside right upper")
    else:
        ax.text(0.5, 0.5, "no optimiser iteration ran", ha="center", va="center", transform=ax.transAxes)
    ax.set_title("mapping losses over the traverse")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def render_pictures(out: RenderOutput):
    """(rgb uint8 [H, W, 3], depth [H, W] with inf where empty, labels [H, W]) of a render, as numpy."""
    rgb = (out.rgb.detach().clamp(0, 1) * 255).round().to(torch.uint8).cpu().numpy()
    solid = (out.alpha.detach() > RENDER_ALPHA_MIN).cpu().numpy()
    depth = np.where(solid, out.depth_normalized.detach().cpu().numpy(), np.inf)
    labels = np.full(solid.shape, SKY, dtype=np.uint8)
    if out.semantics is not None:
        labels = np.where(solid, surface_class(out.semantics.detach()).cpu().numpy().astype(np.uint8), SKY)
    return rgb, depth, labels


def view_row(caption: str, out: RenderOutput) -> tuple:
    """A contact-sheet row of a render: (caption, rgb, depth, labels, empty [H, W] bool: no map here)."""
    rgb, depth, labels = render_pictures(out)
    return caption, rgb, depth, labels, ~np.isfinite(depth)


NOVEL_VIEWS_TEXT = (f"chase: {NOVEL_CHASE_BACK:g} m behind and {NOVEL_CHASE_UP:g} m above the camera; side: "
                    f"{NOVEL_SIDE_OFFSET:g} m to its left; both look at the ground {NOVEL_LOOK_AHEAD:g} m ahead")


def novel_cameras(c2w: torch.Tensor, K: torch.Tensor, width: int, height: int) -> dict:
    """Views no frame was taken from, around a trajectory pose ``c2w [4, 4]`` (``NOVEL_VIEWS_TEXT``):
    "chase", raised and behind, and "side", shifted to the left, both looking at a point ahead of and
    below the camera."""
    c2w = c2w.to(torch.float64)
    eye, fwd = c2w[:3, 3], c2w[:3, 2]
    flat = torch.stack([fwd[0], fwd[1], torch.zeros((), dtype=fwd.dtype)])
    flat = flat / flat.norm().clamp_min(1e-9)
    left = torch.stack([-flat[1], flat[0], torch.zeros((), dtype=fwd.dtype)])  # x east, y north: +90 degrees
    target = eye + NOVEL_LOOK_AHEAD * flat
    target[2] = eye[2] - NOVEL_LOOK_DOWN
    up = torch.tensor([0, 0, NOVEL_CHASE_UP], dtype=torch.float64)
    views = {"chase": look_at(eye - NOVEL_CHASE_BACK * flat + up, target),
             "side": look_at(eye + NOVEL_SIDE_OFFSET * left, target)}
    return {name: Camera(viewmat_from_c2w(v.float()), K.float(), width, height) for name, v in views.items()}


def write_json(path: Path, data: dict) -> Path:
    def clean(x):
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        return x

    with open(path, "w") as f:
        json.dump(clean(data), f, indent=2)
    return path
