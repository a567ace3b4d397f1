"""Where one mapper iteration spends its time (tracker issue 13): render, each loss term, backward,
Adam, keyframe draw and upload, pruning; the plain loop's iterations/s and its host syncs.

The map: by default a synthetic one, seeded by the real front-end (``Mapper.add_frame`` without
optimisation) from the exact depth of a textured ground plane (``tests/planar_world.py``: camera 1.5 m
up, looking 4 m ahead, focal 0.8 width) seen along a straight line, one frame every ``--step`` m until
the map holds ``--gaussians``, then cut to exactly that many. ``--data DIR`` seeds it from a traverse
folder instead (``warpsplat simulate paper DIR`` makes the paper's). Defaults: CUDA, 200k Gaussians
at 1024x768 (the paper camera's size); CPU, 4k at 128x96.

Timing: each section of ``Mapper.optimize``'s real step is wrapped by a section timer (CUDA events on
the stream, read once at the end; CPU: wall time). Loss terms one by one: forward and backward (to
the rendered images) of each term alone on one rendered keyframe. Plain loop: ``optimize`` without
sections, synchronised before and after. Host syncs per iteration: torch's CUDA sync debug mode
("warn", counted) on CUDA, and on every device the host reads of tensors (item, tolist, bool,
nonzero, mask indexing...) counted by calling function.

    python benchmarks/profile_mapper.py                                    # CPU here: tiny
    python benchmarks/profile_mapper.py --device cuda --out profile_mapper.json
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import torch

from warpsplat.benchmarking import SectionTimer, counting_cuda_syncs, counting_host_reads, sync, write_results
from warpsplat.mapping import losses as L
from warpsplat.mapping.config import MapperConfig
from warpsplat.mapping.mapper import Mapper, render_map

SECTIONS = ("keyframes", "render", "loss", "backward", "adam", "prune")


def plane_frames(width: int, height: int, step: float):
    """Endless ground-plane frames along x, ``step`` m apart (tests/planar_world.py)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from planar_world import ground_frame

    k = 0
    while True:
        yield ground_frame(k, k * step, width=width, height=height)
        k += 1


def dataset_frames(folder: Path):
    from warpsplat.dataset import TraverseDataset

    ds = TraverseDataset(folder)
    for k in range(len(ds)):
        yield ds[k]


def build_mapper(config: MapperConfig, device: str, gaussians: int, frames, max_frames: int) -> Mapper:
    """A mapper whose map the front-end seeded from ``frames`` until it held ``gaussians`` (then cut)."""
    mapper = Mapper(config, device=device)
    for _, frame in zip(range(max_frames), frames):
        mapper.add_frame(frame, optimise=False)
        if len(mapper.map) >= gaussians:
            break
    n = len(mapper.map)
    if n > gaussians:
        keep = torch.zeros(n, dtype=torch.bool, device=mapper.device)
        keep[:gaussians] = True
        mapper.map.prune(keep)
    return mapper


def time_sections(mapper: Mapper, iterations: int) -> dict:
    """Device seconds of each section of ``iterations`` real steps, and their wall time."""
    timer = SectionTimer(mapper.device)
    sync(mapper.device)
    t = time.perf_counter()
    mapper.optimize(iterations, section=timer.section)
    sync(mapper.device)
    return {"wall_s": time.perf_counter() - t, "sections": timer.totals()}


def plain_loop(mapper: Mapper, iterations: int) -> float:
    """Iterations/s of ``optimize`` as the mapper runs it."""
    sync(mapper.device)
    t = time.perf_counter()
    mapper.optimize(iterations)
    sync(mapper.device)
    return iterations / (time.perf_counter() - t)


def count_syncs(mapper: Mapper, iterations: int) -> dict:
    """Host reads by calling function, and (CUDA) torch's synchronising calls, per iteration."""
    with counting_host_reads() as reads, counting_cuda_syncs(mapper.device) as cuda_syncs:
        mapper.optimize(iterations)
    return {"host_reads_per_iteration": {k: v / iterations for k, v in sorted(reads.items())},
            "cuda_syncs_per_iteration": len(cuda_syncs) / iterations if mapper.device.type == "cuda" else None}


