"""Map geometry against the point cloud: map one traverse with variants of the mapper settings, score
each (surface of the Gaussian means, held-out views) beside the point-cloud baseline, print a table
and write JSON. Resumable: a variant whose ``eval.json`` exists is not run again.

    python benchmarks/geometry_sweep.py DATA --out runs/sweep --depth sgbm --base demo \
        --variant base --variant center:depth_mode=center,normal_offset=0 --variant lr:lr.means=3e-4

A variant is ``NAME`` or ``NAME:field=value,...`` (nested fields as ``lr.means``, ``loss.depth_weight``);
``--base`` is ``demo`` (``warpsplat demo``'s settings) or ``cli`` (``warpsplat map``'s defaults).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from warpsplat.demo import demo_config
from warpsplat.eval.evaluate import evaluate_run
from warpsplat.mapping.config import MapperConfig
from warpsplat.mapping.run import RunOptions, run_mapping

COLUMNS = ("accuracy", "precision", "recall", "fscore", "height_error")


def _value(text: str):
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_variant(spec: str) -> tuple[str, dict]:
    """``NAME:a=1,lr.means=2e-4`` -> ``("NAME", {"a": 1, "lr": {"means": 2e-4}})``."""
    name, _, body = spec.partition(":")
    overrides: dict = {}
    for item in filter(None, body.split(",")):
        key, eq, val = item.partition("=")
        if not eq:
            raise ValueError(f"variant {spec!r}: {item!r} is not field=value")
        head, _, sub = key.partition(".")
        if sub:
            overrides.setdefault(head, {})[sub] = _value(val)
        else:
            overrides[head] = _value(val)
    return name, overrides


def make_config(base: str, overrides: dict) -> MapperConfig:
    config = demo_config() if base == "demo" else MapperConfig()
    d = config.to_dict()
    for key, val in overrides.items():
        if isinstance(val, dict):
            d[key] = {**d[key], **val}
        else:
            d[key] = val
    return MapperConfig.from_dict(d)


def row_of(results: dict, method: str) -> dict:
    m = results["methods"][method]
    held = m["views"].get("held_out")
    if not held or not held["frames"]:  # nothing held out: the mapped views
        held = m["views"]["mapped"]
    row = {k: m["surface"]["overall"][k] for k in COLUMNS}
    row.update(count=m["count"], view_depth_mae=held["depth"].get("mae"),
               view_miou=held["segmentation"]["mean_iou"])
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", help="a traverse folder written by 'warpsplat simulate'")
    ap.add_argument("--out", required=True, help="sweep folder (one run folder per variant)")
    ap.add_argument("--depth", default="gt", help="depth source (default gt)")
    ap.add_argument("--base", choices=("demo", "cli"), default="demo", help="base settings (default demo)")
    ap.add_argument("--holdout-every", type=int, default=5, help="hold out every n-th frame (default 5)")
    ap.add_argument("--max-frames", type=int, default=None, help="map only the first n frames (default all)")
    ap.add_argument("--variant", action="append", default=None, help="NAME[:field=value,...] (default: base)")
    ap.add_argument("--mapped-every", type=int, default=2, help="score every n-th mapped view (default 2)")
    ap.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    table = {}
    for spec in args.variant or ["base"]:
        name, overrides = parse_variant(spec)
        run_dir = out / name
        results_file = run_dir / "eval.json"
        if not results_file.is_file():
            opts = RunOptions(depth_source=args.depth, device=args.device, holdout_every=args.holdout_every,
                              max_frames=args.max_frames, progress=False, config=make_config(args.base, overrides))
            run_mapping(args.dataset, run_dir, opts)
            evaluate_run(run_dir, device=args.device, mapped_every=args.mapped_every)
        results = json.loads(results_file.read_text())
        table[name] = {"overrides": overrides, "3dgs": row_of(results, "3dgs"),
                       "point_cloud": row_of(results, "point_cloud")}
        print(f"{name:>14} {args.depth:>5} " + format_row(table[name]["3dgs"]), flush=True)
    pc = next(iter(table.values()))["point_cloud"]
    print(f"{'point cloud':>14} {args.depth:>5} " + format_row(pc))
    (out / "sweep.json").write_text(json.dumps(table, indent=1))
    return 0


def format_row(r: dict) -> str:
    return (f"acc {100 * r['accuracy']:.2f} cm  prec {100 * r['precision']:.1f}%  rec {100 * r['recall']:.1f}%  "
            f"F {100 * r['fscore']:.1f}%  h {100 * r['height_error']:.2f} cm  view MAE {r['view_depth_mae']:.3f} m  "
            f"mIoU {r['view_miou']:.3f}  n {r['count']}")


if __name__ == "__main__":
    sys.exit(main())
