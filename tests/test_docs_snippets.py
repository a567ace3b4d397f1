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
    found = []
    for doc in DOCUMENTS:
        for k, m in enumerate(BLOCK.finditer(doc.read_text())):
            found.append(pytest.param(doc, m.group(1), id=f"{doc.relative_to(ROOT)}#{k + 1}"))
    return found


SNIPPETS = _snippets()


def test_the_documents_hold_python_examples():
    names = {p.values[0].name for p in SNIPPETS}
    assert {"README.md", "dataset.md"} <= names and len(SNIPPETS) >= 3


@pytest.mark.parametrize("doc, code", SNIPPETS)
def test_snippet_runs_as_written(doc, code, tmp_path, monkeypatch, tiny_traverse):
    assert "cuda" not in code.replace('"cuda" if torch.cuda.is_available() else "cpu"', ""), \
        f"{doc.name}: a snippet must run on a CPU (choose cuda only when available)"
    shutil.copytree(tiny_traverse, tmp_path / "DATA")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, f"{doc.name} snippet", "exec"), {"__name__": "__snippet__"})
