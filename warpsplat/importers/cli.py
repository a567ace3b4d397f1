"""``warpsplat import SOURCE --out DATA --format rosbag|kitti|tum``: a real recording as a warpsplat data set.

The data set holds what the recording has: left images and poses always, right images for a stereo
pair, depth for an RGB-D camera (TUM), never labels or scene ground truth; map it with --depth sgbm
(stereo) or --depth gt (RGB-D) and --semantics manet. Poses become camera-to-world of the left camera
(OpenCV axes) in a z-up world; intrinsics move to warpsplat's pixel centres (+0.5 px). DATA is written
in a temporary folder beside it and moved into place at the end: a failed import leaves nothing.
"""

from __future__ import annotations

import importlib
import time
from pathlib import Path

from . import FORMATS
from .options import ADD_OPTIONS, OPTIONS

SHARED_OPTIONS = ("fx", "fy", "cx", "cy")


def _module(fmt: str):
    return importlib.import_module(FORMATS[fmt])


def add_parser(sub) -> None:
    p = sub.add_parser("import", help="import a ROS bag, KITTI-style or TUM RGB-D recording as a data set",
                       description=__doc__)
    p.add_argument("source", help="a ROS 1 .bag file, a ROS 2 bag folder, or a KITTI / TUM folder")
    p.add_argument("--out", required=True, help="the data set folder to write (new or empty unless --overwrite)")
    p.add_argument("--format", required=True, choices=sorted(FORMATS), help="the recording's format")
    p.add_argument("--every", type=int, default=1, metavar="N", help="keep every N-th frame")
    p.add_argument("--max-frames", type=int, default=None, metavar="N", help="keep at most N frames (default: all)")
    p.add_argument("--overwrite", action="store_true", help="replace the data set in a non-empty --out folder")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    g = p.add_argument_group("camera (rosbag without camera_info, tum without --tum-camera)",
                             "In the source's convention: pixel centres at integers, as in OpenCV.")
    for name in SHARED_OPTIONS:
        g.add_argument(f"--{name}", type=float, default=None, help=f"{name} in pixels (default: none)")
    for fmt in FORMATS:
        ADD_OPTIONS[fmt](p)
    p.set_defaults(func=run, defaults={a.dest: a.default for a in p._actions})


def _check_options(args, parser_defaults: dict) -> None:
    """An option of another format than --format is a mistake: say so."""
    for fmt in FORMATS:
        if fmt == args.format:
            continue
        for name in OPTIONS[fmt]:
            if name in OPTIONS[args.format]:
                continue
            if getattr(args, name) != parser_defaults.get(name):
                raise ValueError(f"--{name.replace('_', '-')}: an option of --format {fmt}, not {args.format}")
    if args.format == "kitti" and any(getattr(args, n) is not None for n in SHARED_OPTIONS):
        raise ValueError("--fx: a KITTI folder's camera comes from its calib.txt")


def run(args) -> int:
    from .writer import check_out, write_recording

    if not Path(args.source).exists():  # first: the other options are moot without it
        raise FileNotFoundError(f"{args.source}: no such file or folder")
    _check_options(args, args.defaults)
    if args.every < 1:
        raise ValueError(f"--every: must be >= 1, got {args.every}")
    if args.max_frames is not None and args.max_frames < 1:
        raise ValueError(f"--max-frames: must be >= 1, got {args.max_frames}")
    source, start = Path(args.source), time.perf_counter()
    check_out(args.out, args.overwrite)  # before reading a large recording
    rec = _module(args.format).open_recording(source, args)
    names = ("every", "max_frames") + (() if args.format == "kitti" else SHARED_OPTIONS) + OPTIONS[args.format]
    options = {k: getattr(args, k) for k in names}
    out = write_recording(rec, args.out, {"path": str(source.resolve()), "format": args.format, "options": options},
                          args.every, args.max_frames, args.overwrite, progress=not args.no_progress)
    kinds = "stereo pairs" if rec.baseline is not None else "images"
    print(f"imported {len(rec.select(args.every, args.max_frames))} {kinds}"
          + (" with depth" if rec.has_depth else "") + f" of {len(rec)} usable from {source} "
          f"in {time.perf_counter() - start:.1f} s -> {out}")
    return 0
