"""Rasterizer speed: forward and forward+backward, side by side in one run.

CPU: N in {1e3, 1e4, 1e5} at 256x192, against the dense torch reference where it fits in memory.
CUDA (when torch sees a GPU): N up to 1e6 at 1024x768, against gsplat when it is importable.
Prints a table and writes JSON (``--out``). Times are medians over ``--repeats`` runs after a warm-up.

    python benchmarks/bench_rasterizer.py --out bench_rasterizer.json
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import torch

import warpsplat as ws
from warpsplat.benchmarking import write_results
from warpsplat.camera import intrinsics
from warpsplat.reference import render_reference

REFERENCE_MAX_ENTRIES = 6e7  # pixels x Gaussians above which the dense reference is not run


def make_scene(n: int, width: int, height: int, device, seed: int = 0) -> dict:
    """n Gaussians filling the view frustum between 2 and 10 m, a few pixels across on average."""
    g = torch.Generator().manual_seed(seed)
    f = 0.9 * width
    K = intrinsics(f, f, width / 2, height / 2)
    z = 2 + 8 * torch.rand(n, generator=g)
    x = (torch.rand(n, generator=g) * 2 - 1) * 1.1 * z * (width / 2) / f
    y = (torch.rand(n, generator=g) * 2 - 1) * 1.1 * z * (height / 2) / f
    # footprint shrinks with N so the per-pixel depth complexity stays moderate
    sigma_px = 3.0 * math.sqrt(width * height / 2e5) * (1e5 / n) ** 0.5
    sigma = sigma_px * z / f
    scene = dict(
        means=torch.stack([x, y, z], -1),
        quats=torch.randn(n, 4, generator=g),
        log_scales=torch.log(sigma)[:, None] + 0.3 * torch.randn(n, 3, generator=g),
        opacity_logits=torch.randn(n, generator=g),
        colors=torch.rand(n, 3, generator=g),
    )
    scene = {k: v.to(device) for k, v in scene.items()}
    scene.update(viewmat=torch.eye(4, device=device), K=K.to(device), width=width, height=height)
    return scene


def _sync(device):
    if torch.device(device).type == "cuda":
        torch.cuda.synchronize()


def time_it(fn, device, repeats: int) -> float:
    """Median wall time of fn() in milliseconds (one warm-up run first)."""
    fn()
    _sync(device)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        _sync(device)
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)


def _leaves(scene):
    return {k: scene[k].detach().clone().requires_grad_(True) for k in ("means", "quats", "log_scales",
                                                                         "opacity_logits", "colors")}


def warpsplat_runner(scene, backward: bool):
    p = _leaves(scene)

    def run():
        out = ws.render(p["means"], p["quats"], p["log_scales"], p["opacity_logits"], p["colors"], scene["viewmat"],
                        scene["K"], scene["width"], scene["height"], validate=False)
        if backward:
            (out.rgb.sum() + out.depth.sum()).backward()

    return run


def reference_runner(scene, backward: bool):
    p = _leaves(scene)
    feats = p["colors"]

    def run():
        f, d, _ = render_reference(p["means"], p["quats"], p["log_scales"], p["opacity_logits"], feats,
                                   scene["viewmat"], scene["K"], scene["width"], scene["height"])
        if backward:
            (f.sum() + d.sum()).backward()

    return run


def gsplat_runner(scene, backward: bool):
    import gsplat  # noqa: F401  (ImportError -> not available)
    from gsplat import rasterization

    p = _leaves(scene)

    def run():
        colors, alphas, _ = rasterization(
            p["means"], p["quats"], torch.exp(p["log_scales"]), torch.sigmoid(p["opacity_logits"]), p["colors"],
            scene["viewmat"][None], scene["K"][None], scene["width"], scene["height"], render_mode="RGB+ED",
        )
        if backward:
            colors.sum().backward()

    return run


def run_suite(device: str, sizes, counts, repeats: int, others: dict) -> list[dict]:
    rows = []
    for (width, height) in sizes:
        for n in counts:
            scene = make_scene(int(n), width, height, device)
            for backward in (False, True):
                row = dict(device=device, width=width, height=height, n=int(n),
                           mode="fwd+bwd" if backward else "fwd")
                row["warpsplat_ms"] = time_it(warpsplat_runner(scene, backward), device, repeats)
                for name, (make, fits) in others.items():
                    if not fits(width * height, n):
                        continue
                    try:
                        row[f"{name}_ms"] = time_it(make(scene, backward), device, repeats)
                        row[f"{name}_over_warpsplat"] = row[f"{name}_ms"] / row["warpsplat_ms"]
                    except Exception as exc:  # an optional comparison must not stop the benchmark
                        row[f"{name}_error"] = f"{type(exc).__name__}: {exc}"[:200]
                rows.append(row)
                print(format_row(row), flush=True)
    return rows


def format_row(row: dict) -> str:
    cells = [f"{row['device']:<5}", f"{row['width']}x{row['height']:<5}", f"{row['n']:>8}", f"{row['mode']:<8}",
             f"{row['warpsplat_ms']:>10.2f}"]
    for name in ("reference", "gsplat"):
        if f"{name}_ms" in row:
            cells.append(f"{name} {row[name + '_ms']:>9.2f} ms ({row[name + '_over_warpsplat']:.2f}x)")
        elif f"{name}_error" in row:
            cells.append(f"{name}: {row[name + '_error'][:60]}")
    return " | ".join(cells)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench_rasterizer.json", help="JSON output path")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per cell (median reported)")
    ap.add_argument("--cpu-counts", type=float, nargs="+", default=[1e3, 1e4, 1e5])
    ap.add_argument("--cuda-counts", type=float, nargs="+", default=[1e4, 1e5, 1e6])
    ap.add_argument("--skip-cpu", action="store_true", help="only the CUDA part")
    args = ap.parse_args(argv)

    print("device | size | N | mode | warpsplat ms | comparisons (their time / ours)")
    rows = []
    if not args.skip_cpu:
        ref_fits = lambda pixels, n: pixels * n <= REFERENCE_MAX_ENTRIES  # noqa: E731
        rows += run_suite("cpu", [(256, 192)], args.cpu_counts, args.repeats,
                          {"reference": (reference_runner, ref_fits)})
    if torch.cuda.is_available():
        gsplat_fits = lambda pixels, n: True  # noqa: E731
        rows += run_suite("cuda", [(1024, 768)], args.cuda_counts, args.repeats,
                          {"gsplat": (gsplat_runner, gsplat_fits)})
    write_results(args.out, rows=rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
