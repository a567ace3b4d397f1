"""Mapper optimiser iterations on the CPU by torch's thread count and the rasterizer's tile side: wall
and CPU time per iteration, side by side in one run (settings interleaved, medians).

A traverse (``--preset tiny``: 64x48, 5 frames, the default ``MapperConfig``; ``demo``: 320x240, the
settings ``warpsplat demo`` maps with; simulated into ``--data`` when that folder holds none) is mapped
as ``warpsplat map`` does (the config's iterations after each frame, on the default setting; the
Gaussians grow as they are optimised), then each setting runs ``--iterations`` optimiser iterations
``--repeats`` times in turn on the same map. Settings: torch on 1 thread or on every core, tiles of
``TILE_SIZE`` (16 px) or ``CPU_TILE_SIZE``. Warp's CPU backend runs each kernel on one thread, so
torch's other intra-op threads only spin against it (``warpsplat map`` holds torch to
``CPU_TORCH_THREADS`` on the CPU), and it runs one pixel after another, each walking its tile's whole
list, so smaller tiles walk shorter lists (the renders are the same).

    python benchmarks/bench_cpu_threads.py --out bench_cpu_threads.json
    python benchmarks/bench_cpu_threads.py --preset demo --data runs/bench/demo --max-frames 10
"""

from __future__ import annotations

import argparse
import os
import resource
import time
from pathlib import Path

import torch

from warpsplat.benchmarking import write_results
from warpsplat.constants import CPU_TILE_SIZE, CPU_TORCH_THREADS, TILE_SIZE
from warpsplat.dataset import META_FILE, TraverseDataset
from warpsplat.mapping.config import MapperConfig
from warpsplat.mapping.mapper import Mapper


def _cpu_seconds() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _config(preset: str) -> MapperConfig:
    if preset == "demo":
        from warpsplat.demo import demo_config

        return demo_config()
    return MapperConfig()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", choices=("tiny", "demo"), default="tiny", help="traverse and mapper settings "
                    "(default: %(default)s)")
    ap.add_argument("--data", type=Path, default=None, help="traverse folder (default: runs/bench/PRESET)")
    ap.add_argument("--max-frames", type=int, default=None, help="frames added to the map (default: all)")
    ap.add_argument("--iterations", type=int, default=5, help="iterations per sample (default: %(default)s)")
    ap.add_argument("--repeats", type=int, default=5, help="samples per setting (default: %(default)s)")
    ap.add_argument("--out", default="bench_cpu_threads.json", help="JSON output path (default: %(default)s)")
    args = ap.parse_args(argv)
    data = args.data or Path("runs/bench") / args.preset
    if not (data / META_FILE).is_file():
        from warpsplat.sim.simulate import simulate

        simulate(args.preset, data, progress=False, overwrite=True)
    ds = TraverseDataset(data)
    mapper = Mapper(_config(args.preset), device="cpu")
    torch.set_num_threads(CPU_TORCH_THREADS)
    for i in range(len(ds) if args.max_frames is None else min(len(ds), args.max_frames)):
        mapper.add_frame(ds[i])
    mapped_iterations = mapper.iteration
    cores = os.cpu_count() or 1
    # first the setting before issue 11's fixes (every core, 16 px tiles), last the default now
    settings = list(dict.fromkeys([(cores, TILE_SIZE), (CPU_TORCH_THREADS, TILE_SIZE), (cores, CPU_TILE_SIZE),
                                   (CPU_TORCH_THREADS, CPU_TILE_SIZE)]))

    def use(setting):
        torch.set_num_threads(setting[0])
        mapper.tile_size = setting[1]

    samples = {s: [] for s in settings}
    for s in settings:  # warm-up
        use(s)
        mapper.optimize(1)
    for _ in range(args.repeats):
        for s in settings:
            use(s)
            wall, cpu = time.perf_counter(), _cpu_seconds()
            mapper.optimize(args.iterations)
            samples[s].append(((time.perf_counter() - wall) / args.iterations, (_cpu_seconds() - cpu) / args.iterations))
    rows = []
    for s in settings:
        walls, cpus = sorted(x[0] for x in samples[s]), sorted(x[1] for x in samples[s])
        rows.append({"torch_threads": s[0], "tile_px": s[1], "wall_s_per_iteration": walls[len(walls) // 2],
                     "cpu_s_per_iteration": cpus[len(cpus) // 2]})
    base = rows[0]
    print(f"{args.preset} traverse, {mapper.frames_added} frames, {mapped_iterations} iterations, "
          f"{len(mapper.map)} Gaussians, {ds.width}x{ds.height}, {cores} cores")
    print("| torch threads | tile px | wall s / iteration | CPU s / iteration | wall speed-up | CPU ratio |")
    print("|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['torch_threads']} | {r['tile_px']} | {r['wall_s_per_iteration']:.3f} | "
              f"{r['cpu_s_per_iteration']:.3f} | {base['wall_s_per_iteration'] / r['wall_s_per_iteration']:.2f} | "
              f"{base['cpu_s_per_iteration'] / r['cpu_s_per_iteration']:.2f} |")
    write_results(args.out, preset=args.preset, frames=mapper.frames_added, mapped_iterations=mapped_iterations,
                  gaussians=len(mapper.map), cores=cores, rows=rows,
                  load_average=os.getloadavg())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
