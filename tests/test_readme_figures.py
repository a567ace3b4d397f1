"""The demo traverse's results table (docs/results.md: the README's until the README became a product
page) is what the report's own code makes of the demo runs it cites (benchmarks/demo_summary.json,
written with the table by benchmarks/readme_results.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from benchmark_scripts import load_script

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "results.md"  # the page with the table


def _readme_results():
    return load_script("readme_results")


def test_the_readme_results_table_is_the_reports_table_of_the_cited_runs():
    rr = _readme_results()
    summary = json.loads(rr.SUMMARY.read_text())
    shown = rr.readme_entries(summary)
    assert len(shown) == 2 and {e["cell"]["depth_source"] for e in shown} == {"gt", "sgbm"}
    assert rr.readme_block(rr.PAGE.read_text()) == rr.readme_table(summary)


def test_slim_keeps_what_the_summary_table_reads():
    """The slimmed entry gives the report's table the same row as the full one."""
    from warpsplat.eval.report import summary_table

    rr = _readme_results()
    full = {"name": "x", "available": True, "reason": "", "cell": {"depth_kind": "ground truth", "depth_source": "gt",
                                                                   "segmentation_kind": "ground truth",
                                                                   "semantic_source": "gt"},
            "results": {"methods": {m: {
                "surface": {"overall": {"accuracy": 0.01 * i, "completeness": 0.2, "precision": 0.9, "recall": 0.3,
                                        "fscore": 0.45, "height_error": 0.004}, "per_class": {"rock": {}}},
                "lac": {"score": 0.5}, "semantics_3d": {"mean_iou": 0.7, "per_class": [1]},
                "views": {"held_out": {"frames": 4, "segmentation": {"mean_iou": 0.6}, "depth": {"mae": 0.2,
                                                                                                  "coverage": 0.9},
                                       "per_frame": [1, 2]}, "mapped": None},
                "count": 10 * i, "memory": {"total_bytes": 1e6, "per_attribute": {}}, "views_per_second": 2.0,
                "dem": {"huge": list(range(10))}} for i, m in enumerate(("point_cloud", "3dgs"), 1)}}}
    slim = rr.slim(full)
    assert "dem" not in slim["results"]["methods"]["3dgs"]
    assert summary_table([slim]) == summary_table([full])


def test_the_cited_runs_were_made_with_the_demos_settings_of_today():
    """A change of the demo's mapper settings (or preset, seed, held-out frames) must come with a new table."""
    from warpsplat.demo import demo_settings

    summary = json.loads(_readme_results().SUMMARY.read_text())
    assert summary["settings"] == demo_settings("demo")


def _rows(table: str) -> dict:
    """{(method, depth, segmentation): {column: cell text}} of a markdown summary table."""
    lines = [ln.strip().strip("|").split("|") for ln in table.strip().splitlines()]
    head = [c.strip() for c in lines[0]]
    return {tuple(c.strip() for c in cells[:3]): dict(zip(head[3:], (c.strip() for c in cells[3:])))
            for cells in lines[2:]}


def _close(shown: str, now: str) -> bool:
    """Two printed figures agree within one unit of the printed last digit or 1 %, whichever is wider (a cell
    without a number, '—', only equals itself). On the machine that made the table they are equal; floating-point
    sums taken in another order on another CPU (the project's machines are Intel or AMD) may move the last digit,
    a change of method moves far more (issue 18's seed fusion: the SGBM map's accuracy from 10.6 to 7.2 cm)."""
    try:
        a, b = float(shown.replace(",", "")), float(now.replace(",", ""))
    except ValueError:
        return shown == now
    digits = len(shown.split(".")[1]) if "." in shown else 0
    return abs(a - b) <= max(10.0 ** -digits, 0.01 * abs(b)) + 1e-9


@pytest.mark.slow
def test_todays_demo_still_makes_the_readme_table(tmp_path):
    """The SGBM cell of the page's table, mapped and scored again by today's code (the demo's data set and
    settings, one cell), gives the same figures; views/s, a timing, is not compared."""
    from warpsplat.demo import run_demo
    from warpsplat.eval.report import summary_table

    run_demo(tmp_path / "demo", depth_sources=["sgbm"], semantic_sources=["gt"], workers=1, progress=False)
    ablation = json.loads((tmp_path / "demo" / "ablation.json").read_text())
    now = _rows(summary_table([e for e in ablation["cells"] if e["available"]]))
    shown = _rows(_readme_results().readme_block(PAGE.read_text()))
    assert set(now) == {("Point cloud", "estimated (sgbm)", "ground truth (gt)"),
                        ("3DGS", "estimated (sgbm)", "ground truth (gt)")} and set(now) <= set(shown)
    differ = {(key, col): (shown[key][col], value) for key, cols in now.items() for col, value in cols.items()
              if col != "Views/s" and not _close(shown[key][col], value)}
    assert not differ, f"the page's table is not what the demo makes now (shown, now): {differ}"


def test_close_tells_a_last_digit_from_a_change():
    assert _close("10.6", "10.7") and _close("47,143", "47,400") and _close("0.33", "0.34") and _close("—", "—")
    assert not _close("10.6", "10.8") and not _close("10.6", "7.2") and not _close("47,143", "35,931")
    assert not _close("0.33", "0.35") and not _close("—", "0.3")
