"""Rasterizer speed and memory: forward and forward+backward, every renderer side by side in one run.

Methods, each on the same scene in the same process:
  warpsplat_tile, warpsplat_pixel  the two rasterizer paths of warpsplat (warpsplat.ops.rasterize);
  gsplat                           gsplat.rasterization, render_mode "RGB+ED" (when importable);
  gswarp                           gswarp.GaussianRasterizer (diff-gaussian-rasterization API; RGB only);
  reference                        the dense torch reference (CPU, where pixels x N <= 6e7).
Depth: warpsplat's default "plane" depth (where the ray meets the splat's plane); ``warpsplat_tile_center``
is the tiled path with "center" depth (the splat centre's z, as gsplat's expected depth).
Channels: 3 (RGB) and 10 (RGB + 6 class probabilities + depth, the mapper's render; gsplat blends the
same 9 features plus its expected depth). "full" rows time the whole render (projection, binning,
sort, blending; fwd+bwd: the backward of every input); "raster" rows time the blending alone on a
fixed projection and binning (warpsplat's RasterizeGaussians, gsplat's rasterize_to_pixels).

CUDA: N in {1e4, 1e5, 1e6, 4e6} at 1024x768, ratios against gsplat (``<name>_vs_gsplat`` = their
time / gsplat's: below 1 is faster than gsplat); peak memory is torch's allocator peak above what was
allocated before the call (Warp-side temporaries are not counted). CPU: N in {1e3, 1e4} at 256x192,
ratios against warpsplat_pixel. Times are medians over ``--repeats`` runs after a warm-up.
Prints a table and writes JSON (``--out``).

    python benchmarks/bench_rasterizer.py --out bench_rasterizer.json
    python benchmarks/bench_rasterizer.py --skip-cpu --cuda-counts 1e5 1e6   # the GPU part only
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import torch

import warpsplat as ws
from warpsplat.benchmarking import sync, write_results
from warpsplat.camera import intrinsics
from warpsplat.cli import image_size
from warpsplat.constants import NUM_CLASSES, TILE_SIZE
from warpsplat.ops.binning import bin_gaussians, tile_grid
from warpsplat.ops.projection import ProjectGaussians
from warpsplat.ops.rasterize import RasterizeGaussians, rasterizer_path
from warpsplat.reference import render_reference

REFERENCE_MAX_ENTRIES = 6e7  # pixels x Gaussians above which the dense reference is not run
CHANNELS = (3, 3 + NUM_CLASSES + 1)  # RGB; RGB + classes + depth
PARAMS = ("means", "quats", "log_scales", "opacity_logits", "colors", "semantic_logits")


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
        semantic_logits=torch.randn(n, NUM_CLASSES, generator=g),
    )
    scene = {k: v.to(device) for k, v in scene.items()}
    scene.update(viewmat=torch.eye(4, device=device), K=K.to(device), width=width, height=height)
    return scene


def time_it(fn, device, repeats: int) -> tuple[float, float | None]:
    """(median wall time of fn() in ms after one warm-up run, peak CUDA memory of one run in MiB or None)."""
    fn()
    sync(device)
    peak = None
    if torch.device(device).type == "cuda":
        before = torch.cuda.memory_allocated()
        torch.cuda.reset_peak_memory_stats()
        fn()
        sync(device)
        peak = (torch.cuda.max_memory_allocated() - before) / 2**20
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        sync(device)
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times), peak


def _leaves(scene):
    return {k: scene[k].detach().clone().requires_grad_(True) for k in PARAMS}


def _features(p, channels):
    """The blended features of a render with ``channels`` outputs (depth is the last of 10)."""
    if channels == 3:
        return p["colors"]
    return torch.cat([p["colors"], torch.softmax(p["semantic_logits"], -1)], -1)


def warpsplat_runner(path, depth_mode="plane"):
    """A full warpsplat render on ``path`` ("tile" | "warp" | "pixel") with ``depth_mode`` ("plane" | "center")."""
    def make(scene, backward: bool, channels: int):
        p = _leaves(scene)
        semantic = p["semantic_logits"] if channels > 3 else None

        def run():
            with rasterizer_path(path):
                out = ws.render(p["means"], p["quats"], p["log_scales"], p["opacity_logits"], p["colors"],
                                scene["viewmat"], scene["K"], scene["width"], scene["height"],
                                semantic_logits=semantic, validate=False, depth_mode=depth_mode)
            if backward:
                loss = out.rgb.sum() + out.depth.sum()
                if semantic is not None:
                    loss = loss + out.semantics.sum()
                loss.backward()

        return run

    return make


def reference_runner(scene, backward: bool, channels: int):
    p = _leaves(scene)

    def run():
        f, d, _ = render_reference(p["means"], p["quats"], p["log_scales"], p["opacity_logits"],
                                   _features(p, channels), scene["viewmat"], scene["K"], scene["width"],
                                   scene["height"])
        if backward:
            (f.sum() + d.sum()).backward()

    return run


def gsplat_runner(scene, backward: bool, channels: int):
    from gsplat import rasterization  # ImportError -> not available

    p = _leaves(scene)

    def run():
        colors, _, _ = rasterization(
            p["means"], p["quats"], torch.exp(p["log_scales"]), torch.sigmoid(p["opacity_logits"]),
            _features(p, channels), scene["viewmat"][None], scene["K"][None], scene["width"], scene["height"],
            render_mode="RGB+ED",
        )
        if backward:
            colors.sum().backward()

    return run


def _inria_projection(K, width, height, near=0.01, far=100.0):
    """The (transposed, row-vector) OpenGL projection of diff-gaussian-rasterization for a centred K."""
    tan_x, tan_y = 0.5 * width / K[0, 0].item(), 0.5 * height / K[1, 1].item()
    P = torch.zeros(4, 4)
    P[0, 0], P[1, 1] = 1 / tan_x, 1 / tan_y
    P[3, 2], P[2, 2], P[2, 3] = 1.0, far / (far - near), -far * near / (far - near)
    return P, tan_x, tan_y


def gswarp_runner(scene, backward: bool, channels: int):
    import gswarp  # ImportError -> not available

    if channels != 3:
        raise NotImplementedError("gswarp blends RGB only")
    dev = scene["means"].device
    P, tan_x, tan_y = _inria_projection(scene["K"].cpu(), scene["width"], scene["height"])
    view = scene["viewmat"].float()
    settings = gswarp.GaussianRasterizationSettings(
        image_height=scene["height"], image_width=scene["width"], tanfovx=tan_x, tanfovy=tan_y,
        bg=torch.zeros(3, device=dev), scale_modifier=1.0, viewmatrix=view.T.contiguous(),
        projmatrix=(P.to(dev) @ view).T.contiguous(), sh_degree=0, campos=torch.linalg.inv(view)[:3, 3],
        prefiltered=False, debug=False, auto_tune_verbose=False,
    )
    rasterizer = gswarp.GaussianRasterizer(settings)
    p = _leaves(scene)

    def run():
        means2d = torch.zeros_like(p["means"], requires_grad=True)
        color, _, _ = rasterizer(means3D=p["means"], means2D=means2d,
                                 opacities=torch.sigmoid(p["opacity_logits"])[:, None], colors_precomp=p["colors"],
                                 scales=torch.exp(p["log_scales"]),
                                 rotations=torch.nn.functional.normalize(p["quats"], dim=-1))
        if backward:
            color.sum().backward()

    return run


def _projected(scene, channels):
    """warpsplat's projection and binning of the scene, and its features, all detached."""
    with torch.no_grad():
        s = scene
        opac = torch.sigmoid(s["opacity_logits"])
        m2d, conics, depths, slopes, _, tmin, tmax, touched = ProjectGaussians.apply(
            s["means"], s["quats"], s["log_scales"], s["viewmat"], opac, s["K"], s["width"], s["height"],
            0.01, 1e10, True)
        ranges, ids = bin_gaussians(tmin, tmax, depths, touched, s["width"], s["height"])
        feats = _features(s, channels)
    return dict(means2d=m2d, conics=conics, opacities=opac, features=feats, depths=depths, slopes=slopes,
                tile_ranges=ranges, gaussian_ids=ids)


