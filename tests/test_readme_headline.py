"""The README reads as a product page: at most 200 lines, its links lead to files that exist, and its
headline table is the seed paper's Table 5 as our own report has it (benchmarks/readme_headline.py:
docs/paper_scale.md when there is one, else the CPU slice's docs/paper_slice.md, said so)."""

from __future__ import annotations

import re
from pathlib import Path

from benchmark_scripts import load_script

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def _headline():
    return load_script("readme_headline")


def test_the_readme_is_short():
    assert len(README.read_text().splitlines()) <= 200


def test_the_readme_links_lead_to_files_that_exist():
    links = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", README.read_text())
    local = [link for link in links if "://" not in link]
    assert len(local) >= 10
    missing = [link for link in local if not (ROOT / link).exists()]
    assert missing == []


def test_the_headline_table_is_the_reports_own_and_says_which_report():
    rh = _headline()
    block = rh.readme_block(README.read_text())
    assert block == rh.headline()
    path, _ = rh.source()
    assert f"[{path.relative_to(ROOT)}]" in block.splitlines()[0]
    rows = [ln for ln in block.splitlines() if ln.startswith("| ") and "---" not in ln][1:]
    methods = {ln.split("|")[1].strip() for ln in rows}
    assert methods == {"3DGS", "Point cloud"} and all(" / " in ln for ln in rows)  # ours beside the paper's


def test_the_headline_keeps_the_rows_of_the_rovers_own_labels():
    rh = _headline()
    report = ("# r\n\n## Table 5: x\n\nintro\n\n| Method | Depth | Segmentation | Acc. |\n|---|---|---|---|\n"
              "| 3DGS | estimated (sgbm) | estimated (manet) | 1 / 2 |\n| 3DGS | estimated (sgbm) | ground truth (gt) | 1 / 2 |"
              "\n\n## Next\n\n| a |\n|---|\n")
    assert rh.table5_rows(report) == ["| Method | Depth | Segmentation | Acc. |", "|---|---|---|---|",
                                      "| 3DGS | estimated (sgbm) | estimated (manet) | 1 / 2 |"]
