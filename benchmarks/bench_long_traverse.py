"""A long traverse (issue 31): the cost of a frame and the memory beside the map as the map grows.

Maps the ``long`` preset (1200 m, ten times the paper's traverse, out and back on a track 20 m beside
the way out; ``warpsplat simulate --preset long DIR`` makes it, this script does when ``--data`` has no
data set) frame by frame with ground-truth depth and labels, and records per frame: the distance
travelled, the frame's mapping seconds (front end + its optimiser iterations), iterations/s, the
Gaussians and the active rows an iteration worked on, and memory: the map's own (parameters, Adam
state, fusion state, insertion log), the voxel hash (bytes, slots, load factor), the region index
(host), the prepared keyframes, and the process's resident memory (host) and, on CUDA, the peak
allocated memory of the frame (device). "Beside the map" = that less the map's buffers (with their
growth headroom, up to 2x its rows) and the voxel hash (both grow with the map, by design). Frame
time is given as wall and process CPU seconds (on a shared CPU the wall time follows the load).

Printed table: first and last tenth of the traverse, their ratio (targets: frame time and iterations/s
within 1.2x; memory beside the map within 10 %). ``--dense`` maps with the active region off (today's
mapper; on the CPU only a prefix of the traverse is affordable: ``--max-frames``). JSON: every frame
row and the summary; figure: four panels against distance.

    python benchmarks/bench_long_traverse.py --data runs/long/dataset --out benchmarks/long_traverse.json \\
        --figure docs/figures/long_traverse.png
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import resource
import time
from pathlib import Path
from typing import Optional

import numpy as np
import torch

from warpsplat.benchmarking import sync, write_results
from warpsplat.mapping.config import MapperConfig
from warpsplat.mapping.gaussian_map import row_capacity

# the mapper's settings for the long run on a CPU: the demo's coarse voxels, few iterations a frame
LONG_CONFIG = dict(voxel_size=0.1, pixel_stride=1, iterations_per_frame=5, final_iterations=0)
TENTH = 0.1
M_MMAP_THRESHOLD = -3  # glibc's mallopt parameter


def set_mmap_threshold(nbytes: int) -> bool:
    """glibc: serve allocations of ``nbytes`` and more by mmap, returned to the system when freed (0: glibc's
    default, whose threshold rises to the largest block freed, so each prune's compaction leaves the
    heap holding the map's old buffers: the resident memory beside the map grew 11 % over 300 frames
    with it, fell 4 % with 1 MiB). False where there is no glibc."""
    if not nbytes:
        return False
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        return bool(libc.mallopt(M_MMAP_THRESHOLD, int(nbytes)))
    except (OSError, AttributeError):
        return False


def rss_bytes() -> int:
    """The process's resident memory now (Linux /proc; else the peak from getrusage)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * resource.getpagesize()
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def map_tensors(mapper) -> list:
    """Every tensor kept per Gaussian: parameters, Adam state, fusion state, insertion log."""
    out = [p.detach() for p in mapper.map.parameters()]
    for state in mapper.optimizer.state.values():
        out += [v for v in state.values() if torch.is_tensor(v) and v.dim()]
    if mapper.fusion is not None:
        out += [mapper.fusion.variance, mapper.fusion.support, mapper.fusion.violations]
    return out + [mapper.insertions.frames]


def map_bytes(mapper) -> tuple:
    """(bytes of the map's rows, bytes its buffers hold with their growth headroom)."""
    tensors = map_tensors(mapper)
    used = sum(t.numel() * t.element_size() for t in tensors)
    held = sum(row_capacity(t) * math.prod(t.shape[1:]) * t.element_size() for t in tensors)
    return used, held


def ensure_dataset(folder: Path, device: str) -> Path:
    from warpsplat.dataset import META_FILE

    if (folder / META_FILE).is_file():
        return folder
    from warpsplat.sim.simulate import simulate

    print(f"simulating the long preset into {folder} ...", flush=True)
    simulate("long", folder, device=device)
    return folder


