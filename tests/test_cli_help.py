"""Every command's help reads as whole sentences, every command that runs for long takes --no-progress,
and the command lines of the README's table and of the getting-started page's block name options that
exist (the block: all of them for the short commands)."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from warpsplat.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
README, QUICKSTART = ROOT / "README.md", ROOT / "docs" / "quickstart.md"
# commands whose line in the getting-started page's "Command line" block names every option they take
COMPLETE_README_LINES = ("view",)
NOT_LONG = ("view",)  # a server until Ctrl-C or --seconds: nothing to show progress of


def _commands() -> dict[str, argparse.ArgumentParser]:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _options(parser: argparse.ArgumentParser) -> set[str]:
    return {o for a in parser._actions for o in a.option_strings if o.startswith("--") and o != "--help"}


def _command_lines(lines_of_text) -> dict[str, list[str]]:
    """The options each ``warpsplat COMMAND ...`` line names (after a '#': a comment)."""
    lines: dict[str, list[str]] = {}
    for line in lines_of_text:
        words = line.split()
        if len(words) > 1 and words[0] == "warpsplat" and words[1].islower():  # not 'warpsplat COMMAND --help'
            usage = line.split("#", 1)[0]
            lines.setdefault(words[1], []).extend(re.findall(r"--[a-z][a-z0-9-]*", usage))
    return lines


def _readme_command_lines() -> dict[str, list[str]]:
    """The options each ``warpsplat COMMAND ...`` line of the getting-started page's "Command line" block names."""
    block = QUICKSTART.read_text().split("## Command line", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    return _command_lines(block.splitlines())


def _readme_table_lines() -> dict[str, list[str]]:
    """The same of the README's command table (its first column's code spans)."""
    table = README.read_text().split("## Commands", 1)[1].split("\n\n", 2)[1]
    return _command_lines(re.findall(r"^\| `(warpsplat [^`]*)`", table, re.M))


@pytest.mark.parametrize("command", sorted(_commands()))
def test_the_description_ends_with_a_whole_sentence(command):
    description = " ".join((_commands()[command].description or "").split())
    assert len(description) > 40, f"{command}: no description"
    assert description[-1] in ".)", f"{command}: the help stops mid-sentence: ...{description[-60:]!r}"


@pytest.mark.parametrize("command", sorted(_commands()))
def test_the_help_fits_the_terminal_and_shows_defaults_as_typed(command, monkeypatch):
    monkeypatch.setenv("COLUMNS", "80")
    text = build_parser(command)._subparsers._group_actions[0].choices[command].format_help()
    too_wide = [line for line in text.splitlines() if len(line) > 80 and "{" not in line]  # (not choice lists)
    assert too_wide == [], f"{command}: lines the terminal would cut: {too_wide}"
    split = [line for line in text.splitlines() if re.search(r"[a-z]-$", line)]
    assert split == [], f"{command}: lines that end inside a hyphenated word: {split}"
    flat = " ".join(text.split())
    shown = re.findall(r"\(default: (None|\[[^)]*)\)", flat)
    assert shown == [], f"{command}: defaults shown as Python writes them: {shown}"


def test_every_long_command_takes_no_progress():
    missing = [name for name, parser in _commands().items()
               if name not in NOT_LONG and "--no-progress" not in _options(parser)]
    assert missing == []


def test_the_readme_command_lines_name_only_options_that_exist():
    commands, lines = _commands(), _readme_command_lines()
    assert set(COMPLETE_README_LINES) <= set(lines) and set(lines) <= set(commands)
    for name, named in lines.items():
        unknown = sorted(set(named) - _options(commands[name]))
        assert unknown == [], f"README's 'warpsplat {name}' line names options it does not take: {unknown}"
    for name in COMPLETE_README_LINES:
        left_out = sorted(_options(commands[name]) - set(lines[name]))
        assert left_out == [], f"README's 'warpsplat {name}' line leaves out {left_out}"


def test_the_readme_command_table_names_only_commands_and_options_that_exist():
    commands, lines = _commands(), _readme_table_lines()
    assert {"demo", "map", "eval", "view", "export"} <= set(lines) and set(lines) <= set(commands)
    for name, named in lines.items():
        unknown = sorted(set(named) - _options(commands[name]))
        assert unknown == [], f"README's table: 'warpsplat {name}' names options it does not take: {unknown}"
