"""``warpsplat simulate``: write a synthetic lunar data set (a traverse, or the spirals set)."""

from __future__ import annotations

import argparse
import time

from .presets import PRESET_NAMES


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "simulate",
        help="simulate a synthetic lunar data set (traverse or spirals)",
        description="Render a synthetic lunar data set with ground truth (layout: docs/dataset.md).\n"
                    "Presets: tiny (64x48, 5 frames), demo (320x240, 31 frames), paper (1024x768, 241 frames,\n"
                    "for a GPU), paper-slice (the paper traverse's first 21 frames in its world, cropped to what\n"
                    "they see: a CPU job), tiny-slice (the same cut of tiny), long (64x48, 601 frames over 1200 m, ten\n"
                    "times the paper's traverse, for benchmarks/bench_long_traverse.py); how long each takes:\n"
                    "docs/quickstart.md, 'How long things take'.",
    )
    p.add_argument("--preset", choices=PRESET_NAMES, default="tiny", help="size of the data set")
    p.add_argument("--dataset", choices=("traverse", "spirals"), default="traverse",
                   help="a rover traverse with scene ground truth, or the spirals set for training")
    p.add_argument("--out", required=True, help="output folder (must be empty unless --overwrite)")
    p.add_argument("--seed", type=int, default=0, help="world and noise seed")
    p.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: cuda if available, else cpu)")
    p.add_argument("--overwrite", action="store_true", help="replace the data set in a non-empty --out folder")
    p.add_argument("--workers", type=int, default=1,
                   help="spirals only: processes that simulate scenes side by side (world, rendering, files; "
                        "the data set is the same for any number)")
    p.add_argument("--scenes", default=None, metavar="TRAIN,VAL,TEST",
                   help="spirals only: scenes per split, e.g. 24,3,3 (default: the preset's)")
    p.add_argument("--frames-per-scene", type=int, default=None,
                   help="spirals only: frames per scene (default: the preset's)")
    p.add_argument("--radius", default=None, metavar="START,END",
                   help="spirals only: the camera's distance from each scene's target at the spiral's start and end, "
                        "m (default: the preset's, 12,3.5; the whole paper traverse sees its objects from farther)")
    p.add_argument("--other-distance", default=None, metavar="LO,HI",
                   help="spirals only: how far from each scene's target the two other objects may stand, m (default: "
                        "the preset's, 4,16; the paper traverse's rover and astronaut stand beside its lander)")
    p.add_argument("--resume", action="store_true",
                   help="go on with an interrupted simulation of the same settings in --out (a traverse keeps "
                        "the frames and ground truth it wrote, a spirals set its complete scenes)")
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
    for option, field, what in (("--radius", "radius", "START,END"), ("--other-distance", "other_distance", "LO,HI")):
        given = getattr(args, field)
        if given:
            changes[field] = _two_distances(given, option, what)
    return dataclasses.replace(cfg, **changes)


def _two_distances(text: str, option: str, what: str) -> tuple:
    """``"a,b"`` as two floats (m), else a ValueError naming ``option``."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 2:
        raise ValueError(f"{option} must be two distances {what} in metres, got {text!r}")
    return values


def run(args) -> int:
    from .._warp import check_device
    from . import spirals, writer
    from .simulate import simulate

    progress_file = writer.PROGRESS_FILE if args.dataset == "traverse" else spirals.PROGRESS_FILE
    extra = {"resume": args.resume} if args.dataset == "traverse" else {"workers": args.workers,
                                                                        "resume": args.resume}
    job = simulate if args.dataset == "traverse" else spirals.simulate_spirals
    device = None if args.device is None else check_device(args.device, "--device")
    what = args.preset
    spirals_only = args.scenes or args.frames_per_scene or args.radius or args.other_distance
    if args.dataset == "spirals" and spirals_only:
        what = _spirals_config(args)
    elif spirals_only:
        raise ValueError("--scenes, --frames-per-scene, --radius, --other-distance: only for --dataset spirals")
    start = time.perf_counter()
    complete = args.resume and writer.is_complete(args.out, progress_file)  # the job returns it as it is
    try:
        root = job(what, args.out, seed=args.seed, progress=not args.no_progress, device=device,
                   overwrite=args.overwrite, **extra)
    except KeyboardInterrupt:  # say what is kept and how to go on
        raise KeyboardInterrupt(f"what was written is kept in {args.out}: the same command with --resume goes on "
                                "from it") from None
    if complete:
        print(f"{root} holds the complete {args.dataset} data set '{args.preset}' (seed {args.seed}) already: "
              "nothing to resume")
        return 0
    print(f"wrote {args.dataset} data set '{args.preset}' (seed {args.seed}) to {root} "
          f"in {time.perf_counter() - start:.1f} s")
    return 0
