"""Does perceiving the next frame while this one is mapped (``RunOptions.prefetch``, ``warpsplat map
--prefetch N``) shorten a run? The same mapping run side by side: sequential (``--prefetch 0``: read,
depth, semantics, then the mapper, frame after frame) and with ``--ahead`` prefetch threads, alternating, the
order rotating between repeats. Time: the wall time of the traverse loop (the final optimisation pass
and the outputs are not part of it; an untimed warm-up run goes first). The table gives each mode's
median and the median ratio sequential / prefetch (above 1: prefetch is faster), beside the
perception's own share of the sequential loop (its frames read and perceived once alone, timed), which
bounds the gain: at best the loop takes max(perception, the rest) instead of their sum.

    python benchmarks/bench_prefetch.py                                   # the tiny traverse, SGBM
    python benchmarks/bench_prefetch.py --dataset DATA --depth sgbm --semantics manet --max-frames 12

A data folder that holds no traverse yet is simulated first (preset ``--preset``, seed 0); without
``--dataset`` the tiny traverse is simulated into a temporary folder.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import tempfile
import time
from pathlib import Path

from warpsplat.benchmarking import write_results
from warpsplat.dataset import META_FILE, TraverseDataset
from warpsplat.demo import demo_config
from warpsplat.mapping.prefetch import perceive
from warpsplat.mapping.run import RunOptions, frames_to_map, run_mapping
from warpsplat.perception.depth import make_depth_estimator
from warpsplat.perception.semantics import make_semantic_source

MODES = ("sequential", "prefetch")


def map_once(data: Path, out: Path, args, prefetch: int) -> float:
    """Wall seconds of the traverse loop of one fresh run."""
    opts = RunOptions(depth_source=args.depth, semantic_source=args.semantics, device=args.device,
                      max_frames=args.max_frames, progress=False, checkpoint_every=0, prefetch=prefetch,
                      config=dataclasses.replace(demo_config(), final_iterations=0))
    return run_mapping(data, out, opts)["traverse_seconds"]


def perception_seconds(data: Path, args) -> float:
    """Wall seconds to read and perceive (depth, semantics) the run's frames alone, one after the other."""
    ds = TraverseDataset(data)
    depth_of, semantics_of = make_depth_estimator(args.depth), make_semantic_source(args.semantics)
    todo = frames_to_map(len(ds), 0, args.max_frames)
    perceive(ds, todo[0], depth_of, semantics_of)  # warm-up (models, matchers)
    t = time.perf_counter()
    for i in todo:
        perceive(ds, i, depth_of, semantics_of)
    return time.perf_counter() - t


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dataset", default=None, help="traverse folder (simulated first when empty; default: tiny, "
                                                   "in a temporary folder)")
    p.add_argument("--preset", default="tiny", help="preset to simulate (default %(default)s)")
    p.add_argument("--depth", default="sgbm", help="depth source (default %(default)s)")
    p.add_argument("--semantics", default="gt", help="semantic source (default %(default)s)")
    p.add_argument("--device", default="cpu", help="mapping device (default %(default)s)")
    p.add_argument("--max-frames", type=int, default=None, help="frames per run (default: all)")
    p.add_argument("--ahead", type=int, default=1,
                   help="the prefetch mode's --prefetch: threads perceiving frames side by side (default %(default)s)")
    p.add_argument("--repeats", type=int, default=3, help="rounds of the two modes (default %(default)s)")
    p.add_argument("--out", default="bench_prefetch.json", help="JSON results (default %(default)s)")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(args.dataset) if args.dataset else Path(tmp) / "data"
        if not (data / META_FILE).is_file():
            from warpsplat.sim.simulate import simulate

            simulate(args.preset, data, seed=0, progress=False, overwrite=data.exists())
        map_once(data, Path(tmp) / "warmup", argparse.Namespace(**{**vars(args), "max_frames": 2}), 0)  # not timed
        perception = perception_seconds(data, args)
        rows = []
        names = list(MODES)
        for r in range(args.repeats):  # the modes alternate, their order rotating, so drifts hit each alike
            row = {"repeat": r}
            for k, mode in enumerate(names[r % 2:] + names[:r % 2]):
                row[mode] = map_once(data, Path(tmp) / f"{r}_{k}", args, args.ahead if mode == "prefetch" else 0)
            rows.append(row)
            print(f"repeat {r}: " + "   ".join(f"{m} {row[m]:7.2f} s" for m in names)
                  + f"   ratio {row['sequential'] / row['prefetch']:.3f}", flush=True)
    med = {m: statistics.median(row[m] for row in rows) for m in names}
    ratio = statistics.median(row["sequential"] / row["prefetch"] for row in rows)
    share = min(perception / med["sequential"], 1.0)  # above 1 only on a busy machine: the timings are noise
    best = 1.0 / max(share, 1.0 - share)
    print(f"\n{args.depth} depth, {args.semantics} semantics, mapping on {args.device}, {args.repeats} repeats")
    print("| mode | median traverse wall [s] | median ratio sequential / prefetch |")
    print("|---|---|---|")
    print(f"| sequential | {med['sequential']:.2f} | 1.000 |")
    print(f"| prefetch {args.ahead} | {med['prefetch']:.2f} | {ratio:.3f} |")
    print(f"perception alone: {perception:.2f} s, {100 * share:.1f} % of the sequential loop; "
          f"the most an overlap could give: {best:.3f}")
    write_results(args.out, rows=rows, median_seconds=med, median_ratio=ratio, perception_seconds=perception,
                  perception_share=share, best_ratio=best, ahead=args.ahead, depth=args.depth, semantics=args.semantics,
                  device=args.device, max_frames=args.max_frames, dataset=args.dataset or f"{args.preset} (temporary)",
                  date=time.strftime("%Y-%m-%d %H:%M"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
