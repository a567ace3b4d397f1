"""The ``warpsplat`` command line: one sub-command per job, each defined next to the code it runs.

Each module in ``SUBCOMMANDS`` exposes ``add_parser(subparsers)``, which adds its sub-command and sets
``func(args) -> int`` (the exit code) as the parser default.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
import warnings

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


_REST_ROLES = re.compile(r":[a-z]+:`~?([^`]+)`")  # :func:`x` -> x


def plain(text: str) -> str:
    """reST markup of docstrings as plain text for the terminal: ``x`` -> 'x', :func:`x` -> x."""
    return _REST_ROLES.sub(r"\1", text.replace("``", "'"))


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions as written (reST markup made plain); every option's help ends with its default
    unless it states it already (required options and positionals have none)."""

    def _format_text(self, text):
        return super()._format_text(plain(text))

    def _get_help_string(self, action):
        text = plain(action.help or "")
        if "default" in text or action.required or not action.option_strings or action.default is argparse.SUPPRESS:
            return text
        if isinstance(action, argparse._StoreTrueAction):
            return f"{text} (default: off)"
        return f"{text} (default: %(default)s)"


class Parser(argparse.ArgumentParser):
    """The parser of every sub-command: :class:`HelpFormatter` unless told otherwise."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="warpsplat",
        description="Real-time semantic 3D Gaussian Splatting mapping for planetary rovers.",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"warpsplat {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for name in SUBCOMMANDS:
        importlib.import_module(name).add_parser(sub)
    return parser


def _format_warning(message, category, filename, lineno, line=None) -> str:
    """Warnings as one line for a person: ``warning: <message>`` (a recorder, as in tests, still sees them)."""
    return f"warning: {message}\n"


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # the command line, for records (model cards)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        with warnings.catch_warnings():
            warnings.formatwarning = _format_warning
            return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (ValueError, TypeError, FileNotFoundError) as exc:
        print(f"warpsplat {args.command}: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