def term_breakdown(mapper: Mapper, repeats: int) -> dict:
    """Forward and backward device seconds (per call) of each loss term alone on one keyframe."""
    cfg = mapper.config.loss
    view = mapper.keyframes.sample_prepared(1, torch.Generator().manual_seed(0))[0]
    t = view.target
    out = render_map(mapper.map, view.camera, validate=False, depth_mode=mapper.config.depth_mode)
    rgb = L.target_rgb_float(t.rgb).to(out.rgb)
    depth = out.depth_normalized if cfg.use_normalized_depth else out.depth
    images = [out.rgb, depth, out.alpha, out.semantics]
    log_scales = mapper.map.log_scales
    terms = {
        "l1": (lambda: L.l1_loss(out.rgb, rgb), images),
        "ssim": (lambda: L.ssim(out.rgb, rgb), images),
        "depth": (lambda: L.depth_l1_loss(depth, t.depth, t.dense), images),
        "empty": (lambda: L.empty_space_loss(out.alpha, t.empty, cfg.alpha_exponent), images),
        "dense": (lambda: L.dense_loss(out.alpha, t.dense, cfg.alpha_exponent), images),
        "scale_ratio": (lambda: L.scale_ratio_loss(log_scales, cfg.max_scale_ratio), [log_scales]),
    }
    if t.labels is not None:
        terms["semantic"] = (lambda: L.semantic_nll_loss(out.semantics, t.labels, t.dense, cfg.semantic_eps,
                                                         check_ids=False), images)
    timer = SectionTimer(mapper.device)
    for name, (fn, inputs) in terms.items():
        for _ in range(repeats + 1):  # the first call warms up
            with timer.section(f"{name} forward"):
                value = fn()
            with timer.section(f"{name} backward"):
                torch.autograd.grad(value, inputs, retain_graph=True, allow_unused=True)
    totals = timer.totals()
    return {name: totals[name]["seconds"] / totals[name]["calls"] for name in totals}


def keyframe_upload(mapper: Mapper, repeats: int) -> float:
    """Device seconds to prepare (upload, masks, camera) one keyframe: what a draw past the budget costs."""
    timer = SectionTimer(mapper.device)
    for _ in range(repeats):
        with timer.section("prepare"):
            mapper._prepare_view(mapper.keyframes[len(mapper.keyframes) - 1])
    return timer.totals()["prepare"]["seconds"] / repeats


