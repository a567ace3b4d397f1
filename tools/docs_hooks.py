"""MkDocs hooks of the documentation site (mkdocs.yml):

- the command-line reference (``docs/reference/cli.md``) gets every ``warpsplat`` command's ``--help``
  where the page says ``<!-- cli-help -->``, rendered from the parser at build time, so it never lags the code;
- docstrings written for Sphinx name other objects as ``:func:`x```: rendered, the role is dropped and the
  name stays a code span.
"""

from __future__ import annotations

import argparse
import os
import re

CLI_MARKER = "<!-- cli-help -->"
ROLE = re.compile(r":(?:func|class|mod|meth|attr|data|obj|exc):(?=<code)")


def cli_help() -> str:
    """Markdown: ``warpsplat --help``, then one section per command with its ``--help``."""
    os.environ["COLUMNS"] = "100"  # argparse wraps at the terminal's width
    from warpsplat.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    parts = [f"```text\n{parser.format_help().rstrip()}\n```"]
    for name, command in sub.choices.items():
        parts.append(f"## warpsplat {name}\n\n```text\n{command.format_help().rstrip()}\n```")
    return "\n\n".join(parts)


def on_page_markdown(markdown: str, page, config, files) -> str:
    if CLI_MARKER in markdown:
        markdown = markdown.replace(CLI_MARKER, cli_help())
    return markdown


def on_page_content(html: str, page, config, files) -> str:
    return ROLE.sub("", html)
