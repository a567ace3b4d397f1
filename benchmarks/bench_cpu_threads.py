"""Mapper optimiser iterations on the CPU with torch on 1 thread or on all cores: wall and CPU time
per iteration, side by side in one run (settings interleaved, medians).

The ``tiny`` traverse (64x48, 5 frames; simulated into ``--data`` when that folder holds none) is
mapped with the default ``MapperConfig`` (no optimisation while adding), then each setting runs
``--iterations`` optimiser iterations ``--repeats`` times in turn on the same map. Warp's CPU
backend runs each kernel on one thread, so torch's other intra-op threads only spin against it (and
against every other process): ``warpsplat map`` holds torch to ``CPU_TORCH_THREADS`` on the CPU.

    python benchmarks/bench_cpu_threads.py --out bench_cpu_threads.json
"""

from __future__ import annotations

import argparse
import os
import resource
import time
from pathlib import Path

import torch

from warpsplat.benchmarking import write_results
from warpsplat.constants import CPU_TORCH_THREADS
from warpsplat.dataset import META_FILE, TraverseDataset
from warpsplat.mapping.config import MapperConfig
from warpsplat.mapping.mapper import Mapper


def _cpu_seconds() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("runs/bench/tiny"), help="tiny traverse folder (default: %(default)s)")
    ap.add_argument("--iterations", type=int, default=5, help="iterations per sample (default: %(default)s)")
    ap.add_argument("--repeats", type=int, default=5, help="samples per setting (default: %(default)s)")
    ap.add_argument("--out", default="bench_cpu_threads.json", help="JSON output path (default: %(default)s)")
    args = ap.parse_args(argv)
    if not (args.data / META_FILE).is_file():
        from warpsplat.sim.simulate import simulate

        simulate("tiny", args.data, progress=False, overwrite=True)
    ds = TraverseDataset(args.data)
    mapper = Mapper(MapperConfig(), device="cpu")
    for frame in ds:
        mapper.add_frame(frame, optimise=False)
    settings = sorted({CPU_TORCH_THREADS, os.cpu_count() or 1})
    samples = {n: [] for n in settings}
    for n in settings:  # warm-up
        torch.set_num_threads(n)
        mapper.optimize(1)
    for _ in range(args.repeats):
        for n in settings:
            torch.set_num_threads(n)
            wall, cpu = time.perf_counter(), _cpu_seconds()
            mapper.optimize(args.iterations)
            samples[n].append(((time.perf_counter() - wall) / args.iterations, (_cpu_seconds() - cpu) / args.iterations))
    rows = []
    for n in settings:
        walls, cpus = sorted(s[0] for s in samples[n]), sorted(s[1] for s in samples[n])
        rows.append({"torch_threads": n, "wall_s_per_iteration": walls[len(walls) // 2],
                     "cpu_s_per_iteration": cpus[len(cpus) // 2]})
    base = rows[-1]["wall_s_per_iteration"]
    print(f"tiny traverse, {len(mapper.map)} Gaussians, {ds.width}x{ds.height}, {os.cpu_count()} cores")
    print("| torch threads | wall s / iteration | CPU s / iteration | speed-up vs all cores |")
    print("|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['torch_threads']} | {r['wall_s_per_iteration']:.3f} | {r['cpu_s_per_iteration']:.3f} | "
              f"{base / r['wall_s_per_iteration']:.2f} |")
    write_results(args.out, gaussians=len(mapper.map), cores=os.cpu_count(), rows=rows,
                  load_average=os.getloadavg())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
