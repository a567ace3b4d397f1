"""Where a map's surface error sits: accuracy and precision of the reconstructed points, completeness
and recall of the ground-truth samples, binned by the range they were seen from, by the number of
mapped views that saw them, and by class.

A point's *views* are the mapped frames that see it: it projects into the image within the mapping
depth, and is not behind that frame's ground-truth surface (its z at most the ground-truth depth of
its pixel plus ``VISIBILITY_TOLERANCE`` of it). Its *range* is the z-depth of its nearest such view.
The same rule bins the reconstructed points (3DGS means, point-cloud points) and the ground-truth
samples, so a bin's precision (reconstruction side) and recall (ground-truth side) cover the same
stretch of the scene. Points no mapped frame sees fall in the bin "unseen" (reconstruction side:
e.g. Gaussians drifted off the surface they were seeded on).

``error_breakdown(rec_xyz, gt, views)`` returns a JSON-ready dict; :func:`breakdown_table` one
Markdown table of it per binning; :func:`run_breakdown` scores both maps of a run.
"""

from __future__ import annotations

from typing import Iterable, Optional

import numpy as np
import torch

from ..constants import (BREAKDOWN_RANGE_EDGES, BREAKDOWN_VIEW_EDGES, CLASS_NAMES, NEAR_PLANE,
                         SURFACE_DISTANCE_THRESHOLD, VISIBILITY_TOLERANCE)
from .surface_metrics import PointChunks, _nearest_to_gt, nearest_index

UNSEEN = "unseen"
BREAKDOWN_CHUNK = 1 << 20  # points projected into every view at a time


def visibility(points, c2w, K, depths, max_depth: float,
               tolerance: float = VISIBILITY_TOLERANCE) -> tuple[np.ndarray, np.ndarray]:
    """How many of the views see each point and the z-depth of the nearest that does (inf: none).

    ``points [P, 3]``, ``c2w [F, 4, 4]`` (camera-to-world, OpenCV axes), ``K [3, 3]``, ``depths
    [F, H, W]`` ground-truth z-depth per view (inf: sky). A view sees a point that projects inside
    its image with ``NEAR_PLANE < z <= max_depth`` and ``z <= depth * (1 + tolerance)`` at its pixel.
    Computed where ``depths`` is (a tensor on a GPU: there, not copied; an array: the CPU). Returns
    ``views [P] int64`` and ``range [P] float64``."""
    device = depths.device if isinstance(depths, torch.Tensor) else torch.device("cpu")
    as_tensor = lambda x, dtype: torch.as_tensor(x if isinstance(x, torch.Tensor) else np.asarray(x),  # noqa: E731
                                                 dtype=dtype, device=device)
    pts = as_tensor(points, torch.float64).reshape(-1, 3)
    c2w = as_tensor(c2w, torch.float64).reshape(-1, 4, 4)
    depths = as_tensor(depths, torch.float32)
    K = as_tensor(K, torch.float64)
    if depths.ndim != 3 or depths.shape[0] != c2w.shape[0]:
        raise ValueError(f"depths must be [F, H, W] with F = {c2w.shape[0]} views, got {tuple(depths.shape)}")
    H, W = depths.shape[1:]
    w2c = torch.linalg.inv(c2w)
    views = torch.zeros(len(pts), dtype=torch.int64, device=device)
    nearest = torch.full((len(pts),), float("inf"), dtype=torch.float64, device=device)
    for start in range(0, len(pts), BREAKDOWN_CHUNK):
        p = pts[start:start + BREAKDOWN_CHUNK]
        for f in range(c2w.shape[0]):
            cam = p @ w2c[f, :3, :3].T + w2c[f, :3, 3]  # [C, 3]
            z = cam[:, 2]
            zs = z.clamp_min(NEAR_PLANE)
            u = torch.floor(K[0, 0] * cam[:, 0] / zs + K[0, 2]).long()
            v = torch.floor(K[1, 1] * cam[:, 1] / zs + K[1, 2]).long()
            ok = (z > NEAR_PLANE) & (z <= max_depth) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
            idx = torch.nonzero(ok).squeeze(1)
            surface = depths[f][v[idx], u[idx]].double()
            idx = idx[z[idx] <= surface * (1.0 + tolerance)]
            views[start + idx] += 1
            nearest[start + idx] = torch.minimum(nearest[start + idx], z[idx])
    return views.cpu().numpy(), nearest.cpu().numpy()


