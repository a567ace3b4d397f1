"""``warpsplat map DATASET --out RUN``: map a traverse with the 3DGS mapper and the point-cloud baseline."""

from __future__ import annotations

import argparse
import dataclasses

from ..perception.depth import depth_source
from ..perception.semantics import SEMANTIC_SOURCES, check_semantic_source
from .config import MapperConfig


def default_device() -> str:
    import torch

    return "cuda" if torch.cuda.is_available() else "cpu"


def add_mapper_options(p: argparse.ArgumentParser) -> None:
    """The mapper settings a user changes most, shared by ``map`` and ``demo``."""
    d = MapperConfig()
    p.add_argument("--mode", choices=("sync", "background"), default=d.mode,
                   help="optimise after each frame (sync, deterministic) or in a background thread")
    p.add_argument("--voxel-size", type=float, default=d.voxel_size, help="m (default %(default)s)")
    p.add_argument("--iterations-per-frame", type=int, default=d.iterations_per_frame)
    p.add_argument("--final-iterations", type=int, default=d.final_iterations)
    p.add_argument("--max-depth", type=float, default=d.max_depth, help="mapping range, m (default %(default)s)")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--device", default=None, help="cpu or cuda[:N] (default: cuda if available)")


def config_from_args(args) -> MapperConfig:
    return dataclasses.replace(MapperConfig(), mode=args.mode, voxel_size=args.voxel_size,
                               iterations_per_frame=args.iterations_per_frame,
                               final_iterations=args.final_iterations, max_depth=args.max_depth, seed=args.seed)


def add_parser(sub) -> None:
    p = sub.add_parser("map", help="map a traverse data set (3DGS and point-cloud baseline)",
                       description=__doc__.splitlines()[0])
    p.add_argument("dataset", help="a traverse folder written by 'warpsplat simulate'")
    p.add_argument("--out", required=True, help="run folder for the map, renders, logs and checkpoint")
    p.add_argument("--depth", type=depth_source, default="gt",
                   help="depth source: gt, sgbm, bm, raft, raft:MODEL_DIR, mono:small or mono:MODEL_DIR (default: gt)")
    p.add_argument("--semantics", type=check_semantic_source, default="gt", metavar="SOURCE",
                   help=f"semantic source: one of {', '.join(sorted(SEMANTIC_SOURCES))}, or model:DIR for a "
                        "segmentation model directory (default: gt)")
    p.add_argument("--resume", action="store_true", help="continue from RUN/checkpoint.pt if it exists")
    p.add_argument("--checkpoint-every", type=int, default=5, help="frames between checkpoints")
    p.add_argument("--holdout-every", type=int, default=0, help="hold out every n-th frame for evaluation")
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_mapper_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from .run import RunOptions, run_mapping

    opts = RunOptions(depth_source=args.depth, semantic_source=args.semantics,
                      device=args.device or default_device(), resume=args.resume,
                      checkpoint_every=args.checkpoint_every, holdout_every=args.holdout_every,
                      max_frames=args.max_frames, progress=not args.no_progress, config=config_from_args(args))
    summary = run_mapping(args.dataset, args.out, opts)
    print(f"mapped {summary['frames_mapped']} frames: {summary['gaussians']} Gaussians "
          f"({summary['baseline_points']} baseline points) in {summary['total_seconds']:.1f} s -> {args.out}")
    return 0