def warpsplat_raster_runner(path):
    def make(scene, backward: bool, channels: int):
        q = _projected(scene, channels)
        leaves = {k: q[k].clone().requires_grad_(True) for k in ("means2d", "conics", "opacities", "features",
                                                                  "depths", "slopes")}
        bg = torch.zeros(q["features"].shape[1], device=q["features"].device)

        def run():
            f, d, _ = RasterizeGaussians.apply(leaves["means2d"], leaves["conics"], leaves["opacities"],
                                               leaves["features"], leaves["depths"], leaves["slopes"], bg,
                                               q["tile_ranges"], q["gaussian_ids"], scene["width"],
                                               scene["height"], TILE_SIZE, path)
            if backward:
                (f.sum() + d.sum()).backward()

        return run

    return make


def gsplat_raster_runner(scene, backward: bool, channels: int):
    from gsplat.cuda._wrapper import fully_fused_projection, isect_offset_encode, isect_tiles, rasterize_to_pixels

    W, H = scene["width"], scene["height"]
    with torch.no_grad():
        opac = torch.sigmoid(scene["opacity_logits"])
        radii, means2d, depths, conics, _ = fully_fused_projection(
            scene["means"], None, torch.nn.functional.normalize(scene["quats"], dim=-1),
            torch.exp(scene["log_scales"]), scene["viewmat"][None], scene["K"][None], W, H,
            opacities=opac)  # [N]: gsplat 1.5 asserts opacities.shape == means' batch dims + (N,), here (N,)
        tw, th = tile_grid(W, H)
        _, isect_ids, flatten_ids = isect_tiles(means2d, radii, depths, TILE_SIZE, tw, th)
        offsets = isect_offset_encode(isect_ids, 1, tw, th)
        feats = torch.cat([_features(scene, channels), depths[0][:, None]], -1)  # + depth, as RGB+ED
    leaves = [t.clone().requires_grad_(True) for t in (means2d, conics, feats[None], opac[None])]

    def run():
        colors, _ = rasterize_to_pixels(leaves[0], leaves[1], leaves[2], leaves[3], W, H, TILE_SIZE, offsets,
                                        flatten_ids)
        if backward:
            colors.sum().backward()

    return run


