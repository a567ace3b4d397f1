"""The command line starts without the heavy libraries: its help, every command's help, --version and a
usage error import no torch, Warp, OpenCV, SciPy or segmentation model (each a second or more, and
most of a gigabyte); a command imports them when it runs. How long it takes: benchmarks/bench_cli_startup.py.

Each check runs in a fresh interpreter, so nothing another test imported counts."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("torch", "warp", "cv2", "scipy", "segmentation_models_pytorch", "viser", "matplotlib")

PROBE = """
import argparse, contextlib, io, json, sys
from warpsplat.cli import SUBCOMMANDS, build_parser, main

def code(argv):
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        try:
            return main(argv)
        except SystemExit as exc:
            return exc.code

codes = {}
parser = build_parser()
parser.format_help()
for command in SUBCOMMANDS:
    sub = next(a for a in build_parser(command)._actions if isinstance(a, argparse._SubParsersAction))
    sub.choices[command].format_help()
    codes[command] = code([command, "--help"])
for argv in (["--help"], ["--version"], ["map"], ["map", "DATA", "--out", "RUN", "--bogus"], ["bogus"],
             ["map", "DATA", "--out", "RUN", "--depth", "nope"]):
    codes[" ".join(argv)] = code(argv)
print(json.dumps({"codes": codes, "heavy": sorted(m for m in HEAVY if m in sys.modules)}))
"""


def _probe() -> dict:
    out = subprocess.run([sys.executable, "-c", f"HEAVY = {HEAVY!r}\n{PROBE}"], capture_output=True, text=True,
                         timeout=120, check=True)
    return json.loads(out.stdout.splitlines()[-1])


def test_help_version_and_usage_errors_import_no_heavy_library():
    result = _probe()
    assert result["heavy"] == [], f"imported to parse a command line: {result['heavy']}"
    codes = result["codes"]
    assert all(codes[c] == 0 for c in codes if c.endswith("--help") or c == "--version"), codes
    usage_errors = ("map", "map DATA --out RUN --bogus", "bogus", "map DATA --out RUN --depth nope")
    assert [codes[c] for c in usage_errors] == [2, 2, 2, 2]


def test_a_command_imports_what_it_needs_when_it_runs():
    code = ("import sys; import warpsplat.mapping.cli as c; assert 'torch' not in sys.modules; "
            "from warpsplat.mapping.run import run_mapping; print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == ["True"]


def test_lazy_exports_are_the_names_an_eager_import_gave():
    import warpsplat
    import warpsplat.mapping
    import warpsplat.render  # the submodule: warpsplat.render stays the function, as the eager import left it

    from warpsplat.render import render as function
    from warpsplat.mapping.mapper import Mapper

    assert warpsplat.render is function and warpsplat.mapping.Mapper is Mapper
    assert {"Camera", "render", "rasterize_features"} <= set(dir(warpsplat))
    assert warpsplat.camera.__name__ == "warpsplat.camera"  # its submodules are attributes too
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        warpsplat.nothing
