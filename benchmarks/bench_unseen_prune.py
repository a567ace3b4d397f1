"""What the end-of-traverse prune of unseen Gaussians (``PruneConfig.min_visibility``,
``warpsplat.mapping.visibility``) does to finished maps, with the evaluator's own surface metrics and
LAC score: each run's map before (the prune off) and after each rule, side by side in one run.

Rules: "hidden" (the mapper's: no held keyframe draws it) and "unconfirmed" (no held keyframe draws it
and no view but its seed's confirmed its depth), each at every ``--thresholds`` (px
of blend weight summed over a view's pixels). Per run and rule: Gaussians removed, accuracy, precision,
recall, F at 5 cm, height error, LAC of the exported DEM (means+density) and the differences to the
map without the prune; a map that was finished with the prune on is read as it is (nothing more goes).

    python benchmarks/bench_unseen_prune.py runs/slice/runs/depth-sgbm_seg-manet runs/demo/runs/depth-sgbm_seg-gt \
        --out bench_unseen_prune.json
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import torch

from warpsplat.benchmarking import write_results
from warpsplat.constants import DEM_SURFACE
from warpsplat.dataset import TraverseDataset
from warpsplat.eval.dem_eval import score_dems
from warpsplat.eval.evaluate import load_run
from warpsplat.eval.ground_truth import ground_truth_chunks, natural_dems
from warpsplat.eval.surface_metrics import surface_scores
from warpsplat.mapping.visibility import max_blend_weights, unseen_mask

RULES = ("hidden", "unconfirmed")


def removal(mapper, best: torch.Tensor, rule: str, threshold: float) -> torch.Tensor:
    """[N] bool: the Gaussians ``rule`` removes at ``threshold`` px (``best``: their largest weight)."""
    fusion = mapper.fusion
    support = fusion.support if rule == "unconfirmed" and fusion is not None else None
    variance = None if fusion is None else fusion.variance  # both rules spare the exact seeds, as the mapper does
    return unseen_mask(best, mapper.insertions.frames, mapper.keyframes.frame_indices, threshold, support, variance)


def scores(run_dir: Path, ds, keep: torch.Tensor) -> dict:
    """Surface metrics and the exported DEM's LAC of the run's map (loaded afresh) kept to ``keep`` [N] bool."""
    run = load_run(run_dir)
    run.mapper.map.prune(keep)
    height_dem, lac_dem = natural_dems(ds)
    s = surface_scores(run.mapper.map.means.detach().cpu().numpy().astype(np.float64), ground_truth_chunks(ds),
                       dem=height_dem).overall
    lac = score_dems(run, height_dem, lac_dem)["3dgs"]["lac"]["score"]
    return {"gaussians": int(keep.sum()), "accuracy_cm": 100 * s.accuracy, "precision": 100 * s.precision,
            "recall": 100 * s.recall, "fscore": 100 * s.fscore, "height_cm": 100 * s.height_error, "lac": 100 * lac}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path, help="finished 'warpsplat map' / 'warpsplat demo' run folders")
    ap.add_argument("--thresholds", type=float, nargs="+", default=[0.03, 0.1], help="px (default: 0.03 0.1)")
    ap.add_argument("--out", type=Path, default=None, help="JSON results (default: none)")
    args = ap.parse_args(argv)
    rows = []
    for run_dir in args.runs:
        run = load_run(run_dir)
        ds = TraverseDataset(run.settings["dataset"])
        mapper = run.mapper
        cameras = [mapper.camera_for(f.c2w, f.K, f.width, f.height) for f in mapper.keyframes]
        best, _ = max_blend_weights(mapper.map.named_parameters(), cameras, mapper.config.depth_mode)
        n = len(mapper.map)
        variants = [("none", 0.0, torch.zeros(n, dtype=torch.bool))]
        variants += [(rule, t, removal(mapper, best, rule, t)) for rule in RULES for t in args.thresholds]
        base = None
        for rule, t, gone in variants:
            row = {"run": str(run_dir), "rule": rule, "threshold_px": t, "removed": int(gone.sum()),
                   **scores(run_dir, ds, ~gone)}
            base = base or row
            row.update({f"d_{k}": row[k] - base[k] for k in ("accuracy_cm", "precision", "recall", "fscore", "lac")})
            rows.append(row)
            print(f"{run_dir.name:28s} {rule:11s} {t:5.2f} removed {row['removed']:7d}  acc {row['accuracy_cm']:.2f} "
                  f"({row['d_accuracy_cm']:+.2f})  P {row['precision']:.1f}  R {row['recall']:.2f} ({row['d_recall']:+.2f})  "
                  f"F {row['fscore']:.2f} ({row['d_fscore']:+.2f})  h {row['height_cm']:.2f}  LAC {row['lac']:.1f} "
                  f"({row['d_lac']:+.1f})", flush=True)
    if args.out:
        write_results(args.out, dem_surface=DEM_SURFACE, rows=rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
