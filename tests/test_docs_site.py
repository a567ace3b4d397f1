"""The documentation site builds in strict mode (a broken link, a missing page or an API reference that
does not resolve fails it), and its reference documents every public name of ``warpsplat`` and every
command of the CLI."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _public_names() -> set[str]:
    """What ``warpsplat/__init__.py`` exports for its users (lazily, on first use), as ``module.name``."""
    import warpsplat

    names = {f"warpsplat{where}.{name}" for name, where in warpsplat._lazy_exports.items() if not name.startswith("_")}
    assert names, "warpsplat/__init__.py exports nothing"
    return names


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    # (no skip: the dev extra installs the builder, so a missing one is a broken install, said as such)
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)], cwd=ROOT,
                          capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return out


def test_the_site_builds_strict_with_every_page(site):
    for page in ("index", "quickstart", "mapping", "perception", "products", "import", "dataset", "gpu",
                 "results", "paper_slice", "reference/cli", "reference/api", "reference/mapping"):
        assert (site / f"{page}.html").is_file(), page


def test_every_public_name_is_in_the_api_reference(site):
    html = (site / "reference" / "api.html").read_text()
    names = _public_names()
    assert {"warpsplat.render.render", "warpsplat.camera.Camera"} <= names
    missing = sorted(n for n in names if f'id="{n}"' not in html)
    assert missing == []


def test_every_command_has_its_help_in_the_cli_reference(site):
    from warpsplat.cli import SUBCOMMANDS

    html = (site / "reference" / "cli.html").read_text()
    missing = sorted(c for c in SUBCOMMANDS if f"warpsplat {c}" not in html or f"usage: warpsplat {c}" not in html)
    assert missing == []
