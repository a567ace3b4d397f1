"""The README's results table is what the report's own code makes of the demo runs it cites
(benchmarks/demo_summary.json, written with the table by benchmarks/readme_results.py)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _readme_results():
    spec = importlib.util.spec_from_file_location("readme_results", ROOT / "benchmarks" / "readme_results.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_readme_results_table_is_the_reports_table_of_the_cited_runs():
    rr = _readme_results()
    summary = json.loads(rr.SUMMARY.read_text())
    shown = rr.readme_entries(summary)
    assert len(shown) == 2 and {e["cell"]["depth_source"] for e in shown} == {"gt", "sgbm"}
    assert rr.readme_block(rr.README.read_text()) == rr.readme_table(summary)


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
