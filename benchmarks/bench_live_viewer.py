"""Does the live viewer slow the mapper? The same mapping run side by side, alternating: plain, and with
live snapshots every N frames (``RunOptions.live_every``, what ``warpsplat map --live-every N`` does)
while a ``warpsplat view RUN --live`` process follows them (reloading each snapshot and sending it to
its viser server). Time: the wall time of the traverse loop (snapshot writes included; the final
optimisation pass and the outputs are not part of it). The table gives each repeat and the median ratio
live / plain; the issue's budget is a slowdown of at most 10 %.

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
import time
from pathlib import Path

from warpsplat.benchmarking import write_results
from warpsplat.dataset import META_FILE
from warpsplat.demo import demo_config
from warpsplat.mapping.run import RunOptions, run_mapping
from warpsplat.viewer.browser import free_port


def map_once(data: Path, out: Path, max_frames: int, live_every: int) -> float:
    """Seconds of the traverse loop of one fresh run (with a following viewer when ``live_every``)."""
    viewer = None
    out.mkdir(parents=True, exist_ok=True)
    if live_every:
        viewer = subprocess.Popen([sys.executable, "-m", "warpsplat", "view", str(out), "--live", "--port",
                                   str(free_port())], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        opts = RunOptions(max_frames=max_frames, progress=False, live_every=live_every, checkpoint_every=0,
                          config=dataclasses.replace(demo_config(), final_iterations=0))
        summary = run_mapping(data, out, opts)
        return summary["traverse_seconds"]
    finally:
        if viewer is not None:
            viewer.terminate()
            viewer.wait(30)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dataset", required=True, help="traverse folder (simulated first when empty)")
    p.add_argument("--preset", default="demo", help="preset to simulate when --dataset is empty (default %(default)s)")
    p.add_argument("--max-frames", type=int, default=12, help="frames per run (default %(default)s)")
    p.add_argument("--live-every", type=int, default=1, help="frames between snapshots (default %(default)s)")
    p.add_argument("--repeats", type=int, default=3, help="plain/live pairs (default %(default)s)")
    p.add_argument("--out", default="bench_live_viewer.json", help="JSON results (default %(default)s)")
    args = p.parse_args(argv)
    data = Path(args.dataset)
    if not (data / META_FILE).is_file():
        from warpsplat.sim.simulate import simulate

        simulate(args.preset, data, seed=0, progress=True, overwrite=data.exists())
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            plain = map_once(data, Path(tmp) / f"plain{r}", args.max_frames, 0)
            live = map_once(data, Path(tmp) / f"live{r}", args.max_frames, args.live_every)
            rows.append({"repeat": r, "plain_s": plain, "live_s": live, "ratio": live / plain})
            print(f"repeat {r}: plain {plain:7.2f} s   live {live:7.2f} s   ratio {live / plain:.3f}", flush=True)
    ratio = statistics.median(row["ratio"] for row in rows)
    print(f"\n| frames | live every | repeats | median plain [s] | median live [s] | median ratio live/plain |")
    print("|---|---|---|---|---|---|")
    print(f"| {args.max_frames} | {args.live_every} | {args.repeats} | {statistics.median(r['plain_s'] for r in rows):.2f} "
          f"| {statistics.median(r['live_s'] for r in rows):.2f} | {ratio:.3f} |")
    write_results(args.out, rows=rows, median_ratio=ratio, max_frames=args.max_frames, live_every=args.live_every,
                  dataset=str(data), date=time.strftime("%Y-%m-%d %H:%M"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
