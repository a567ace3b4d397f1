"""Where the map's surface error sits: map a traverse (3DGS and the point-cloud baseline side by side,
as ``warpsplat map`` does, with every ``--holdout-every``-th frame held out), score both against the
ground truth (surface of the Gaussian means / the points, 5 cm) and break each point's error (distance
to the nearest ground-truth sample) down by range (distance to the camera that seeded it), by the
mapped views that see it, by class, and for the 3DGS map by its fused depth sigma and support; also
what happened to the seeds that started off the surface (moved, faded, fixed). Prints a table and
writes JSON.

    python benchmarks/seed_errors.py DATA --out runs/seeds.json --depth sgbm \
        [--variant NAME:field=value,...] [--max-frames N] [--front-end-only]

A variant is as in ``geometry_sweep.py`` (``fusion.enabled=false`` is the mapper before issue 18),
over ``warpsplat map``'s defaults.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from geometry_sweep import make_config, parse_variant
from warpsplat.constants import CLASS_NAMES, SURFACE_DISTANCE_THRESHOLD
from warpsplat.dataset import TraverseDataset
from warpsplat.eval.evaluate import ground_truth_chunks, natural_dems
from warpsplat.eval.surface_metrics import surface_scores_and_classes
from warpsplat.mapping.baseline import PointCloudMapper
from warpsplat.mapping.config import for_depth_source
from warpsplat.mapping.gaussian_map import compact_rows, resize_rows
from warpsplat.mapping.mapper import Mapper
from warpsplat.mapping.run import is_held_out
from warpsplat.perception.depth import make_depth_estimator

RANGE_BINS = (0, 3, 5, 7, 10, 14, 20)  # m
VIEW_BINS = (0, 1, 2, 4, 8, 16, 10**6)
SIGMA_BINS = (0, 0.02, 0.05, 0.1, 0.2, 0.5, 10**6)  # m
SUPPORT_BINS = (0, 2, 3, 5, 10, 10**6)
COLUMNS = ("accuracy", "precision", "recall", "fscore", "height_error")


class SeedLog:
    """Per Gaussian: the seeding camera's centre and the seed position, kept through adds and prunes."""

    def __init__(self, mapper: Mapper):
        self.camera = torch.zeros(0, 3)
        self.seed = torch.zeros(0, 3)
        self.current_camera = torch.zeros(3)
        mapper.map.add_change_hook(self._follow)

    def _follow(self, change) -> None:
        n = int(change.new["means"].shape[0])
        for name in ("camera", "seed"):
            t = getattr(self, name)
            t = t[:0] if change.reset else t if change.keep is None else compact_rows(t, change.keep.cpu())
            grown = resize_rows(t, n)
            grown[t.shape[0]:] = self.current_camera if name == "camera" else change.new["means"].detach()[t.shape[0]:].cpu()
            setattr(self, name, grown)


def views_seeing(points: torch.Tensor, frames, depths: dict, relative: float = 0.05, slack: float = 0.1) -> torch.Tensor:
    """[N] int: mapped frames in whose image a point of ``points [N, 3]`` lies, within ``relative *
    z + slack`` of that frame's depth at its pixel."""
    n = torch.zeros(len(points), dtype=torch.int32)
    for f in frames:
        w2c = torch.linalg.inv(f.c2w.double()).float()
        pc = points @ w2c[:3, :3].T + w2c[:3, 3]
        z = pc[:, 2]
        uv = pc @ f.K.float().T
        u, v = uv[:, 0] / uv[:, 2].clamp_min(1e-6), uv[:, 1] / uv[:, 2].clamp_min(1e-6)
        inside = (z > 0.1) & (u >= 0) & (u < f.width) & (v >= 0) & (v < f.height)
        d = depths[f.index][v.clamp(0, f.height - 1).long(), u.clamp(0, f.width - 1).long()]
        n += (inside & (d > 0) & ((d - z).abs() < relative * z + slack)).int()
    return n


def binned(d: np.ndarray, key: np.ndarray, bins, name: str) -> list[dict]:
    """Count, accuracy [cm] and precision [%] of the errors ``d`` grouped by ``key`` into ``bins``."""
    rows = []
    for lo, hi in zip(bins[:-1], bins[1:]):
        m = (key >= lo) & (key < hi)
        if m.any():
            rows.append({name: f"{lo}-{hi if hi < 10**5 else 'inf'}", "n": int(m.sum()), "acc_cm": 100 * float(d[m].mean()),
                         "prec": 100 * float((d[m] < SURFACE_DISTANCE_THRESHOLD).mean())})
    return rows


def score(points: np.ndarray, chunks, dem) -> tuple[dict, np.ndarray, np.ndarray]:
    """Overall scores, each point's nearest-sample distance and class."""
    from warpsplat.eval.surface_metrics import _nearest_to_gt

    report, cls = surface_scores_and_classes(points, chunks, None, dem)
    d, _ = _nearest_to_gt(points, chunks)
    return {k: getattr(report.overall, k) for k in COLUMNS + ("n_rec",)}, d, cls