def run_suite(device: str, size, counts, repeats: int, methods: dict, baselines: dict) -> list[dict]:
    """One row per (N, channels, stage, mode): each method's median ms and peak MiB, and its ratio to
    the stage's baseline method (``baselines``: stage -> name).
    ``methods``: name -> (stage, make(scene, backward, channels), fits(pixels, n, channels))."""
    rows = []
    width, height = size
    for n in counts:
        scene = make_scene(int(n), width, height, device)
        for channels in CHANNELS:
            for stage in ("full", "raster"):
                for backward in (False, True):
                    row = dict(device=device, width=width, height=height, n=int(n), channels=channels, stage=stage,
                               mode="fwd+bwd" if backward else "fwd")
                    for name, (method_stage, make, fits) in methods.items():
                        if method_stage != stage or not fits(width * height, n, channels):
                            continue
                        try:
                            row[f"{name}_ms"], row[f"{name}_peak_mib"] = time_it(make(scene, backward, channels),
                                                                                device, repeats)
                        except Exception as exc:  # an optional comparison must not stop the benchmark
                            row[f"{name}_error"] = f"{type(exc).__name__}: {exc}"[:200]
                    baseline = baselines[stage]
                    base = row.get(f"{baseline}_ms")
                    for name in methods:
                        if base and f"{name}_ms" in row and name != baseline:
                            row[f"{name}_vs_{baseline}"] = row[f"{name}_ms"] / base
                    if any(k.endswith("_ms") or k.endswith("_error") for k in row):
                        rows.append(row)
                        print(format_row(row, methods), flush=True)
    return rows