def map_traverse(data: Path, config: MapperConfig, device: str, max_frames=None) -> list[dict]:
    """Map the data set frame by frame; one row per frame (see the module docstring)."""
    from warpsplat.dataset import TraverseDataset
    from warpsplat.mapping.mapper import Mapper

    ds = TraverseDataset(data)
    mapper = Mapper(config, device=device)
    n = len(ds) if max_frames is None else min(len(ds), max_frames)
    rows, travelled, last = [], 0.0, None
    cuda = torch.device(device).type == "cuda"
    for i in range(n):
        frame = ds[i]
        centre = frame.c2w[:3, 3].double()
        travelled += 0.0 if last is None else float((centre - last).norm())
        last = centre
        if cuda:
            torch.cuda.reset_peak_memory_stats()
        before_it, before_opt = mapper.timings["iterations"], mapper.timings["optimise_s"]
        sync(device)
        t, cpu = time.perf_counter(), time.process_time()
        log = mapper.add_frame(frame)
        sync(device)
        seconds, cpu = time.perf_counter() - t, time.process_time() - cpu
        its = mapper.timings["iterations"] - before_it
        opt_s = mapper.timings["optimise_s"] - before_opt
        active = [r["active"] for r in mapper.loss_log[-its:]] if its and "active" in mapper.loss_log[-1] else []
        (own, held), voxel = map_bytes(mapper), mapper.voxels.nbytes()
        peak = torch.cuda.max_memory_allocated() if cuda else rss_bytes()
        rows.append({"frame": frame.index, "distance_m": travelled, "frame_s": seconds, "frame_cpu_s": cpu,
                     "iterations": its, "iterations_per_s": its / opt_s if opt_s > 0 else math.nan,
                     "gaussians": len(mapper.map), "active_rows": float(np.mean(active)) if active else len(mapper.map),
                     "map_bytes": own, "map_held_bytes": held, "voxel_hash_bytes": voxel, "voxel_slots": mapper.voxels.capacity,
                     "voxel_load": mapper.voxels.load_factor, "keyframe_view_bytes": mapper.keyframes.views_nbytes,
                     "region_index_bytes": mapper.region.nbytes() if mapper.region is not None else 0,
                     "region_chunks": len(mapper.region) if mapper.region is not None else 0,
                     "host_rss_bytes": rss_bytes(), "peak_bytes": peak,
                     "beside_map_bytes": peak - held - voxel,
                     "note": log.get("note")})
        if log.get("note"):
            print(log["note"], flush=True)
        if i % 50 == 0 or i == n - 1:
            r = rows[-1]
            print(f"frame {i}/{n}: {r['distance_m']:.0f} m, {r['gaussians']:,} Gaussians, {r['active_rows']:,.0f} active, "
                  f"{r['frame_s']:.2f} s, {r['iterations_per_s']:.1f} it/s", flush=True)
    return rows


def _value(row: dict, key: str) -> float:
    """A frame row's ``key``, or the derived frame CPU microseconds per active row (what an iteration's
    cost follows: the Gaussians the drawn views can see, not the map)."""
    if key == "frame_cpu_us_per_active_row":
        return 1e6 * row["frame_cpu_s"] / row["active_rows"] if row["active_rows"] else math.nan
    return row[key]


