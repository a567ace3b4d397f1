"""The demo traverse's results table (docs/results.md, once the README's), from the report's own code:
``python benchmarks/readme_results.py RUNS/demo/ablation.json`` keeps what the report's summary table reads of each run of a ``warpsplat demo``
(in ``benchmarks/demo_summary.json``, with the date, machine, commit and the demo's settings) and writes
that table, for the runs with ground-truth labels, between the page's ``results-table`` markers.
``tests/test_readme_figures.py`` checks that the page's table is what the report's code makes of that
JSON, that those settings are the demo's of today, and (one cell, mapped again) that today's code still gives those numbers."""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import time
from pathlib import Path

from warpsplat.demo import SETTINGS_FILE
from warpsplat.eval.report import summary_table

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "results.md"  # the page that holds the table
SUMMARY = ROOT / "benchmarks" / "demo_summary.json"
START, END = "<!-- results-table: start (benchmarks/readme_results.py) -->", "<!-- results-table: end -->"
# what summary_table reads of a method's results
METHOD_KEYS = ("surface", "lac", "semantics_3d", "views", "count", "memory", "views_per_second")
VIEW_KEYS = ("frames", "segmentation", "depth")


def slim(entry: dict) -> dict:
    """An ablation entry with only what the summary table reads (the surface's overall scores, the views' means)."""
    kept = {k: entry[k] for k in ("name", "cell", "available", "reason") if k in entry}
    if entry.get("available"):
        methods = {}
        for name, r in entry["results"]["methods"].items():
            m = {k: r[k] for k in METHOD_KEYS if k in r}
            m["surface"] = {"overall": r["surface"]["overall"]}
            m["memory"] = {"total_bytes": r["memory"].get("total_bytes")}
            m["views"] = {s: {k: v[k] for k in VIEW_KEYS if k in v} for s, v in r["views"].items() if v}
            methods[name] = m
        kept["results"] = {"methods": methods}
    return kept


def readme_entries(summary: dict) -> list[dict]:
    """The runs the table shows: those mapped with the ground-truth labels."""
    return [e for e in summary["entries"] if e.get("available") and e["cell"].get("semantic_source") == "gt"]


def readme_table(summary: dict) -> str:
    return summary_table(readme_entries(summary))


def readme_block(text: str) -> str:
    """The page's text between the markers (stripped)."""
    return text.split(START, 1)[1].split(END, 1)[0].strip()


def _commit() -> str:
    """The commit of the checkout writing the table (the code of the demo run it cites, when that ran from
    the same checkout), with '+changes' when its package or kernels differ from it; 'unknown' without git."""
    git = ["git", "-C", str(ROOT)]
    head = subprocess.run(git + ["rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    if head.returncode != 0:
        return "unknown"
    changes = subprocess.run(git + ["status", "--porcelain", "--", "warpsplat", "kernels"], capture_output=True,
                             text=True).stdout.strip()
    return head.stdout.strip() + ("+changes" if changes else "")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("ablation", help="ablation.json of a 'warpsplat demo' output folder")
    p.add_argument("--machine", default=f"{platform.machine()}, {__import__('os').cpu_count()} cores",
                   help="the machine it ran on, in words (default: %(default)s)")
    args = p.parse_args()
    ablation_path = Path(args.ablation)
    ablation = json.loads(ablation_path.read_text())
    settings = json.loads((ablation_path.parent / SETTINGS_FILE).read_text())
    summary = {"source": str(args.ablation), "date": time.strftime("%Y-%m-%d"), "machine": args.machine,
               "commit": _commit(), "settings": settings, "entries": [slim(e) for e in ablation["cells"]]}
    SUMMARY.write_text(json.dumps(summary, indent=1) + "\n")
    text = PAGE.read_text()
    head, rest = text.split(START, 1)
    PAGE.write_text(f"{head}{START}\n{readme_table(summary)}\n{END}{rest.split(END, 1)[1]}")
    print(readme_table(summary))
    print(f"wrote {SUMMARY} and the table in {PAGE}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
