"""``warpsplat simulate``: write a synthetic lunar data set (a traverse, or the spirals set)."""

from __future__ import annotations

import argparse
import time

from .presets import PRESET_NAMES


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "simulate",
        help="simulate a synthetic lunar data set (traverse or spirals)",
        description="Render a synthetic lunar data set with ground truth (see docs/dataset.md). Presets: "
                    "tiny (seconds on a CPU), demo (about a minute on a 2-core CPU), paper (120 m at 1024x768, "
                    "for a GPU).",
    )
    p.add_argument("--preset", choices=PRESET_NAMES, default="tiny", help="size of the data set (default: tiny)")
    p.add_argument("--dataset", choices=("traverse", "spirals"), default="traverse",
                   help="a rover traverse with scene ground truth, or the spirals set for training (default: traverse)")
    p.add_argument("--out", required=True, help="output folder (must be empty unless --overwrite)")
    p.add_argument("--seed", type=int, default=0, help="world and noise seed (default: 0)")
    p.add_argument("--device", default=None, help="Warp device, e.g. cpu or cuda:0 (default: cuda:0 if available)")
    p.add_argument("--overwrite", action="store_true", help="replace the data set in a non-empty --out folder")
    p.add_argument("--workers", type=int, default=1,
                   help="spirals only: processes that simulate scenes side by side (world, rendering, files; "
                        "the data set is the same for any number; default: 1)")
    p.add_argument("--scenes", default=None, metavar="TRAIN,VAL,TEST",
                   help="spirals only: scenes per split instead of the preset's (e.g. 24,3,3)")
    p.add_argument("--frames-per-scene", type=int, default=None,
                   help="spirals only: frames per scene instead of the preset's")
    p.add_argument("--resume", action="store_true",
                   help="spirals only: go on with an interrupted set in --out (complete scenes are kept)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)
    return p


def _spirals_config(args):
    """The preset's spirals configuration with the scene counts / frames per scene given."""
    import dataclasses

    from .presets import spirals_preset

    cfg = spirals_preset(args.preset)
    changes = {}
    if args.scenes:
        try:
            changes["scenes"] = tuple(int(v) for v in args.scenes.split(","))
        except ValueError:
            raise ValueError(f"scenes must be three counts TRAIN,VAL,TEST, got {args.scenes!r}") from None
    if args.frames_per_scene:
        changes["frames_per_scene"] = args.frames_per_scene
    return dataclasses.replace(cfg, **changes)


def run(args) -> int:
    from .simulate import simulate
    from .spirals import simulate_spirals

    extra = {} if args.dataset == "traverse" else {"workers": args.workers, "resume": args.resume}
    job = simulate if args.dataset == "traverse" else simulate_spirals
    what = args.preset
    if args.dataset == "spirals" and (args.scenes or args.frames_per_scene):
        what = _spirals_config(args)
    elif args.scenes or args.frames_per_scene:
        raise ValueError("scenes / frames_per_scene: only for --dataset spirals")
    start = time.perf_counter()
    root = job(what, args.out, seed=args.seed, progress=not args.no_progress, device=args.device,
               overwrite=args.overwrite, **extra)
    print(f"wrote {args.dataset} data set '{args.preset}' (seed {args.seed}) to {root} "
          f"in {time.perf_counter() - start:.1f} s")
    return 0
