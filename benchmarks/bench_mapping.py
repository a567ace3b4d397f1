"""Mapping throughput and memory against frames mapped: the 3DGS mapper and the point-cloud baseline
side by side in one run (the same frames, front-end and voxel filter; ratios in the table).

CPU: the ``demo`` traverse (320x240, 31 frames; ``--max-frames`` to shorten). CUDA (when torch sees a
GPU): the ``paper`` traverse (1024x768). A data folder that does not hold a traverse yet is simulated
first (seed 0). Ground-truth depth and labels; every frame is mapped (no hold-out); the mapper runs in
"sync" mode with the default ``MapperConfig`` unless overridden, so iterations per frame are fixed
and throughput is comparable between runs. Frame loading (PNG decoding) is not timed.

Columns, cumulative up to each row: frames/s of each mapper (wall time of ``add_frame``, i.e. for
3DGS front-end + its optimiser iterations), optimiser iterations/s, Gaussians / points and their bytes
(attribute storage, as the paper's memory tables), and the ratios 3DGS / baseline. The last row adds
the final optimisation pass.

    python benchmarks/bench_mapping.py --max-frames 12 --out bench_mapping.json
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path
from typing import Optional

import torch

from warpsplat.benchmarking import sync, write_results
from warpsplat.dataset import META_FILE, TraverseDataset
from warpsplat.mapping.baseline import PointCloudMapper
from warpsplat.mapping.config import MapperConfig
from warpsplat.mapping.mapper import Mapper


def ensure_traverse(preset: str, folder: Path, device: str) -> TraverseDataset:
    """The traverse in ``folder``, simulated there first if it holds none."""
    if not (folder / META_FILE).is_file():
        from warpsplat.sim.simulate import simulate

        print(f"simulating the {preset!r} traverse into {folder} ...", flush=True)
        simulate(preset, folder, seed=0, progress=True, device=device, overwrite=True)
    return TraverseDataset(folder)


@dataclasses.dataclass
class Clock:
    """Accumulated wall seconds of one mapper."""

    seconds: float = 0.0

    def time(self, fn, device: torch.device):
        sync(device)
        t = time.perf_counter()
        result = fn()
        sync(device)
        self.seconds += time.perf_counter() - t
        return result


def snapshot(stage: str, frames: int, mapper: Mapper, baseline: PointCloudMapper, gs: Clock, pc: Clock,
             device: torch.device) -> dict:
    """One table row: throughput and memory of both mappers so far."""
    gs_mem, pc_mem = mapper.map.memory_report(), baseline.memory_report()
    t = mapper.timings
    row = {
        "stage": stage, "frames": frames,
        "gs_seconds": gs.seconds, "pc_seconds": pc.seconds,
        "gs_frames_per_s": frames / max(gs.seconds, 1e-12),
        "pc_frames_per_s": frames / max(pc.seconds, 1e-12),
        "iterations": mapper.iteration,
        "iterations_per_s": t["iterations"] / max(t["optimise_s"], 1e-12),
        "gs_frontend_frames_per_s": t["frames"] / max(t["frontend_s"], 1e-12),
        "gaussians": len(mapper.map), "gs_bytes": gs_mem["total_bytes"],
        "gs_bytes_per_gaussian": gs_mem["bytes_per_gaussian"],
        "points": len(baseline.cloud), "pc_bytes": pc_mem["total_bytes"],
        "pc_bytes_per_point": pc_mem["bytes_per_point"],
        "gs_voxel_hash_bytes": mapper.voxels.nbytes(),
    }
    row["bytes_ratio"] = row["gs_bytes"] / max(row["pc_bytes"], 1)
    row["time_ratio"] = row["gs_seconds"] / max(row["pc_seconds"], 1e-12)
    if device.type == "cuda":
        row["cuda_max_allocated_bytes"] = torch.cuda.max_memory_allocated(device)
    return row


def bench_traverse(ds: TraverseDataset, device: str, config: MapperConfig, max_frames: Optional[int],
                   report_every: int) -> list[dict]:
    """Map the first ``max_frames`` frames with both mappers, a row every ``report_every`` frames."""
    dev = torch.device(device)
    mapper = Mapper(config, device=dev, prior_height=ds.prior_dem().sample)
    baseline = PointCloudMapper(config, device=dev)
    n = len(ds) if max_frames is None else min(len(ds), max_frames)
    gs, pc = Clock(), Clock()
    rows = []
    for k in range(n):
        frame = ds[k]
        gs.time(lambda: mapper.add_frame(frame), dev)
        pc.time(lambda: baseline.add_frame(frame), dev)
        if (k + 1) % report_every == 0 or k + 1 == n:
            rows.append(snapshot("traverse", k + 1, mapper, baseline, gs, pc, dev))
            print(format_row(device, rows[-1]), flush=True)
    gs.time(mapper.finish, dev)
    rows.append(snapshot("final", n, mapper, baseline, gs, pc, dev))
    print(format_row(device, rows[-1]), flush=True)
    return rows


HEADER = ("device | stage | frames | 3DGS frames/s | baseline frames/s | 3DGS/baseline time | iterations/s | "
          "Gaussians | 3DGS MB | points | baseline MB | 3DGS/baseline bytes")


def format_row(device: str, r: dict) -> str:
    return " | ".join([
        f"{device:<6}", f"{r['stage']:<8}", f"{r['frames']:>4}", f"{r['gs_frames_per_s']:>8.3f}",
        f"{r['pc_frames_per_s']:>8.2f}", f"{r['time_ratio']:>8.0f}x", f"{r['iterations_per_s']:>6.2f}",
        f"{r['gaussians']:>9,}", f"{r['gs_bytes'] / 2**20:>8.2f}", f"{r['points']:>9,}",
        f"{r['pc_bytes'] / 2**20:>8.2f}", f"{r['bytes_ratio']:>6.1f}x",
    ])


def config_from_args(args) -> MapperConfig:
    changes = {name: getattr(args, name) for name in ("voxel_size", "iterations_per_frame", "final_iterations")
               if getattr(args, name) is not None}
    return dataclasses.replace(MapperConfig(), mode="sync", **changes)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench_mapping.json", help="JSON output path")
    ap.add_argument("--cpu-data", default="runs/bench/demo", type=Path, help="demo traverse folder (simulated if empty)")
    ap.add_argument("--cuda-data", default="runs/bench/paper", type=Path, help="paper traverse folder (simulated if empty)")
    ap.add_argument("--max-frames", type=int, default=None, help="frames of the CPU (demo) traverse to map")
    ap.add_argument("--cuda-max-frames", type=int, default=None, help="frames of the CUDA (paper) traverse to map")
    ap.add_argument("--report-every", type=int, default=4, help="frames between table rows")
    ap.add_argument("--voxel-size", type=float, default=None, help="override MapperConfig.voxel_size (m)")
    ap.add_argument("--iterations-per-frame", type=int, default=None)
    ap.add_argument("--final-iterations", type=int, default=None)
    ap.add_argument("--torch-threads", type=int, default=None,
                    help="torch CPU threads (Warp's CPU backend is single-threaded either way)")
    ap.add_argument("--skip-cpu", action="store_true", help="only the CUDA part")
    args = ap.parse_args(argv)
    if args.report_every < 1:
        ap.error("--report-every must be >= 1")
    if args.torch_threads is not None:
        torch.set_num_threads(args.torch_threads)
    config = config_from_args(args)

    print(HEADER)
    runs = []
    if not args.skip_cpu:
        ds = ensure_traverse("demo", args.cpu_data, "cpu")
        runs.append(dict(device="cpu", preset="demo", width=ds.width, height=ds.height, dataset_frames=len(ds),
                         rows=bench_traverse(ds, "cpu", config, args.max_frames, args.report_every)))
    if torch.cuda.is_available():
        ds = ensure_traverse("paper", args.cuda_data, "cuda")
        runs.append(dict(device="cuda", preset="paper", width=ds.width, height=ds.height, dataset_frames=len(ds),
                         rows=bench_traverse(ds, "cuda", config, args.cuda_max_frames, args.report_every)))
    write_results(args.out, config=config.to_dict(), runs=runs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
