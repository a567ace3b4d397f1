"""The ``warpsplat`` command line: one sub-command per job, each defined next to the code it runs.

Each module in ``SUBCOMMANDS`` exposes ``add_parser(subparsers)``, which adds its sub-commands and sets
``func(args) -> int`` (the exit code) as each parser's default. These modules import no torch, Warp,
OpenCV or SciPy (tests/test_cli_startup.py): a command imports what it needs when it runs, so the
help, ``--version`` and a usage error take a fraction of a second (benchmarks/bench_cli_startup.py).
A command line that names a command imports only that command's module.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
import textwrap
import warnings
from typing import Optional

SUBCOMMANDS = {  # command -> the module that adds it (in the order of the top-level help)
    "demo": "warpsplat.demo",
    "eval": "warpsplat.eval.cli",
    "map": "warpsplat.mapping.cli",
    "train-seg": "warpsplat.perception.segmentation.cli",
    "train-seg-zoo": "warpsplat.perception.segmentation.cli",
    "bench-seg": "warpsplat.perception.segmentation.cli",
    "export": "warpsplat.products.cli",
    "simulate": "warpsplat.sim.cli",
    "import": "warpsplat.importers.cli",
    "make-depth-data": "warpsplat.perception.depth_data",
    "train-stereo": "warpsplat.perception.raft_stereo.cli",
    "train-mono": "warpsplat.perception.mono.cli",
    "bench-depth": "warpsplat.perception.depth_bench",
    "view": "warpsplat.viewer.cli",
}


_REST_ROLES = re.compile(r":[a-z]+:`~?([^`]+)`")  # :func:`x` -> x
_LIST_ITEM = re.compile(r"(\d+\.|-) ")  # the start of an item of a list in a description


def plain(text: str) -> str:
    """reST markup of docstrings as plain text for the terminal: ``x`` -> 'x', :func:`x` -> x."""
    return _REST_ROLES.sub(r"\1", text.replace("``", "'"))


def argument_type(check):
    """``check`` (text -> value, ``ValueError`` when wrong) as an argparse type whose usage error is
    the check's own message, not "invalid <function name> value"."""

    def parse(text: str):
        try:
            return check(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = check.__name__
    return parse


def image_size(text: str) -> tuple:
    """``WxH`` (width x height, as in 1024x768) -> ``(W, H)``: the argparse type of every option that
    takes an image size; a command whose library wants ``(h, w)`` swaps the pair itself."""
    try:
        w, h = (int(v) for v in text.strip().lower().split("x"))
    except ValueError:  # not two integers around one "x"
        w = h = 0
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"expected WxH (width x height, positive integers), e.g. 512x384, "
                                         f"got {text!r}")
    return w, h


def format_size(size) -> str:
    """``(W, H)`` -> ``"WxH"``, the way :func:`image_size` reads it (for defaults and help)."""
    w, h = size
    return f"{int(w)}x{int(h)}"


def port_number(text: str) -> int:
    """``text`` as a TCP port (0: any free one); an argparse type."""
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"must be a port number from 0 to 65535, got {text!r}")
    return port


def _fill(item: str, width: int, indent: str) -> str:
    """One paragraph or list item filled to ``width``, a list item's later lines under its text; never
    broken inside a word, a hyphenated one included."""
    marker = _LIST_ITEM.match(item)
    hang = " " * len(marker.group(0)) if marker else ""
    return textwrap.fill(item, width, initial_indent=indent, subsequent_indent=indent + hang,
                         break_long_words=False, break_on_hyphens=False)


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions as written (reST markup made plain); every option's help ends with its default
    (none, or a list as it is typed) unless it states it already (required options and positionals
    have none)."""

    def _format_text(self, text):
        return super()._format_text(plain(text))

    def _fill_text(self, text, width, indent):
        """Paragraphs (blank-line separated) and list items ('1. ', '- ') filled to the terminal's
        width, an item's later lines under its text, instead of the source's line breaks."""
        blocks = []
        for paragraph in re.split(r"\n\s*\n", text.strip("\n")):
            items: list[str] = []
            for line in paragraph.splitlines():
                if not items or _LIST_ITEM.match(line.strip()):
                    items.append(line.strip())
                else:
                    items[-1] += " " + line.strip()
            blocks.append("\n".join(_fill(item, width, indent) for item in items))
        return "\n\n".join(blocks)

    def _split_lines(self, text, width):
        """An option's help wrapped as argparse does, but never inside a hyphenated word."""
        return textwrap.wrap(" ".join(text.split()), width, break_long_words=False, break_on_hyphens=False)

    def _get_help_string(self, action):
        text = plain(action.help or "")
        if "default" in text or action.required or not action.option_strings or action.default is argparse.SUPPRESS:
            return text
        if isinstance(action, argparse._StoreTrueAction):
            return f"{text} (default: off)"
        if action.default is None or action.default == []:
            return f"{text} (default: none)"
        if isinstance(action.default, (list, tuple)):  # nargs: as it is typed
            return f"{text} (default: {' '.join(map(str, action.default))})"
        return f"{text} (default: %(default)s)"


class Parser(argparse.ArgumentParser):
    """The parser of every sub-command: :class:`HelpFormatter` unless told otherwise."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)


def build_parser(command: Optional[str] = None) -> argparse.ArgumentParser:
    """The parser of every command, or, for a ``command`` in ``SUBCOMMANDS``, of that one (and any
    other its module adds) only."""
    parser = Parser(
        prog="warpsplat",
        description="Real-time semantic 3D Gaussian Splatting mapping for planetary rovers.",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"warpsplat {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    modules = [SUBCOMMANDS[command]] if command in SUBCOMMANDS else dict.fromkeys(SUBCOMMANDS.values())
    for name in modules:
        importlib.import_module(name).add_parser(sub)
    return parser


def named_command(argv: list) -> Optional[str]:
    """The command a command line names: its first word that is not an option (the top-level options,
    --help and --version, take no value)."""
    return next((a for a in argv if not a.startswith("-")), None)


def _format_warning(message, category, filename, lineno, line=None) -> str:
    """Warnings as one line for a person: ``warning: <message>`` (a recorder, as in tests, still sees them)."""
    return f"warning: {message}\n"


def check_device_option(args) -> None:
    """A ``--device`` that this machine does not have is a ``ValueError`` naming the devices there are,
    before any command starts (so none writes or half-writes anything); the default (None) is each
    command's own."""
    device = getattr(args, "device", None)
    if device is not None:
        from ._warp import check_device

        check_device(device, "--device")


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(named_command(argv))
    args, unknown = parser.parse_known_args(argv)
    if unknown:  # the command's own usage and name, not the top level's
        command = getattr(args, "command", None)
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
        (sub[command] if command in sub else parser).error(f"unrecognized arguments: {' '.join(unknown)}")
    args.argv = argv  # the command line, for records (model cards)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        check_device_option(args)
        with warnings.catch_warnings():
            warnings.formatwarning = _format_warning
            return int(args.func(args) or 0)
    except KeyboardInterrupt as exc:  # a command may say what it kept (e.g. map: its checkpoint)
        print(f"interrupted: {exc}" if str(exc) else "interrupted", file=sys.stderr)
        return 130
    except (ValueError, TypeError, FileNotFoundError, ChildProcessError) as exc:  # the last: a worker died
        print(f"warpsplat {args.command}: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