def table(result: dict) -> str:
    its = result["timed_iterations"]
    sections = result["step"]["sections"]
    lines = [f"{'section':<22} | {'calls':>5} | {'ms / iteration':>14} | {'share':>6}"]
    total = sum(s["seconds"] for s in sections.values())
    for name in [*SECTIONS, *sorted(set(sections) - set(SECTIONS))]:
        if name in sections:
            s = sections[name]
            lines.append(f"{name:<22} | {s['calls']:>5} | {1e3 * s['seconds'] / its:>14.3f} | "
                         f"{100 * s['seconds'] / max(total, 1e-12):>5.1f}%")
    lines.append(f"{'sum of sections':<22} | {'':>5} | {1e3 * total / its:>14.3f} |")
    lines.append(f"{'wall (with sections)':<22} | {'':>5} | {1e3 * result['step']['wall_s'] / its:>14.3f} |")
    lines.append("")
    lines.append(f"{'loss term (one view)':<22} | {'forward ms':>10} | {'backward ms':>11}")
    for name in sorted({k.rsplit(' ', 1)[0] for k in result["terms"]}):
        lines.append(f"{name:<22} | {1e3 * result['terms'][name + ' forward']:>10.3f} | "
                     f"{1e3 * result['terms'][name + ' backward']:>11.3f}")
    lines.append("")
    lines.append(f"keyframe prepare/upload (per draw past the budget): {1e3 * result['keyframe_prepare_s']:.3f} ms; "
                 f"views kept on the device: {result['views_kept']}/{result['keyframes']} "
                 f"({result['views_bytes'] / 2**20:.1f} MiB)")
    lines.append(f"plain loop: {result['iterations_per_s']:.2f} iterations/s "
                 f"({1e3 / result['iterations_per_s']:.2f} ms / iteration)")
    s = result["syncs"]
    if s["cuda_syncs_per_iteration"] is not None:
        lines.append(f"CUDA synchronising calls per iteration: {s['cuda_syncs_per_iteration']:.2f}")
    reads = ", ".join(f"{k} {v:.2f}" for k, v in s["host_reads_per_iteration"].items())
    lines.append(f"host reads per iteration, by caller: {reads}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--gaussians", type=int, default=None, help="map size (default 200000 on CUDA, 4000 on CPU)")
    ap.add_argument("--width", type=int, default=None, help="image width (default 1024 on CUDA, 128 on CPU)")
    ap.add_argument("--height", type=int, default=None, help="image height (default 768 on CUDA, 96 on CPU)")
    ap.add_argument("--step", type=float, default=1.0, help="m between the synthetic frames")
    ap.add_argument("--data", type=Path, default=None, help="a traverse folder to seed the map from instead")
    ap.add_argument("--max-frames", type=int, default=200, help="frames fed at most while seeding")
    ap.add_argument("--iterations", type=int, default=None, help="timed iterations (default 200 CUDA, 10 CPU)")
    ap.add_argument("--warmup", type=int, default=5, help="iterations before any timing (kernel compiles)")
    ap.add_argument("--term-repeats", type=int, default=None, help="calls per loss term (default 20 CUDA, 3 CPU)")
    ap.add_argument("--voxel-size", type=float, default=None, help="override MapperConfig.voxel_size (m)")
    ap.add_argument("--prune-every", type=int, default=None, help="override PruneConfig.every (iterations)")
    ap.add_argument("--out", default="profile_mapper.json", help="JSON output path")
    args = ap.parse_args(argv)
    cuda = torch.device(args.device).type == "cuda"
    gaussians = args.gaussians or (200_000 if cuda else 4_000)
    width, height = args.width or (1024 if cuda else 128), args.height or (768 if cuda else 96)
    iterations = args.iterations or (200 if cuda else 10)
    repeats = args.term_repeats or (20 if cuda else 3)
    config = dataclasses.replace(MapperConfig(), mode="sync", iterations_per_frame=0)
    if args.voxel_size is not None:
        config = dataclasses.replace(config, voxel_size=args.voxel_size)
    if args.prune_every is not None:
        config = dataclasses.replace(config, prune=dataclasses.replace(config.prune, every=args.prune_every))

    frames = dataset_frames(args.data) if args.data else plane_frames(width, height, args.step)
    t = time.perf_counter()
    mapper = build_mapper(config, args.device, gaussians, frames, args.max_frames)
    kf = mapper.keyframes[0]
    print(f"map: {len(mapper.map):,} Gaussians from {mapper.frames_added} frames of {kf.width}x{kf.height} "
          f"on {args.device} ({time.perf_counter() - t:.1f} s)", flush=True)
    mapper.optimize(args.warmup)
    step = time_sections(mapper, iterations)
    result = {
        "device": args.device, "width": kf.width, "height": kf.height, "gaussians": len(mapper.map),
        "source": str(args.data) if args.data else f"plane, step {args.step} m", "frames": mapper.frames_added,
        "timed_iterations": iterations, "step": step,
        "terms": term_breakdown(mapper, repeats),
        "keyframe_prepare_s": keyframe_upload(mapper, repeats),
        "keyframes": len(mapper.keyframes), "views_kept": mapper.keyframes.num_views,
        "views_bytes": mapper.keyframes.views_nbytes,
        "iterations_per_s": plain_loop(mapper, iterations),
        "syncs": count_syncs(mapper, min(iterations, 20)),
        "gaussians_after": len(mapper.map),
    }
    if cuda:
        result["cuda_max_allocated_bytes"] = torch.cuda.max_memory_allocated(mapper.device)
    print(table(result))
    write_results(args.out, config=config.to_dict(), result=result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