def by_tenth(rows: list[dict]) -> list[dict]:
    """Means of the frame cost and of the rows an iteration works on, tenth by tenth of the frames
    (frame 0 left out: an empty map): where along the traverse the cost changes, and with what."""
    body, out = rows[1:], []
    for t in range(10):
        part = body[t * len(body) // 10:(t + 1) * len(body) // 10]
        if part:
            out.append({"tenth": t + 1, "from_m": part[0]["distance_m"], "to_m": part[-1]["distance_m"],
                        **{k: float(np.nanmean([_value(r, k) for r in part]))
                           for k in ("frame_cpu_s", "active_rows", "gaussians", "frame_cpu_us_per_active_row")}})
    return out


def print_tenths(parts: list[dict]) -> None:
    print(f"{'tenth':>6}{'from m':>9}{'to m':>9}{'frame CPU s':>13}{'active rows':>13}{'Gaussians':>12}{'us / row':>10}")
    for r in parts:
        print(f"{r['tenth']:>6}{r['from_m']:>9.0f}{r['to_m']:>9.0f}{r['frame_cpu_s']:>13.3f}{r['active_rows']:>13.0f}"
              f"{r['gaussians']:>12.0f}{r['frame_cpu_us_per_active_row']:>10.1f}")


def tenths(rows: list[dict]) -> dict:
    """Means over the first and the last tenth of the frames (skipping the first frames while the
    keyframe buffer fills is not done: the first tenth is what the issue compares against)."""
    k = max(1, int(len(rows) * TENTH))
    first, last = rows[1:k + 1], rows[-k:]  # frame 0 has an empty map and no iterations
    out = {}
    for key in ("frame_s", "frame_cpu_s", "iterations_per_s", "gaussians", "active_rows", "beside_map_bytes",
                "map_bytes", "map_held_bytes", "voxel_hash_bytes", "host_rss_bytes", "frame_cpu_us_per_active_row"):
        a = float(np.nanmean([_value(r, key) for r in first]))
        b = float(np.nanmean([_value(r, key) for r in last]))
        out[key] = {"first_tenth": a, "last_tenth": b, "ratio": b / a if a else math.nan}
    out["beside_map_peak"] = {"first_tenth": max(r["beside_map_bytes"] for r in first),
                              "last_tenth": max(r["beside_map_bytes"] for r in last)}
    out["beside_map_peak"]["ratio"] = out["beside_map_peak"]["last_tenth"] / out["beside_map_peak"]["first_tenth"]
    return out


def print_table(summary: dict) -> None:
    print(f"{'quantity':<24}{'first tenth':>16}{'last tenth':>16}{'last / first':>14}")
    for key, v in summary.items():
        scale = 2 ** 20 if "bytes" in key or key.startswith("beside") else 1
        unit = " MiB" if scale > 1 else ""
        print(f"{key + unit:<24}{v['first_tenth'] / scale:>16.3f}{v['last_tenth'] / scale:>16.3f}{v['ratio']:>14.3f}")


def plot(rows: list[dict], path: Path, title: str, compare: Optional[tuple] = None) -> None:
    """The four panels against distance; ``compare``: ``(label, rows)`` of another run (e.g. ``--dense``
    on a prefix), drawn dashed in the time, iterations and rows panels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = np.array([r["distance_m"] for r in rows])

    def dashed(ax, key: str, label: str) -> None:  # the compared run's ``key`` against its distance
        if compare:
            ax.plot([r["distance_m"] for r in compare[1]], [r[key] for r in compare[1]], lw=0.8, ls="--",
                    color="k", label=label.format(compare[0]))
            ax.legend()

    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    ax = axes[0, 0]
    ax.plot(d, [r["frame_s"] for r in rows], lw=0.6, label="wall")
    ax.plot(d, [r["frame_cpu_s"] for r in rows], lw=0.6, label="process CPU")
    ax.legend()
    dashed(ax, "frame_cpu_s", "process CPU, {}")
    ax.set_ylabel("mapping time per frame (s)")
    ax = axes[0, 1]
    ax.plot(d, [r["iterations_per_s"] for r in rows], lw=0.6)
    dashed(ax, "iterations_per_s", "{}")
    ax.set_ylabel("optimiser iterations / s (wall)")
    ax = axes[1, 0]
    ax.plot(d, [r["gaussians"] for r in rows], label="Gaussians in the map")
    ax.plot(d, [r["active_rows"] for r in rows], label="rows an iteration works on")
    ax.legend()
    dashed(ax, "active_rows", "rows an iteration works on, {}")
    ax.set_ylabel("rows")
    ax = axes[1, 1]
    mib = 2.0 ** 20
    ax.plot(d, [r["map_bytes"] / mib for r in rows], label="map (parameters, Adam, fusion)")
    ax.plot(d, [r["map_held_bytes"] / mib for r in rows], label="map buffers with headroom", ls=":")
    ax.plot(d, [r["voxel_hash_bytes"] / mib for r in rows], label="voxel hash")
    ax.plot(d, [r["beside_map_bytes"] / mib for r in rows], label="peak beside map and hash")
    ax.plot(d, [r["host_rss_bytes"] / mib for r in rows], label="host resident", ls="--")
    ax.set_ylabel("MiB")
    ax.legend(fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("distance travelled (m)")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def compared(path: Optional[Path]) -> Optional[tuple]:
    """``(label, rows)`` of an earlier run's JSON, or None."""
    if path is None:
        return None
    result = json.loads(Path(path).read_text())
    return result["mode"], result["frames"]


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, default=Path("runs/long/dataset"), help="the long traverse (made if absent)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--dense", action="store_true", help="the active region off (today's mapper)")
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--active-range", type=float, default=None,
                   help="m; MapperConfig.active_range (default: ACTIVE_RANGE_FACTOR x max_depth)")
    p.add_argument("--iterations-per-frame", type=int, default=LONG_CONFIG["iterations_per_frame"])
    p.add_argument("--out", type=Path, default=Path("long_traverse.json"))
    p.add_argument("--figure", type=Path, default=None)
    p.add_argument("--compare", type=Path, default=None, help="JSON of another run of this script, drawn dashed")
    p.add_argument("--summarize", type=Path, default=None,
                   help="only recompute and print the summary of this JSON of an earlier run (rewritten in place)")
    p.add_argument("--mmap-threshold", type=int, default=2 ** 20,
                   help="bytes from which glibc allocates by mmap (0: glibc's default; see set_mmap_threshold)")
    args = p.parse_args(argv)
    if args.summarize:
        return resummarize(args.summarize)
    from warpsplat._warp import cpu_threads

    config = dataclasses.replace(MapperConfig(**LONG_CONFIG), active_region=not args.dense,
                                 iterations_per_frame=args.iterations_per_frame, active_range=args.active_range)
    mmap_set = set_mmap_threshold(args.mmap_threshold)
    data = ensure_dataset(args.data, args.device)
    t = time.perf_counter()
    with cpu_threads(args.device):
        rows = map_traverse(data, config, args.device, args.max_frames)
    wall = time.perf_counter() - t
    summary, parts = tenths(rows), by_tenth(rows)
    print_table(summary)
    print_tenths(parts)
    mode = "dense (active region off)" if args.dense else "active region"
    if args.figure:
        plot(rows, args.figure, f"long traverse ({rows[-1]['distance_m']:.0f} m, {len(rows)} frames, "
                                f"{args.device}): {mode}", compared(args.compare))
    write_results(args.out, device=args.device, mode=mode, config=config.to_dict(), data=str(data),
                  mmap_threshold=args.mmap_threshold if mmap_set else None,
                  wall_seconds=wall, summary=summary, by_tenth=parts, frames=rows)
    return summary


def resummarize(path: Path) -> dict:
    """The summary and the tenths of an earlier run's JSON, recomputed from its frame rows and written
    back (the rows, settings and metadata as they were)."""
    doc = json.loads(Path(path).read_text())
    doc["summary"], doc["by_tenth"] = tenths(doc["frames"]), by_tenth(doc["frames"])
    Path(path).write_text(json.dumps(doc, indent=2))
    print_table(doc["summary"])
    print_tenths(doc["by_tenth"])
    return doc["summary"]


if __name__ == "__main__":
    main()
