"""Voxel filter throughput: the Warp ``VoxelHashSet`` against a torch.unique + sorted-keys filter.

A synthetic traverse: each batch is a terrain sheet of ``--points`` points seen from a camera that
moves ``--step`` metres between batches, so consecutive batches overlap. Both filters get the same
batches and must return the same new-point masks (checked); the table prints median time per batch
and points per second, and ``--out`` receives the numbers as JSON.

    python benchmarks/bench_voxel_hash.py --out runs/bench_voxel_hash.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import torch

from warpsplat.kernels.voxel_hash import VOXEL_COORD_OFFSET, VOXEL_KEY_BITS
from warpsplat.mapping.voxel_hash import VoxelHashSet


class TorchUniqueFilter:
    """The same contract as ``VoxelHashSet.insert`` with plain torch: unique + sorted search."""

    def __init__(self, voxel_size: float, device: torch.device):
        self.voxel_size = voxel_size
        self.known = torch.zeros(0, dtype=torch.int64, device=device)  # sorted packed keys

    def insert(self, points: torch.Tensor) -> torch.Tensor:
        # divisor on the device: a CPU scalar would make CUDA torch multiply by its reciprocal, which
        # rounds differently from the kernel's division at voxel borders
        size = torch.tensor(self.voxel_size, dtype=torch.float32, device=points.device)
        c = torch.floor(points.to(torch.float32) / size).long()
        c = c + VOXEL_COORD_OFFSET
        keys = (c[:, 0] << 2 * VOXEL_KEY_BITS) | (c[:, 1] << VOXEL_KEY_BITS) | c[:, 2]
        uniq, inverse = torch.unique(keys, return_inverse=True)
        n = keys.shape[0]
        first = torch.full((uniq.shape[0],), n, dtype=torch.int64, device=keys.device)
        first.scatter_reduce_(0, inverse, torch.arange(n, device=keys.device), reduce="amin")
        pos = torch.searchsorted(self.known, uniq).clamp(max=max(self.known.numel() - 1, 0))
        seen = self.known[pos] == uniq if self.known.numel() else torch.zeros_like(uniq, dtype=torch.bool)
        new_first = first[~seen]
        is_new = torch.zeros(n, dtype=torch.bool, device=keys.device)
        is_new[new_first] = True
        self.known = torch.sort(torch.cat([self.known, uniq[~seen]])).values
        return is_new


def traverse(n_batches: int, n_points: int, step: float, device: torch.device) -> list[torch.Tensor]:
    """Batches [n_points, 3] of a rolling terrain sheet (10 m x 10 m window moving along x)."""
    g = torch.Generator().manual_seed(0)
    batches = []
    for b in range(n_batches):
        xy = torch.rand(n_points, 2, generator=g) * 10.0 + torch.tensor([b * step - 5.0, -5.0])
        z = 0.3 * torch.sin(xy[:, :1]) * torch.cos(0.7 * xy[:, 1:]) + 0.01 * torch.randn(n_points, 1, generator=g)
        batches.append(torch.cat([xy, z], dim=1).to(device))
    return batches


def sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def run_filter(make, batches: list[torch.Tensor], device: torch.device):
    """Insert every batch into a fresh filter; per-batch seconds and the masks."""
    f = make()
    times, masks = [], []
    for pts in batches:
        sync(device)
        t0 = time.perf_counter()
        masks.append(f.insert(pts))
        sync(device)
        times.append(time.perf_counter() - t0)
    return f, times, masks


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--points", type=int, default=300_000, help="points per batch (a 640x480 frame ~ 300k)")
    parser.add_argument("--batches", type=int, default=20)
    parser.add_argument("--step", type=float, default=1.0, help="m the window moves between batches")
    parser.add_argument("--voxel-size", type=float, default=0.05)
    parser.add_argument("--out", type=Path, default=None, help="write the results as JSON here")
    args = parser.parse_args(argv)
    device = torch.device(args.device)
    batches = traverse(args.batches, args.points, args.step, device)

    warm = traverse(2, 1000, args.step, device)  # compile kernels, warm allocators
    run_filter(lambda: VoxelHashSet(args.voxel_size, device), warm, device)
    run_filter(lambda: TorchUniqueFilter(args.voxel_size, device), warm, device)

    hash_set, t_hash, m_hash = run_filter(lambda: VoxelHashSet(args.voxel_size, device), batches, device)
    ref, t_ref, m_ref = run_filter(lambda: TorchUniqueFilter(args.voxel_size, device), batches, device)
    mismatched = sum(int((a != b).sum()) for a, b in zip(m_hash, m_ref))
    agree = mismatched == 0

    rows = {}
    for name, times in (("warp VoxelHashSet", t_hash), ("torch.unique filter", t_ref)):
        med = statistics.median(times)
        rows[name] = {
            "median_batch_s": med,
            "total_s": sum(times),
            "points_per_s": args.points / med,
            "first_batch_s": times[0],
        }
    card = torch.cuda.get_device_name(device) if device.type == "cuda" else platform.processor() or platform.machine()
    result = {
        "device": str(device),
        "card": card,
        "cpu_threads": torch.get_num_threads(),
        "points_per_batch": args.points,
        "batches": args.batches,
        "step_m": args.step,
        "voxel_size_m": args.voxel_size,
        "voxels": len(hash_set),
        "new_points": int(sum(int(m.sum()) for m in m_hash)),
        "hash_capacity": hash_set.capacity,
        "hash_bytes": hash_set.nbytes(),
        "masks_agree": agree,
        "mismatched_points": mismatched,
        "filters": rows,
        "speedup_median": rows["torch.unique filter"]["median_batch_s"] / rows["warp VoxelHashSet"]["median_batch_s"],
    }

    print(f"voxel filter, {device} ({card}): {args.batches} batches x {args.points} points, "
          f"voxel {args.voxel_size} m, {result['voxels']} voxels, masks agree: {agree} ({mismatched} differ)")
    print(f"{'filter':<22}{'median ms/batch':>16}{'Mpoints/s':>12}{'total s':>10}")
    for name, r in rows.items():
        print(f"{name:<22}{1e3 * r['median_batch_s']:>16.2f}{r['points_per_s'] / 1e6:>12.2f}{r['total_s']:>10.2f}")
    print(f"hash table: {hash_set.capacity} slots, {hash_set.nbytes() / 2**20:.1f} MiB; "
          f"speed-up (median) {result['speedup_median']:.2f}x")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2))
    return 0 if agree else 1


if __name__ == "__main__":
    os.environ.setdefault("WARP_CACHE_PATH", str(Path(__file__).resolve().parents[1] / ".cache" / "warp"))
    sys.exit(main())
