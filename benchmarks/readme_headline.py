"""The README's headline table, from a report of the seed paper's experiment: ``python
benchmarks/readme_headline.py`` copies the Table 5 rows of the cells with estimated segmentation (3DGS
and the point cloud, ours beside the paper's) from ``docs/paper_scale.md`` (the whole ``paper``
traverse, on a GPU) when that report exists, else from ``docs/paper_slice.md`` (its first 10 m, on a CPU),
between the README's ``headline`` markers, with a line saying which it is. ``tests/test_readme_headline.py``
checks that the README's table is that report's own."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
# the whole traverse when its report is there, else the slice
SOURCES = ((ROOT / "docs" / "paper_scale.md", "the whole `paper` traverse (120 m, 241 frames)"),
           (ROOT / "docs" / "paper_slice.md", "**a slice** of the `paper` traverse: its first 10 m, 21 frames, "
                                              "mapped on a 2-core CPU (the whole traverse is a GPU job)"))
START, END = "<!-- headline: start (benchmarks/readme_headline.py) -->", "<!-- headline: end -->"
SECTION = "## Table 5"
SEGMENTATION = "estimated (manet)"  # the rover's own labels; the ground-truth-label rows are in the report


def source() -> tuple[Path, str]:
    """The report the headline comes from, and what it covers in words."""
    return next((p, what) for p, what in SOURCES if p.is_file())


def table5_rows(report: str) -> list[str]:
    """The report's Table 5: its header, rule and the rows of the estimated-segmentation cells."""
    text = report.split(SECTION, 1)[1]
    lines = [ln for ln in text.split("\n\n") if ln.startswith("|")][0].splitlines()
    return lines[:2] + [ln for ln in lines[2:] if ln.split("|")[3].strip() == SEGMENTATION]


def headline() -> str:
    path, what = source()
    rel = path.relative_to(ROOT)
    return "\n".join([f"From [{rel}]({rel}): {what}.", "", *table5_rows(path.read_text())])


def readme_block(text: str) -> str:
    return text.split(START, 1)[1].split(END, 1)[0].strip()


def main() -> int:
    text = README.read_text()
    head, rest = text.split(START, 1)
    README.write_text(f"{head}{START}\n{headline()}\n{END}{rest.split(END, 1)[1]}")
    print(headline())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
