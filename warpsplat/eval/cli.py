"""``warpsplat eval RUN``: score a mapping run (3DGS and point-cloud baseline) against its data set's
ground truth; writes eval.json, figures and report.md."""

from __future__ import annotations

import time
from pathlib import Path

from ..mapping.cli import add_device_option


def add_parser(sub) -> None:
    p = sub.add_parser("eval", help="score a mapping run against the data set's ground truth",
                       description=__doc__)
    p.add_argument("run", help="a run folder written by 'warpsplat map' (or by 'warpsplat demo' under runs/)")
    p.add_argument("--dataset", default=None, help="the traverse folder (default: the one named in RUN/run.json)")
    p.add_argument("--out", default=None, help="folder for eval.json, figures/ and report.md (default: RUN)")
    add_device_option(p)
    p.add_argument("--mapped-every", type=int, default=1,
                   help="score the views of every n-th mapped frame (held-out frames: all)")
    p.add_argument("--resume", action="store_true",
                   help="keep each scored part in RUN/eval_parts/ and skip the parts already there (an evaluation "
                        "cut off part way goes on)")
    p.add_argument("--no-figures", action="store_true", help="only the scores and the tables")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args) -> int:
    from .._warp import check_device, cpu_threads
    from .evaluate import PARTS_FOLDER

    device = check_device(args.device, "--device")
    try:
        with cpu_threads(device):
            return _run(args, device)
    except KeyboardInterrupt:  # say what is kept and how to go on
        parts = Path(args.run) / PARTS_FOLDER
        raise KeyboardInterrupt(f"the parts scored so far are kept in {parts}: the same command goes on from them"
                                if args.resume else "nothing of the evaluation is kept; with --resume each scored "
                                                    f"part is kept in {parts} and a cut-off evaluation goes on") from None


def _run(args, device: str) -> int:
    from ..mapping.outputs import write_json
    from .evaluate import PARTS_FOLDER, RESULTS_FILE, evaluate, load_run, open_dataset
    from .figures import run_figures
    from .report import entry_for, write_report

    start = time.perf_counter()
    loaded = load_run(args.run, device)
    ds = open_dataset(loaded, args.dataset)
    out = Path(args.out) if args.out else loaded.run_dir
    out.mkdir(parents=True, exist_ok=True)
    parts = loaded.run_dir / PARTS_FOLDER
    results = evaluate(loaded, ds, progress=not args.no_progress, mapped_every=args.mapped_every,
                       parts_dir=parts if args.resume else None)
    write_json(out / RESULTS_FILE, results)
    entry = entry_for(results, loaded.run_dir.name)
    figures = None if args.no_figures else {entry["name"]: run_figures(loaded, ds, out / "figures")}
    report = write_report(out / "report.md", [entry], title=f"warpsplat evaluation of {loaded.run_dir}",
                          intro=f"Data set: `{ds.root}` ({len(ds)} frames, {ds.width}x{ds.height}).",
                          figures=figures)
    g, p = results["methods"]["3dgs"], results["methods"]["point_cloud"]
    print(f"3DGS: F-score {g['surface']['overall']['fscore'] * 100:.1f} %, accuracy "
          f"{g['surface']['overall']['accuracy'] * 100:.1f} cm; point cloud: F-score "
          f"{p['surface']['overall']['fscore'] * 100:.1f} %, accuracy {p['surface']['overall']['accuracy'] * 100:.1f} cm")
    print(f"scored in {time.perf_counter() - start:.1f} s -> {out / RESULTS_FILE}, report: {report}")
    return 0
