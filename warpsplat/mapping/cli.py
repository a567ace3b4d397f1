"""``warpsplat map DATASET --out RUN``: map a traverse with the 3DGS mapper and the point-cloud baseline.

RUN must be empty or new, unless --resume (continue from its checkpoint) or --overwrite (replace the
run in it). A damaged frame (unreadable or wrong-shape file) is skipped with a warning naming the
file and counted in RUN/run.json; --strict stops at the first one instead (exit code 1, the last
checkpoint kept).
"""

from __future__ import annotations

import argparse
import dataclasses
import warnings

from ..cli import argument_type
from ..constants import PREFETCH_FRAMES
from ..perception.source_names import check_semantic_source, depth_source, semantic_source_names
from .config import MapperConfig


def default_device() -> str:
    """``cuda`` when a CUDA device is usable, else ``cpu``."""
    from .._warp import default_device as best

    return best()


def add_mapper_options(p: argparse.ArgumentParser) -> None:
    """The mapper settings a user changes most, shared by ``map`` and ``demo``."""
    d = MapperConfig()
    p.add_argument("--mode", choices=("sync", "background"), default=d.mode,
                   help="optimise after each frame (sync, deterministic) or in a background thread")
    p.add_argument("--voxel-size", type=float, default=d.voxel_size,
                   help="m; one new Gaussian (and baseline point) per voxel never seen before")
    p.add_argument("--iterations-per-frame", type=int, default=d.iterations_per_frame,
                   help="optimiser iterations after each frame (sync mode)")
    p.add_argument("--final-iterations", type=int, default=d.final_iterations,
                   help="optimiser iterations after the last frame")
    p.add_argument("--max-depth", type=float, default=d.max_depth, help="mapping range, m")
    p.add_argument("--seed", type=int, default=d.seed, help="seed of the keyframe sampling")
    p.add_argument("--active-region", action="store_true", default=d.active_region,
                   help="each optimiser iteration works on the Gaussians within reach of its keyframes only "
                        "(long traverses: its cost stays flat as the map grows)")
    add_device_option(p)


def add_device_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: cuda if available, else cpu)")


def config_from_args(args) -> MapperConfig:
    """The mapper settings of the command line; a bad value is a ``ValueError`` naming its option."""
    from .run import CONFIG_OPTIONS

    try:
        return dataclasses.replace(MapperConfig(), mode=args.mode, voxel_size=args.voxel_size,
                                   iterations_per_frame=args.iterations_per_frame,
                                   final_iterations=args.final_iterations, max_depth=args.max_depth, seed=args.seed,
                                   active_region=args.active_region)
    except ValueError as exc:  # "MapperConfig.voxel_size must be ..." -> "--voxel-size must be ..."
        text = str(exc)
        for name, option in CONFIG_OPTIONS.items():
            text = text.replace(f"MapperConfig.{name} ", f"{option} ")
        raise ValueError(text) from None


def add_parser(sub) -> None:
    p = sub.add_parser("map", help="map a traverse data set (3DGS and point-cloud baseline)", description=__doc__)
    p.add_argument("dataset", help="a traverse folder written by 'warpsplat simulate'")
    p.add_argument("--out", required=True, help="run folder for the map, renders, logs and checkpoint")
    p.add_argument("--depth", type=argument_type(depth_source), default="gt",
                   help="depth source: gt, sgbm, bm, raft, raft:MODEL_DIR, mono:small or mono:MODEL_DIR")
    p.add_argument("--semantics", type=argument_type(check_semantic_source), default="gt", metavar="SOURCE",
                   help=f"semantic source: one of {', '.join(semantic_source_names())}, or model:DIR for a "
                        "segmentation model directory")
    again = p.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true", help="continue the run in RUN from its checkpoint.pt")
    again.add_argument("--overwrite", action="store_true", help="replace the run in a non-empty RUN folder")
    p.add_argument("--strict", action="store_true",
                   help="stop at the first damaged frame (exit code 1) instead of skipping it")
    p.add_argument("--checkpoint-every", type=int, default=5, help="frames between checkpoints (0: only at the end)")
    p.add_argument("--holdout-every", type=int, default=0,
                   help="hold out every n-th frame (not mapped) for evaluation as a novel view; 0: none")
    p.add_argument("--max-frames", type=int, default=None, help="map only the first n frames (default: all)")
    p.add_argument("--live-every", type=int, default=0, metavar="N",
                   help="write RUN/live.npz every N frames for 'warpsplat view RUN --live' (default %(default)s: off)")
    p.add_argument("--prefetch", type=int, default=None, metavar="N",
                   help="background threads that read the next frames and compute their depth and semantics side "
                        "by side while the mapper works, up to N + 1 frames ahead (the map is the same; default: "
                        f"{PREFETCH_FRAMES} on a GPU, 0 on the CPU, where both share the cores; 0: one after the other)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_mapper_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from .._warp import check_device
    from .run import MappingInterrupted, RunOptions, frames, run_mapping

    device = check_device(args.device, "--device")
    for option, value in (("--checkpoint-every", args.checkpoint_every), ("--live-every", args.live_every),
                          ("--prefetch", args.prefetch)):
        if value is not None and value < 0:
            raise ValueError(f"{option} must be >= 0 (0: off), got {value}")
    opts = RunOptions(depth_source=args.depth, semantic_source=args.semantics, device=device, resume=args.resume,
                      overwrite=args.overwrite, strict=args.strict, checkpoint_every=args.checkpoint_every,
                      holdout_every=args.holdout_every, max_frames=args.max_frames, progress=not args.no_progress,
                      config=config_from_args(args), live_every=args.live_every,
                      prefetch=args.prefetch)
    try:
        summary = run_mapping(args.dataset, args.out, opts)
    except MappingInterrupted as exc:
        then = "continues from it" if exc.has_checkpoint else "starts the run again"
        raise KeyboardInterrupt(f"{exc}; the same command with --resume {then}") from None
    skipped = summary["skipped_frames"]
    if summary["gaussians"] == 0:
        warnings.warn(f"{args.out}: the map is empty: no frame gave a depth within --max-depth "
                      f"{args.max_depth:g} m of its camera", stacklevel=1)
    done = "kept the finished run of" if summary["kept"] else "mapped"
    took = "mapped earlier in" if summary["kept"] else "in"
    print(f"{done} {frames(summary['frames_mapped'])}: {summary['gaussians']:,} Gaussians "
          f"({summary['baseline_points']:,} baseline points) {took} {summary['total_seconds']:.1f} s -> {args.out}"
          + (f"; skipped {len(skipped)} damaged frame(s), listed in run.json" if skipped else ""))
    return 0
