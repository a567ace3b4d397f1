"""Depth estimators on a real photographed stereo pair with ground truth, counting misses: the
Middlebury 2014 "Motorcycle" pair (quarter resolution, 741x500) that ships inside the scikit-image
wheel (``skimage.data.stereo_motorcycle``; no download). No method here trained or tuned on it.

Disparity scores (px) over every pixel with ground truth: ``bad1`` / ``bad2`` count a pixel as bad
when its error exceeds 1 / 2 px *or* it has no estimate; ``epe`` is over the estimated pixels only,
``coverage`` their share. Depth scores use the pair's calibration, ``z = f B / (d + doffs)``, for the
ground truth and the estimates alike: AbsRel and delta < 1.25 over the estimated pixels, and
``delta1_all`` over every pixel with ground truth (a miss counts as wrong).

    python benchmarks/bench_real_stereo.py --methods sgbm bm raft --out runs/real_stereo.json
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from warpsplat.benchmarking import write_results
from warpsplat.eval.depth_metrics import DepthAccumulator
from warpsplat.frame import Frame
from warpsplat.perception.depth import depth_source, make_depth_estimator

# the calibration of the down-sampled pair, from skimage.data.stereo_motorcycle's docstring
FOCAL, CX, CY, DOFFS, BASELINE = 994.978, 311.193, 254.877, 31.086, 0.193001  # px, px, px, px, m
LEARNED = ("raft", "mono")
MAX_RANGE = 100.0  # m; the scene lies within ~6 m: every ground-truth pixel is scored


def motorcycle() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(left, right) uint8 [H, W, 3] and the ground-truth disparity [H, W] (NaN: none)."""
    try:
        from skimage.data import stereo_motorcycle
    except ImportError as exc:
        raise SystemExit("bench_real_stereo needs scikit-image (pip install scikit-image): its wheel holds "
                         "the Middlebury 2014 Motorcycle pair") from exc
    left, right, disp = stereo_motorcycle()
    return left, right, disp.astype(np.float32)


def pair_frame(left: np.ndarray, right: np.ndarray) -> Frame:
    K = torch.tensor([[FOCAL, 0, CX], [0, FOCAL, CY], [0, 0, 1]], dtype=torch.float32)
    return Frame(index=0, rgb=torch.from_numpy(left), right=torch.from_numpy(right), c2w=torch.eye(4), K=K,
                 baseline=BASELINE)


def scores(depth: torch.Tensor, gt_disp: torch.Tensor) -> dict:
    """Disparity and depth scores of an estimator's depth (NaN: no estimate) against the ground-truth
    disparity (NaN: none).  # [H, W], [H, W] -> dict"""
    has_gt = torch.isfinite(gt_disp)
    est = FOCAL * BASELINE / depth  # back to the disparity the estimator found (NaN stays NaN)
    has_est = torch.isfinite(est) & (est > 0) & has_gt
    err = (est - gt_disp).abs()
    n = int(has_gt.sum())
    bad = lambda t: 1.0 - float((has_est & (err <= t)).sum()) / n  # noqa: E731  (a miss is bad)
    z = lambda d: FOCAL * BASELINE / (d + DOFFS)  # noqa: E731
    acc = DepthAccumulator(max_range=MAX_RANGE)
    acc.update(torch.where(has_est, z(est), torch.full_like(est, float("nan"))),
               torch.where(has_gt, z(gt_disp), torch.zeros_like(gt_disp)))
    s = acc.compute().as_dict()
    coverage = float(has_est.sum()) / n
    return {"gt_pixels": n, "coverage": coverage, "epe": float(err[has_est].mean()) if has_est.any() else None,
            "bad1": bad(1.0), "bad2": bad(2.0), "abs_rel": s["abs_rel"], "delta1": s["delta1"],
            "delta1_all": s["delta1"] * s["coverage"]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--methods", nargs="+", type=depth_source, default=["sgbm", "bm", "raft"],
                   help="depth sources (raft, raft:DIR, sgbm, bm, mono:NAME; default: %(default)s)")
    p.add_argument("--device", default="cpu", help="device of the learned methods (default: %(default)s)")
    p.add_argument("--out", default="real_stereo.json", help="JSON results (default: %(default)s)")
    args = p.parse_args(argv)
    left, right, disp = motorcycle()
    frame, gt = pair_frame(left, right), torch.from_numpy(disp)
    rows = []
    for name in args.methods:
        options = {"device": args.device} if name.partition(":")[0] in LEARNED else {}
        est = make_depth_estimator(name, **options)
        t = time.perf_counter()
        depth = est(frame).float().cpu()
        rows.append({"method": name, **scores(depth, gt), "seconds": time.perf_counter() - t})
    print(f"Middlebury 2014 Motorcycle (skimage.data.stereo_motorcycle, {left.shape[1]}x{left.shape[0]}), "
          f"{args.device}; bad = error > t px or no estimate\n")
    print("| method | coverage | EPE [px] | bad>1 px | bad>2 px | AbsRel | δ<1.25 (scored) | δ<1.25 (all) | s |")
    print("|" + " --- |" * 9)
    for r in rows:
        epe = "-" if r["epe"] is None else f"{r['epe']:.2f}"
        print(f"| {r['method']} | {r['coverage']:.3f} | {epe} | {r['bad1']:.3f} | {r['bad2']:.3f} | "
              f"{r['abs_rel']:.3f} | {r['delta1']:.3f} | {r['delta1_all']:.3f} | {r['seconds']:.1f} |")
    write_results(args.out, data="skimage.data.stereo_motorcycle (Middlebury 2014 Motorcycle, quarter size)",
                  device=args.device, rows=rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
