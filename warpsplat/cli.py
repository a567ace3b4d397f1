"""The ``warpsplat`` command line: one sub-command per job, each defined next to the code it runs.

Each module in ``SUBCOMMANDS`` exposes ``add_parser(subparsers)``, which adds its sub-command and sets
``func(args) -> int`` (the exit code) as the parser default.
"""

from __future__ import annotations

import argparse
import importlib
import sys

SUBCOMMANDS = (
    "warpsplat.demo",
    "warpsplat.eval.cli",
    "warpsplat.mapping.cli",
    "warpsplat.perception.segmentation.cli",
    "warpsplat.sim.cli",
    "warpsplat.perception.depth_data",
    "warpsplat.perception.raft_stereo.cli",
    "warpsplat.perception.mono.cli",
    "warpsplat.perception.depth_bench",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="warpsplat",
        description="Real-time semantic 3D Gaussian Splatting mapping for planetary rovers.",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"warpsplat {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        importlib.import_module(name).add_parser(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # the command line, for records (model cards)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (ValueError, TypeError, FileNotFoundError) as exc:
        print(f"warpsplat {args.command}: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
