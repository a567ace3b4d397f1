"""Every ```python block of README.md and docs/*.md runs as written on a CPU, in a fresh folder
where ``DATA`` is the simulated ``tiny`` traverse (what the README's examples read)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def _snippets() -> list:
    """One case per distinct snippet (the README's library example is also the getting-started page's:
    run once, named after both)."""
    found: dict[str, list[str]] = {}
    for doc in DOCUMENTS:
        for k, m in enumerate(BLOCK.finditer(doc.read_text())):
            found.setdefault(m.group(1), []).append(f"{doc.relative_to(ROOT)}#{k + 1}")
    return [pytest.param(ROOT / where[0].split("#")[0], code, id="+".join(where)) for code, where in found.items()]


SNIPPETS = _snippets()


def test_the_documents_hold_python_examples():
    names = {where.split("#")[0].split("/")[-1] for p in SNIPPETS for where in p.id.split("+")}
    assert {"README.md", "dataset.md", "quickstart.md"} <= names and len(SNIPPETS) >= 3


@pytest.mark.parametrize("doc, code", SNIPPETS)
def test_snippet_runs_as_written(doc, code, tmp_path, monkeypatch, tiny_traverse):
    assert "cuda" not in code.replace('"cuda" if torch.cuda.is_available() else "cpu"', ""), \
        f"{doc.name}: a snippet must run on a CPU (choose cuda only when available)"
    shutil.copytree(tiny_traverse, tmp_path / "DATA")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, f"{doc.name} snippet", "exec"), {"__name__": "__snippet__"})