def _bin_names(edges, unit: str) -> list[str]:
    names = [f"{a:g}-{b:g}{unit}" for a, b in zip(edges[:-1], edges[1:])]
    return names + [f">= {edges[-1]:g}{unit}"]


def _bin_of(values: np.ndarray, edges, seen: np.ndarray) -> np.ndarray:
    """Bin index of each value (``len(edges)`` bins: [e0, e1), ..., [e_last, inf)); -1 where unseen."""
    b = np.clip(np.searchsorted(np.asarray(edges, dtype=np.float64), values, side="right") - 1, 0, len(edges) - 1)
    return np.where(seen, b, -1)


class _Bins:
    """Per bin sums of the reconstruction side (distance, hits, count) and of the ground-truth side."""

    def __init__(self, names: list[str]):
        self.names = names + [UNSEEN]
        n = len(self.names)
        self.rec = np.zeros((3, n))
        self.gt = np.zeros((3, n))

    def add(self, side: np.ndarray, bins: np.ndarray, d: np.ndarray, threshold: float) -> None:
        n = len(self.names)
        b = np.where(bins < 0, n - 1, bins)
        side[0] += np.bincount(b, weights=d, minlength=n)
        side[1] += np.bincount(b, weights=(d < threshold).astype(np.float64), minlength=n)
        side[2] += np.bincount(b, minlength=n)

    def rows(self) -> list[dict]:
        out = []
        n_rec, n_gt = self.rec[2].sum(), self.gt[2].sum()
        for k, name in enumerate(self.names):
            (rs, rh, rn), (gs, gh, gn) = self.rec[:, k], self.gt[:, k]
            if rn == 0 and gn == 0:
                continue
            out.append({"bin": name, "n_rec": int(rn), "rec_share": rn / n_rec if n_rec else None,
                        "accuracy": rs / rn if rn else None, "precision": rh / rn if rn else None,
                        "n_gt": int(gn), "gt_share": gn / n_gt if n_gt else None,
                        "completeness": gs / gn if gn else None, "recall": gh / gn if gn else None})
        return out


def ground_truth_visibility(gt: PointChunks, c2w, K, depths, max_depth: float) -> list:
    """:func:`visibility` of each chunk of the ground-truth samples: ``[(views [P], range [P])]``, one
    pair a chunk (the same for every map of a run: compute it once)."""
    return [visibility(xyz, c2w, K, depths, max_depth) for xyz, _ in gt]


def error_breakdown(rec_xyz, gt: PointChunks, c2w, K, depths, max_depth: float,
                    threshold: float = SURFACE_DISTANCE_THRESHOLD, range_edges=BREAKDOWN_RANGE_EDGES,
                    view_edges=BREAKDOWN_VIEW_EDGES, class_names=CLASS_NAMES,
                    gt_seen: Optional[list] = None) -> dict:
    """The surface metrics of ``rec_xyz [N, 3]`` against ``gt`` (ground-truth samples with classes),
    by range, by views and by class (a point's class: its nearest sample's), with the views of
    :func:`visibility` (``c2w [F, 4, 4]``, ``K``, ``depths [F, H, W]``: the mapped frames;
    computed where ``depths`` is). ``gt_seen``: the samples' :func:`ground_truth_visibility`, if already computed.

    Returns ``{"threshold", "range": [row], "views": [row], "class": [row]}``, a row being ``{"bin",
    "n_rec", "rec_share", "accuracy", "precision", "n_gt", "gt_share", "completeness", "recall"}``
    (distances in m, shares and rates in [0, 1]; None where a side has no point in the bin)."""
    rec = np.asarray(rec_xyz, dtype=np.float64).reshape(-1, 3)
    if len(rec) == 0:
        raise ValueError("rec_xyz must hold at least one point")
    if gt.labels is None:
        raise ValueError("gt must hold the samples' classes")
    by = {"range": _Bins(_bin_names(range_edges, " m")), "views": _Bins(_bin_names(view_edges, "")),
          "class": _Bins(list(class_names))}

    def add(side: str, seen_by: tuple, d: np.ndarray, cls: np.ndarray) -> None:
        views, rng = seen_by
        seen = views > 0
        for key, bins in (("range", _bin_of(rng, range_edges, seen)), ("views", _bin_of(views, view_edges, seen)),
                          ("class", cls)):
            by[key].add(getattr(by[key], side), bins, d, threshold)

    d_rec, cls_rec = _nearest_to_gt(rec, gt)
    add("rec", visibility(rec, c2w, K, depths, max_depth), d_rec, cls_rec)
    if gt_seen is None:
        gt_seen = ground_truth_visibility(gt, c2w, K, depths, max_depth)
    to_rec = nearest_index(rec)
    for (xyz, lab), seen_by in zip(gt, gt_seen, strict=True):
        add("gt", seen_by, to_rec(xyz)[0], lab.astype(np.int64))
    return {"threshold": float(threshold), **{k: b.rows() for k, b in by.items()}}


