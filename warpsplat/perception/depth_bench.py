"""``warpsplat bench-depth DATA --methods bm sgbm raft mono:small``: the seed paper's Table 2 on a
traverse or a spirals split: parameters, MAE, AbsRel, delta < 1.25, coverage and frames/s at the
data's resolution on the named device, ground truth up to 20 m (:mod:`warpsplat.eval.depth_metrics`).

``delta1`` is over the pixels a method gives a value; ``delta1_all`` counts every valid ground-truth
pixel, a pixel with no estimate as a miss (``delta1 x coverage``). Frames/s is the wall time of the
estimator call (including the host copies and, for ``mono``, the keypoint fit), after one untimed
warm-up frame; CUDA is synchronised around each call.
"""

from __future__ import annotations

import json
import time
import warnings
from pathlib import Path

from ..cli import argument_type
from ..constants import DEPTH_EVAL_MAX_RANGE
from .source_names import depth_source, depth_source_names

LEARNED = ("raft", "mono")  # estimator kinds that take a device


def open_frames(data, split: str = "test"):
    """A traverse folder, or the ``split`` of a spirals set, as a sequence of frames."""
    from ..dataset import META_FILE, SPIRALS_FORMAT, SpiralsDataset, TraverseDataset

    root = Path(data)
    meta = root / META_FILE
    if not meta.is_file():
        raise FileNotFoundError(f"data {root}: no {META_FILE} (not a traverse or spirals folder)")
    if json.loads(meta.read_text()).get("format") == SPIRALS_FORMAT:
        return SpiralsDataset(root, split)
    return TraverseDataset(root)


def estimator_for(name: str, device: str):
    from .depth import make_depth_estimator

    options = {"device": device} if name.partition(":")[0] in LEARNED else {}
    return make_depth_estimator(name, **options)


def bench_method(name: str, frames, device: str, max_range: float = DEPTH_EVAL_MAX_RANGE, progress: bool = True) -> dict:
    """Scores and speed of one depth source over ``frames``."""
    from tqdm import tqdm

    from ..eval.depth_metrics import DepthAccumulator, FpsTimer

    est = estimator_for(name, device)
    timer, acc = FpsTimer(device), DepthAccumulator(max_range)
    with warnings.catch_warnings(record=True):  # warm-up (kernels, caches), not timed or counted
        warnings.simplefilter("always")
        est(frames[0])
    if hasattr(est, "reset"):
        est.reset()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for i in tqdm(range(len(frames)), desc=name, unit="frame", disable=not progress):
            f = frames[i]
            with timer.measure():
                pred = est(f)
            acc.update(pred, f.depth)
        failures = sum(1 for w in caught if issubclass(w.category, RuntimeWarning))
    s = acc.compute().as_dict()
    params = est.num_parameters() if hasattr(est, "num_parameters") else 0
    return {"method": name, "parameters": params, **s, "delta1_all": s["delta1"] * s["coverage"],
            "fps": timer.fps, "frames": len(frames), "warnings": failures}


def markdown(rows: list, title: str) -> str:
    head = "| method | params | MAE [m] | AbsRel | δ<1.25 (scored) | δ<1.25 (all valid) | coverage | FPS |"
    lines = [f"### {title}", "", head, "|" + " --- |" * 8]
    for r in rows:
        p = f"{r['parameters'] / 1e6:.2f} M" if r["parameters"] else "-"
        lines.append(f"| {r['method']} | {p} | {r['mae']:.3f} | {r['abs_rel']:.3f} | {r['delta1']:.3f} | "
                     f"{r['delta1_all']:.3f} | {r['coverage']:.3f} | {r['fps']:.1f} |")
    return "\n".join(lines) + "\n"


def bench_depth(data, methods: list, out, device: str = "cpu", split: str = "test", max_frames: int | None = None,
                max_range: float = DEPTH_EVAL_MAX_RANGE, progress: bool = True) -> dict:
    """Run every method on the frames of ``data``; write ``OUT.json`` and ``OUT.md``; return the results."""
    from ..dataset import SpiralsDataset

    for m in methods:
        depth_source(m)
    frames = open_frames(data, split)
    if max_frames is not None:
        frames = frames[:max_frames]
    if len(frames) == 0:
        raise ValueError(f"data {data}: no frames")
    rows = [bench_method(m, frames, device, max_range, progress) for m in methods]
    f0 = frames[0]
    title = (f"Depth on `{data}` ({'split ' + split if isinstance(frames, SpiralsDataset) else 'traverse'}, "
             f"{len(frames)} frames, {f0.width}x{f0.height}, up to {max_range:g} m, {device})")
    from ..benchmarking import environment

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    results = {"meta": environment(device=device, data=str(data), split=split, width=f0.width, height=f0.height,
                                   max_range=max_range, date_time=time.strftime("%Y-%m-%d %H:%M")), "rows": rows}
    out.with_suffix(".json").write_text(json.dumps(results, indent=2))
    out.with_suffix(".md").write_text(markdown(rows, title))
    return results


def add_parser(sub) -> None:
    p = sub.add_parser("bench-depth", help="score and time depth estimators (the paper's Table 2)",
                       description=__doc__)
    p.add_argument("data", help="a traverse folder or a spirals set")
    p.add_argument("--methods", nargs="+", type=argument_type(depth_source), default=["bm", "sgbm", "raft"],
                   help=f"depth sources: {', '.join(depth_source_names())}")
    p.add_argument("--out", default="depth_bench", help="writes OUT.json and OUT.md (default: %(default)s)")
    p.add_argument("--split", choices=("train", "val", "test"), default="test", help="spirals split (default: %(default)s)")
    p.add_argument("--max-frames", type=int, default=None, help="score only the first N frames (default: all)")
    p.add_argument("--max-range", type=float, default=DEPTH_EVAL_MAX_RANGE, help="m (default: %(default)s)")
    p.add_argument("--device", default=None, help="cpu or cuda[:N] (default: cuda if available)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..mapping.cli import default_device

    device = args.device or default_device()
    results = bench_depth(args.data, args.methods, args.out, device, args.split, args.max_frames, args.max_range,
                          not args.no_progress)
    print(Path(args.out).with_suffix(".md").read_text())
    print(f"wrote {Path(args.out).with_suffix('.json')}")
    return 0 if results["rows"] else 1
