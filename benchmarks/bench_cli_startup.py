"""Startup of the command line: median wall time and peak memory of ``warpsplat --help``, ``--version``, a
command's help and usage errors, each in a fresh process (``python -m warpsplat``), against the 1 s
target of issue 33; and, for scale, of importing the libraries a command loads once it runs.

    python benchmarks/bench_cli_startup.py --repeats 7 --out bench_cli_startup.json

Commands run in turn, ``--repeats`` times each, after one untimed run of each (the file cache); on a
loaded machine the times grow with the load (the table says the load average).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

TARGET_SECONDS = 1.0  # issue 33: --help, --version and a usage error
COMMANDS = {  # row -> arguments of python
    "warpsplat --help": ["-m", "warpsplat", "--help"],
    "warpsplat --version": ["-m", "warpsplat", "--version"],
    "warpsplat map --help": ["-m", "warpsplat", "map", "--help"],
    "warpsplat map (usage error)": ["-m", "warpsplat", "map"],
    "warpsplat map D --out R --bogus": ["-m", "warpsplat", "map", "D", "--out", "R", "--bogus"],
    "warpsplat bogus (usage error)": ["-m", "warpsplat", "bogus"],
}
REFERENCE = {"import torch, warp, cv2 (a running command)": ["-c", "import torch, warp, cv2"]}


def run_once(args: list) -> tuple[float, float, int]:
    """Wall seconds, peak resident MB and exit code of ``python ARGS`` in a fresh process."""
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    return wall, usage.ru_maxrss / 1024, proc.returncode


def measure(rows: dict, repeats: int) -> dict:
    """``{row: {"median_s", "min_s", "max_s", "peak_mb", "exit_code"}}``, the rows interleaved."""
    for args in rows.values():
        run_once(args)  # untimed: the file cache
    samples = {name: [] for name in rows}
    for _ in range(repeats):
        for name, args in rows.items():
            samples[name].append(run_once(args))
    return {name: {"median_s": statistics.median(s[0] for s in runs), "min_s": min(s[0] for s in runs),
                   "max_s": max(s[0] for s in runs), "peak_mb": max(s[1] for s in runs), "exit_code": runs[-1][2]}
            for name, runs in samples.items()}


def table(results: dict) -> str:
    lines = [f"| command | median [s] | min-max [s] | peak [MB] | exit | under {TARGET_SECONDS:g} s |",
             "| --- | ---: | ---: | ---: | ---: | --- |"]
    for name, r in results.items():
        target = ("yes" if r["median_s"] < TARGET_SECONDS else "NO") if name in COMMANDS else "(reference)"
        lines.append(f"| `{name}` | {r['median_s']:.2f} | {r['min_s']:.2f}-{r['max_s']:.2f} | {r['peak_mb']:.0f} | "
                     f"{r['exit_code']} | {target} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="timed runs of each command (default: %(default)s)")
    ap.add_argument("--no-reference", action="store_true", help="leave out the import of torch, Warp and OpenCV")
    ap.add_argument("--out", default="bench_cli_startup.json", help="JSON output path (default: %(default)s)")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error(f"--repeats must be >= 1, got {args.repeats}")
    rows = COMMANDS if args.no_reference else {**COMMANDS, **REFERENCE}
    load = os.getloadavg()[0]
    results = measure(rows, args.repeats)
    print(f"CLI startup, median of {args.repeats} fresh processes (load average {load:.2f}, "
          f"{os.cpu_count()} cores)\n")
    print(table(results))
    failed = [name for name in COMMANDS if results[name]["median_s"] >= TARGET_SECONDS]
    from warpsplat.benchmarking import write_results  # (imports torch: after the timings)

    write_results(args.out, repeats=args.repeats, load_average=load, target_seconds=TARGET_SECONDS, results=results)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
