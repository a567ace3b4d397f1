"""Does the live viewer slow the mapper? The same mapping run side by side, alternating three modes:
plain; with live snapshots every N frames (``RunOptions.live_every``, what ``warpsplat map --live-every
N`` does); and with those snapshots while a ``warpsplat view RUN --live`` process follows them
(reloading each snapshot and sending it to its viser server; started, imports done, before the mapper
starts). Time: the wall time of the traverse loop (snapshot writes included; the final optimisation
pass and the outputs are not part of it; a short untimed warm-up run goes first, and the order of the
modes rotates between repeats). The table gives the median ratio of each mode to plain, in wall time and
in the mapping process's CPU time (what the mapper itself spends; on a machine with a free core the
viewer process runs beside it), and the share
of the loop spent writing snapshots (timed around each write: robust against a busy machine, where the
side-by-side ratios move by +-15 % between repeats). The issue's budget is a slowdown of at most 10 %.

    python benchmarks/bench_live_viewer.py --dataset DATA --max-frames 12 --repeats 3 --out bench_live.json

A data folder that holds no traverse yet is simulated first (preset ``--preset``, seed 0).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from warpsplat.benchmarking import write_results
from warpsplat.dataset import META_FILE
from warpsplat.demo import demo_config
from warpsplat.mapping.run import RunOptions, run_mapping
from warpsplat.viewer import live
from warpsplat.viewer.browser import free_port


MODES = ("plain", "snapshots", "snapshots + viewer")


def start_viewer(out: Path) -> subprocess.Popen:
    """``warpsplat view OUT --live``, returned once it has started (imports done, polling)."""
    viewer = subprocess.Popen([sys.executable, "-m", "warpsplat", "view", str(out), "--live", "--port",
                               str(free_port())], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    for line in viewer.stdout:
        if line.startswith("waiting for"):
            break
    threading.Thread(target=viewer.stdout.read, daemon=True).start()  # keep draining
    return viewer


def map_once(data: Path, out: Path, max_frames: int, live_every: int, mode: str) -> tuple[float, float, float]:
    """Wall seconds of the traverse loop of one fresh run in ``mode``, the mapping process's CPU seconds
    for the whole run, and the wall seconds spent writing snapshots (timed around each write)."""
    out.mkdir(parents=True, exist_ok=True)
    viewer = start_viewer(out) if mode == "snapshots + viewer" else None
    spent = [0.0]
    original = live.write_snapshot

    def timed(*a, **k):
        t = time.perf_counter()
        try:
            return original(*a, **k)
        finally:
            spent[0] += time.perf_counter() - t

    live.write_snapshot = timed  # the run imports it from the module at each snapshot
    try:
        opts = RunOptions(max_frames=max_frames, progress=False, live_every=live_every if mode != "plain" else 0,
                          checkpoint_every=0, config=dataclasses.replace(demo_config(), final_iterations=0))
        cpu = time.process_time()
        wall = run_mapping(data, out, opts)["traverse_seconds"]
        return wall, time.process_time() - cpu, spent[0]
    finally:
        live.write_snapshot = original
        if viewer is not None:
            viewer.terminate()
            viewer.wait(30)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dataset", required=True, help="traverse folder (simulated first when empty)")
    p.add_argument("--preset", default="demo", help="preset to simulate when --dataset is empty (default %(default)s)")
    p.add_argument("--max-frames", type=int, default=12, help="frames per run (default %(default)s)")
    p.add_argument("--live-every", type=int, default=1, help="frames between snapshots (default %(default)s)")
    p.add_argument("--repeats", type=int, default=3, help="rounds of the three modes (default %(default)s)")
    p.add_argument("--out", default="bench_live_viewer.json", help="JSON results (default %(default)s)")
    args = p.parse_args(argv)
    data = Path(args.dataset)
    if not (data / META_FILE).is_file():
        from warpsplat.sim.simulate import simulate

        simulate(args.preset, data, seed=0, progress=True, overwrite=data.exists())
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        map_once(data, Path(tmp) / "warmup", min(args.max_frames, 3), 0, "plain")  # kernels, caches: not timed
        for r in range(args.repeats):  # the modes alternate, their order rotating, so drifts hit each alike
            row = {"repeat": r}
            for k, mode in enumerate(MODES[r % 3:] + MODES[:r % 3]):
                row[mode], row[f"{mode}: cpu"], row[f"{mode}: writing snapshots"] = map_once(
                    data, Path(tmp) / f"{r}_{k}", args.max_frames, args.live_every, mode)
            rows.append(row)
            print(f"repeat {r}: " + "   ".join(f"{m} {row[m]:7.2f} s ({row[m] / row['plain']:.3f})" for m in MODES),
                  flush=True)
    med = {m: statistics.median(row[m] for row in rows) for m in MODES}
    ratio = {m: statistics.median(row[m] / row["plain"] for row in rows) for m in MODES}
    cpu_ratio = {m: statistics.median(row[f"{m}: cpu"] / row["plain: cpu"] for row in rows) for m in MODES}
    print(f"\n{args.max_frames} frames, a snapshot every {args.live_every}, {args.repeats} repeats")
    print("| mode | median traverse wall [s] | median wall ratio to plain | median mapper CPU ratio to plain |")
    print("|---|---|---|---|")
    for m in MODES:
        print(f"| {m} | {med[m]:.2f} | {ratio[m]:.3f} | {cpu_ratio[m]:.3f} |")
    share = statistics.median(row["snapshots: writing snapshots"] / row["snapshots"] for row in rows)
    print(f"writing the snapshots took {share * 100:.2f} % of the traverse loop (median, timed around each write)")
    write_results(args.out, rows=rows, median_seconds=med, median_ratio=ratio, median_cpu_ratio=cpu_ratio, snapshot_share=share, max_frames=args.max_frames,
                  live_every=args.live_every,
                  dataset=str(data), date=time.strftime("%Y-%m-%d %H:%M"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
