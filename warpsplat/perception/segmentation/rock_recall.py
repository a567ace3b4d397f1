"""Rock recall by size and range (issue 28): the fraction of the ground-truth rocks' pixels
(:mod:`.rocks`) that a model labels rock, pixel-weighted per (diameter bin x range bin), and the
split's rock counts per bin."""

from __future__ import annotations

import numpy as np
import torch

from ...constants import (ROCK, SEG_HAZARD_ROCK_RANGE, SEG_HAZARD_ROCK_SIZE, SEG_ROCK_DEPTH_JUMP,
                          SEG_ROCK_RANGE_EDGES, SEG_ROCK_SIZE_EDGES)
from .rocks import SplitRocks

RULE = ("a rock is an 8-connected component of a test frame's ground-truth rock mask (neighbours whose z-depths "
        f"differ by more than {100 * SEG_ROCK_DEPTH_JUMP:g} % of the nearer are not connected); diameter: of the "
        "circle of its visible metric area sum(z^2 / (fx fy)); range: its median z-depth; a rock seen in k frames "
        "counts k times; 'cut': touching the image border (visible size, a lower bound); recall: of its pixels, "
        "pixel-weighted over the rocks of a bin")


def bin_labels(edges, unit: str, scale: float = 1.0) -> list[str]:
    """``["< a", "a-b", ">= b"]`` of bin ``edges`` (ascending) times ``scale``, with ``unit``."""
    e = [f"{scale * x:g}" for x in edges]
    return [f"< {e[0]} {unit}", *[f"{lo}-{hi} {unit}" for lo, hi in zip(e, e[1:])], f">= {e[-1]} {unit}"]


SIZE_BINS = bin_labels(SEG_ROCK_SIZE_EDGES, "cm", 100)
RANGE_BINS = bin_labels(SEG_ROCK_RANGE_EDGES, "m")


def _bounds(edges, i: int) -> list:
    """[lower, upper] of bin i (None: open)."""
    return [0.0 if i == 0 else float(edges[i - 1]), None if i == len(edges) else float(edges[i])]


class RockRecall:
    """Rock pixels labelled rock, per ground-truth rock, over the batches of predictions of a split."""

    def __init__(self, rocks: SplitRocks):
        self.rocks = rocks
        self.hits = np.zeros(len(rocks))

    def update(self, start: int, pred: torch.Tensor) -> None:
        """Add the predicted class ids ``pred [B, H, W]`` of the split's frames ``start .. start + B - 1``."""
        r = self.rocks
        if pred.ndim != 3 or pred.shape[1] * pred.shape[2] != r.frame_size:
            raise ValueError(f"pred must be [B, H, W] with H * W = {r.frame_size}, got {tuple(pred.shape)}")
        lo = start * r.frame_size
        a, b = np.searchsorted(r.pixels, [lo, lo + pred.numel()])
        idx = torch.from_numpy(r.pixels[a:b] - lo).to(pred.device)
        hit = (pred.reshape(-1)[idx] == ROCK).cpu().numpy()
        self.hits += np.bincount(r.rock[a:b], weights=hit, minlength=len(r))

    def compute(self) -> dict:
        """``{"rock_recall": [cell per (size, range) bin], "rock_hazard": {...}}``: each cell's size and
        range bounds (m), rocks, cut (of them touching the border), pixels and recall (None: no rocks)."""
        r = self.rocks
        size_bin, range_bin = bins(r)
        pixels = r.pixel_counts()
        cells = []
        for i, size in enumerate(SIZE_BINS):
            for j, rng in enumerate(RANGE_BINS):
                cells.append({"size": size, "range": rng, "size_m": _bounds(SEG_ROCK_SIZE_EDGES, i),
                              "range_m": _bounds(SEG_ROCK_RANGE_EDGES, j),
                              **_recall((size_bin == i) & (range_bin == j), r, pixels, self.hits)})
        return {"rock_recall": cells, "rock_hazard": {"size_m": [SEG_HAZARD_ROCK_SIZE, None],
                                                      "range_m": [0.0, SEG_HAZARD_ROCK_RANGE],
                                                      **_recall(hazard(r), r, pixels, self.hits)}}


def hazard(rocks: SplitRocks) -> np.ndarray:
    """Which rocks are hazards: SEG_HAZARD_ROCK_SIZE or more within SEG_HAZARD_ROCK_RANGE.  # [R] bool"""
    return (rocks.diameter >= SEG_HAZARD_ROCK_SIZE) & (rocks.range < SEG_HAZARD_ROCK_RANGE)


def _recall(select: np.ndarray, rocks: SplitRocks, pixels: np.ndarray, hits: np.ndarray) -> dict:
    n = int(pixels[select].sum())
    return {"rocks": int(select.sum()), "cut": int((select & rocks.border).sum()), "pixels": n,
            "recall": float(hits[select].sum() / n) if n else None}


def bins(rocks: SplitRocks) -> tuple[np.ndarray, np.ndarray]:
    """The size bin and range bin of each rock (indices into SIZE_BINS, RANGE_BINS).  # [R], [R]"""
    return (np.digitize(rocks.diameter, SEG_ROCK_SIZE_EDGES), np.digitize(rocks.range, SEG_ROCK_RANGE_EDGES))


def rock_distribution(rocks: SplitRocks) -> dict:
    """The split's rock counts: ``rocks [size bin][range bin]``, ``per_size``, ``per_range``, ``cut``
    (the same, touching the border), ``total``, ``hazard`` ({rocks, cut}), with the bins and the rule."""
    size_bin, range_bin = bins(rocks)
    grid = np.zeros((len(SIZE_BINS), len(RANGE_BINS)), np.int64)
    cut = np.zeros_like(grid)
    np.add.at(grid, (size_bin, range_bin), 1)
    np.add.at(cut, (size_bin, range_bin), rocks.border.astype(np.int64))
    return {"rule": RULE, "size_bins": SIZE_BINS, "range_bins": RANGE_BINS, "size_edges_m": list(SEG_ROCK_SIZE_EDGES),
            "range_edges_m": list(SEG_ROCK_RANGE_EDGES), "rocks": grid.tolist(), "cut": cut.tolist(),
            "per_size": grid.sum(1).tolist(), "per_range": grid.sum(0).tolist(), "total": len(rocks),
            "total_cut": int(rocks.border.sum()),
            "hazard": {"rocks": int(hazard(rocks).sum()), "cut": int((hazard(rocks) & rocks.border).sum())}}