def format_row(row: dict, methods) -> str:
    cells = [f"{row['device']:<4}", f"{row['width']}x{row['height']}", f"N={row['n']:>8}", f"C={row['channels']:<2}",
             f"{row['stage']:<6}", f"{row['mode']:<7}"]
    for name in methods:
        if f"{name}_ms" in row:
            ratio = next((f" ({v:.2f}x)" for k, v in row.items() if k.startswith(f"{name}_vs_")), "")
            peak = row.get(f"{name}_peak_mib")
            mem = f" {peak:.0f} MiB" if peak is not None else ""
            cells.append(f"{name} {row[name + '_ms']:.2f} ms{ratio}{mem}")
        elif f"{name}_error" in row:
            cells.append(f"{name}: {row[name + '_error'][:50]}")
    return " | ".join(cells)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench_rasterizer.json", help="JSON output path")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per cell (median reported)")
    ap.add_argument("--cpu-counts", type=float, nargs="+", default=[1e3, 1e4])
    ap.add_argument("--cpu-size", type=image_size, default="256x192", metavar="WxH")
    ap.add_argument("--cuda-counts", type=float, nargs="+", default=[1e4, 1e5, 1e6, 4e6])
    ap.add_argument("--skip-cpu", action="store_true", help="only the CUDA part")
    args = ap.parse_args(argv)

    print("device | size | N | channels | stage | mode | method ms (time / baseline's) peak memory")
    everywhere = lambda pixels, n, channels: True  # noqa: E731
    rows = []
    if not args.skip_cpu:
        ref_fits = lambda pixels, n, channels: pixels * n <= REFERENCE_MAX_ENTRIES  # noqa: E731
        methods = {"warpsplat_pixel": ("full", warpsplat_runner("pixel"), everywhere),
                   "warpsplat_tile": ("full", warpsplat_runner("tile"), everywhere),
                   "warpsplat_warp": ("full", warpsplat_runner("warp"), everywhere),
                   "reference": ("full", reference_runner, ref_fits),
                   "warpsplat_pixel_raster": ("raster", warpsplat_raster_runner("pixel"), everywhere),
                   "warpsplat_tile_raster": ("raster", warpsplat_raster_runner("tile"), everywhere),
                   "warpsplat_warp_raster": ("raster", warpsplat_raster_runner("warp"), everywhere)}
        rows += run_suite("cpu", tuple(args.cpu_size), args.cpu_counts, args.repeats, methods,
                          {"full": "warpsplat_pixel", "raster": "warpsplat_pixel_raster"})
    if torch.cuda.is_available():
        methods = {"gsplat": ("full", gsplat_runner, everywhere),
                   "warpsplat_tile": ("full", warpsplat_runner("tile"), everywhere),
                   "warpsplat_tile_center": ("full", warpsplat_runner("tile", "center"), everywhere),
                   "warpsplat_warp": ("full", warpsplat_runner("warp"), everywhere),
                   "warpsplat_warp_center": ("full", warpsplat_runner("warp", "center"), everywhere),
                   "warpsplat_pixel": ("full", warpsplat_runner("pixel"), everywhere),
                   "gswarp": ("full", gswarp_runner, lambda pixels, n, channels: channels == 3),
                   "gsplat_raster": ("raster", gsplat_raster_runner, everywhere),
                   "warpsplat_tile_raster": ("raster", warpsplat_raster_runner("tile"), everywhere),
                   "warpsplat_warp_raster": ("raster", warpsplat_raster_runner("warp"), everywhere),
                   "warpsplat_pixel_raster": ("raster", warpsplat_raster_runner("pixel"), everywhere)}
        rows += run_suite("cuda", (1024, 768), args.cuda_counts, args.repeats, methods,
                          {"full": "gsplat", "raster": "gsplat_raster"})
    write_results(args.out, rows=rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