def by_class(d: np.ndarray, cls: np.ndarray) -> list[dict]:
    return [{"class": CLASS_NAMES[c], "n": int((cls == c).sum()), "acc_cm": 100 * float(d[cls == c].mean()),
             "prec": 100 * float((d[cls == c] < SURFACE_DISTANCE_THRESHOLD).mean())} for c in np.unique(cls) if c >= 0]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", help="a traverse folder written by 'warpsplat simulate'")
    ap.add_argument("--out", required=True, help="JSON file to write")
    ap.add_argument("--depth", default="sgbm", help="depth source (default sgbm)")
    ap.add_argument("--variant", default="base", help="NAME[:field=value,...] over warpsplat map's defaults")
    ap.add_argument("--holdout-every", type=int, default=5, help="hold out every n-th frame (default 5)")
    ap.add_argument("--max-frames", type=int, default=None, help="map only the first n frames (default all)")
    ap.add_argument("--front-end-only", action="store_true", help="no optimiser steps (the seeds alone)")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    name, overrides = parse_variant(args.variant)
    if args.front_end_only:
        overrides.update(iterations_per_frame=0, final_iterations=0)
    config = make_config("cli", overrides)
    mapper_config = for_depth_source(config, args.depth)  # as warpsplat map runs it
    ds = TraverseDataset(args.dataset)
    depth_of = make_depth_estimator(args.depth)
    mapper, baseline = Mapper(mapper_config, prior_height=ds.prior_dem().sample), PointCloudMapper(config)
    seeds = SeedLog(mapper)
    n = len(ds) if args.max_frames is None else min(args.max_frames, len(ds))
    frames, depths, cloud_camera = [], {}, []
    t0 = time.perf_counter()
    for i in (i for i in range(n) if not is_held_out(i, args.holdout_every)):
        f = ds[i]
        depths[i] = torch.as_tensor(depth_of(f)).float()
        seeds.current_camera = f.c2w[:3, 3].float()
        mapper.add_frame(f, depth=depths[i], labels=f.labels)
        added = baseline.add_frame(f, depth=depths[i], labels=f.labels)
        cloud_camera.append(seeds.current_camera.expand(added, 3))
        frames.append(f)
    mapper.finish()
    map_seconds = time.perf_counter() - t0
    chunks, dem = ground_truth_chunks(ds), natural_dems(ds)[0]
    means = mapper.map.means.detach()
    gs, d_g, cls_g = score(means.double().numpy(), chunks, dem)
    pc, d_p, cls_p = score(baseline.cloud.points.double().numpy(), chunks, dem)
    d_seed = score(seeds.seed.double().numpy(), chunks, dem)[1]
    opacity = torch.sigmoid(mapper.map.opacity_logits.detach()).numpy()
    bad = d_seed >= SURFACE_DISTANCE_THRESHOLD
    moved = (means - seeds.seed).norm(dim=1).numpy()
    result = {
        "variant": name, "overrides": overrides, "depth": args.depth, "frames_mapped": len(frames),
        "iterations": mapper.iteration, "map_seconds": map_seconds, "3dgs": gs, "point_cloud": pc,
        "3dgs_by_range": binned(d_g, (means - seeds.camera).norm(dim=1).numpy(), RANGE_BINS, "range_m"),
        "point_cloud_by_range": binned(d_p, (baseline.cloud.points - torch.cat(cloud_camera)).norm(dim=1).numpy(),
                                       RANGE_BINS, "range_m"),
        "3dgs_by_views": binned(d_g, views_seeing(means, frames, depths).numpy(), VIEW_BINS, "views"),
        "point_cloud_by_views": binned(d_p, views_seeing(baseline.cloud.points, frames, depths).numpy(), VIEW_BINS,
                                       "views"),
        "3dgs_by_class": by_class(d_g, cls_g), "point_cloud_by_class": by_class(d_p, cls_p),
        "seeds_off_the_surface": {
            "survivors": int(len(bad)), "off": int(bad.sum()),
            "now_on_the_surface": float((d_g[bad] < SURFACE_DISTANCE_THRESHOLD).mean()) if bad.any() else None,
            "moved_cm_off": 100 * float(moved[bad].mean()) if bad.any() else None,
            "moved_cm_on": 100 * float(moved[~bad].mean()) if (~bad).any() else None,
            "opacity_off": float(opacity[bad].mean()) if bad.any() else None,
            "opacity_on": float(opacity[~bad].mean()) if (~bad).any() else None,
        },
    }
    if mapper.fusion is not None:
        result["3dgs_by_sigma"] = binned(d_g, mapper.fusion.variance.sqrt().numpy(), SIGMA_BINS, "sigma_m")
        result["3dgs_by_support"] = binned(d_g, mapper.fusion.support.numpy(), SUPPORT_BINS, "support")
        result["culled"] = sum(r.get("culled", 0) for r in mapper.frame_log)
    Path(args.out).write_text(json.dumps(result, indent=1))
    print(f"{'map':>12} {'accuracy':>9} {'precision':>9} {'recall':>7} {'F':>6} {'height':>8} {'points':>8}")
    for label, s in (("3dgs " + name, gs), ("point cloud", pc)):
        print(f"{label:>12} {100 * s['accuracy']:7.2f}cm {100 * s['precision']:8.1f}% {100 * s['recall']:6.1f}% "
              f"{100 * s['fscore']:5.1f}% {100 * s['height_error']:6.2f}cm {s['n_rec']:8d}")
    for key in ("3dgs_by_range", "point_cloud_by_range"):
        print(key, " ".join(f"{r['range_m']} m: {r['acc_cm']:.1f} cm/{r['prec']:.0f}%" for r in result[key]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
