"""Wall and CPU time of the slice job's cells mapped one after another in one process against two at a
time in worker processes (Warp's CPU backend runs a kernel on one thread, so a second process is how
the job uses the second core). The same data set, cells and settings both ways, workers 1 then 2 then
1 again (a load that changes shows as the two 1-worker runs disagreeing).

    python benchmarks/bench_slice_workers.py --preset tiny-slice --out bench_slice_workers.json
    python benchmarks/bench_slice_workers.py --preset paper-slice --data runs/slice/dataset --depth gt sgbm --semantics gt
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path

from warpsplat.benchmarking import write_results
from warpsplat.demo import DATASET_FOLDER, SLICE_PRESETS, run_demo


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    s = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime + s.ru_utime + s.ru_stime


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", choices=SLICE_PRESETS, default="tiny-slice", help="(default: %(default)s)")
    ap.add_argument("--data", type=Path, default=None, help="a simulated data set of the preset to copy (default: "
                    "simulate one)")
    ap.add_argument("--depth", nargs="+", default=["gt"], help="depth sources (default: %(default)s)")
    ap.add_argument("--semantics", nargs="+", default=None, help="segmentation sources (default: all)")
    ap.add_argument("--out", default="bench_slice_workers.json", help="JSON output path (default: %(default)s)")
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data
        if data is None:
            from warpsplat.sim.simulate import simulate

            data = simulate(args.preset, Path(tmp) / "data", progress=False, device="cpu")
        for k, workers in enumerate((1, 2, 1)):
            out = Path(tmp) / f"run{k}"
            shutil.copytree(data, out / DATASET_FOLDER)
            start, cpu = time.perf_counter(), _children_cpu()
            load = os.getloadavg()[0]
            run_demo(out, preset=args.preset, device="cpu", depth_sources=args.depth, semantic_sources=args.semantics,
                     progress=False, workers=workers)
            stages = json.loads((out / "stages.json").read_text())
            cells = sum(e["seconds"] for n, e in stages.items() if n.split()[0] in ("map", "eval", "extras"))
            rows.append({"workers": workers, "wall_s": time.perf_counter() - start, "cpu_s": _children_cpu() - cpu,
                         "cells_wall_s_summed": cells, "load_before": load, "load_after": os.getloadavg()[0]})
    print("| workers | wall s | CPU s (this process and its workers) | cell stages summed, s | load avg before / after |")
    print("|---:|---:|---:|---:|---|")
    for r in rows:
        print(f"| {r['workers']} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | {r['cells_wall_s_summed']:.1f} | "
              f"{r['load_before']:.1f} / {r['load_after']:.1f} |")
    write_results(args.out, preset=args.preset, depth=args.depth, semantics=args.semantics, rows=rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
