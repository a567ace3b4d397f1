"""``docs/paper_scale.md`` from what a GPU machine brought back of the whole ``paper`` traverse: the
``paper_report.tar.gz`` that ``benchmarks/paper_demo.sh`` packs (report, scores, figures, stage times).

    python benchmarks/paper_scale_doc.py /work/.device/6/paper_report.tar.gz \\
        --what "an NVIDIA H100 80GB HBM3, beside the training campaign, 2026-12-22"

The report is the demo's own; this adds a line saying where it ran, the Table 5 and issue-29 sections
(``warpsplat.eval.paper_slice.scale_sections``, from the tar's ``ablation.json``) where a report written
before them lacks them, draws the table of the seed paper's figures again by today's rules, and keeps the figures a reader of the docs wants (``FIGURES``: copied into
``docs/images/paper_scale/``, linked there); the rest of the run's images stay in the tar.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
import tarfile
import tempfile
from pathlib import Path

import cv2

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from warpsplat.demo import DOC_FIGURES  # noqa: E402
from warpsplat.eval.paper_reference import paper_table  # noqa: E402
from warpsplat.eval.paper_slice import TABLE5_TITLE, scale_sections  # noqa: E402

DOC = ROOT / "docs" / "paper_scale.md"
FIGURES = (*DOC_FIGURES, "dem_error_and_hazards", "final_holdout_views")  # the demo's docs figures, and these
PHOTOS = ("final_holdout_views",)  # renders: kept as JPEG (a fifth of the PNG's bytes)
JPEG_QUALITY = 85
SUMMARY = "## Summary (the paper's Table 3)"
PAPER_FIGURES = "## The seed paper's figures beside ours"
# a figure of the report: its bold caption, then the image
FIGURE = re.compile(r"\*\*[^*\n]+\*\*\n\n!\[(?P<name>\w+)\]\((?P<path>[^)\s]+)\)\n\n?")


def _figures(report: str, run: Path, images: Path, base: Path) -> str:
    """The report with the ``FIGURES`` copied into ``images`` (named by their cell) and linked there
    (relative to ``base``, the report's folder), and every other figure block removed."""
    images.mkdir(parents=True, exist_ok=True)

    def keep(m: re.Match) -> str:
        name, path = m["name"], Path(m["path"])
        if name not in FIGURES or not (run / path).is_file():
            return ""
        cell = path.parent.parent.name if path.parent.name == "renders" else None  # runs/<cell>/renders/x.png
        dest = images / (f"{cell}_{path.name}" if cell else path.name)
        if name in PHOTOS:
            dest = dest.with_suffix(".jpg")
            cv2.imwrite(str(dest), cv2.imread(str(run / path)), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        else:
            shutil.copyfile(run / path, dest)
        return m[0].replace(m["path"], dest.relative_to(base).as_posix())

    return FIGURE.sub(keep, report)


def _paper_figures(report: str, cells: list[dict]) -> str:
    """The report with its table of the seed paper's figures drawn again from ``cells`` by today's rules
    (``paper_reference.paper_table``), where it has that section."""
    if PAPER_FIGURES not in report:
        return report
    head, rest = report.split(PAPER_FIGURES, 1)
    tail = rest[rest.find("\n## "):] if "\n## " in rest else "\n"
    return f"{head}{PAPER_FIGURES}\n\n{paper_table(cells)}\n{tail}"


def paper_scale_doc(tar: Path, what: str, doc: Path = DOC) -> Path:
    """Write ``doc`` (and its images beside it in ``images/<stem>/``) from the packed run ``tar``."""
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp)
        with tarfile.open(tar) as t:
            t.extractall(run, filter="data")
        for need in ("report.md", "ablation.json"):
            if not (run / need).is_file():
                raise FileNotFoundError(f"{tar}: no {need} in it (is it paper_demo.sh's paper_report.tar.gz?)")
        report = (run / "report.md").read_text()
        if SUMMARY not in report:
            raise ValueError(f"{tar}: its report.md has no '{SUMMARY}' section (not a demo report?)")
        cells = json.loads((run / "ablation.json").read_text())["cells"]
        if TABLE5_TITLE not in report:  # a report written before the demo put them in
            report = report.replace(SUMMARY, f"{scale_sections(cells)}\n\n{SUMMARY}", 1)
        report = _paper_figures(report, cells)
        title, rest = report.split("\n", 1)
        made = (f"Run by `benchmarks/paper_demo.sh` on {what}; brought into the docs by "
                f"`python benchmarks/paper_scale_doc.py {tar.name}` (the figures below; the rest of the run's images "
                "stay in the tar).")
        report = f"{title}\n\n{made}\n{rest}"
        doc.parent.mkdir(parents=True, exist_ok=True)
        images = doc.parent / "images" / doc.stem
        shutil.rmtree(images, ignore_errors=True)
        doc.write_text(_figures(report, run, images, doc.parent))
    return doc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("tar", type=Path, help="paper_report.tar.gz from benchmarks/paper_demo.sh")
    ap.add_argument("--what", required=True, help="where and when it ran, in words (the card, the date)")
    ap.add_argument("--out", type=Path, default=DOC, help="the Markdown file to write")
    args = ap.parse_args(argv)
    print(f"wrote {paper_scale_doc(args.tar, args.what, args.out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