def breakdown_table(breakdown: dict, key: str, methods: Optional[dict] = None) -> str:
    """One Markdown table of a binning (``key``: "range", "views" or "class") of one or more maps'
    breakdowns (``methods``: {label: breakdown}; default: ``{"": breakdown}``)."""
    from .report_format import _table, fmt

    methods = methods or {"": breakdown}
    header = ["Bin"] + [f"{m} {c}".strip() for m in methods for c in
                        ("points [%]", "Acc. [cm]", "Prec. [%]", "GT [%]", "Comp. [cm]", "Recall [%]")]
    names = list(dict.fromkeys(r["bin"] for b in methods.values() for r in b[key]))
    rows = []
    for name in names:
        row = [name]
        for b in methods.values():
            r = next((r for r in b[key] if r["bin"] == name), {})
            row += [fmt(r.get("rec_share"), 100), fmt(r.get("accuracy"), 100), fmt(r.get("precision"), 100),
                    fmt(r.get("gt_share"), 100), fmt(r.get("completeness"), 100), fmt(r.get("recall"), 100)]
        rows.append(row)
    return _table(header, rows)


def mapped_views(ds, frames: Iterable[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``c2w [F, 4, 4]``, ``K [3, 3]`` and ground-truth ``depths [F, H, W]`` of a data set's frames."""
    frames = list(frames)
    return (ds.c2w[frames].numpy(), ds.K.numpy(), np.stack([ds.depth(i).numpy() for i in frames])
            if frames else np.zeros((0, ds.height, ds.width), np.float32))


def run_breakdown(run, ds, parts_dir=None) -> dict:
    """:func:`error_breakdown` of both maps of a loaded run (the 3DGS means, the point cloud), with the
    views of its mapped frames: ``{"3dgs": ..., "point_cloud": ...}``; kept in ``parts_dir`` (default:
    the run's ``eval_parts``) and read back from there."""
    from .evaluate import PARTS_FOLDER, _part, ground_truth_chunks, run_frames

    c2w, K, depths = mapped_views(ds, run_frames(run, ds)["mapped"])
    gt = ground_truth_chunks(ds)
    recs = {"3dgs": run.mapper.map.means.detach(), "point_cloud": run.baseline.cloud.points}
    parts = run.run_dir / PARTS_FOLDER if parts_dir is None else parts_dir
    max_depth = run.mapper.config.max_depth

    def both() -> dict:  # the samples' views once, on the run's device (the paper traverse: 193 views)
        depths_there = torch.from_numpy(depths).to(run.mapper.device)
        seen = ground_truth_visibility(gt, c2w, K, depths_there, max_depth)
        return {m: error_breakdown(xyz.cpu().numpy(), gt, c2w, K, depths_there, max_depth, gt_seen=seen)
                for m, xyz in recs.items()}

    return _part(parts, "breakdown", both)
