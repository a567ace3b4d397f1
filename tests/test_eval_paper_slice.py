"""The paper slice's report sections: ours beside the paper's Table 5, the targets, the explanation."""

from __future__ import annotations

import pytest

from warpsplat.eval.paper_slice import (_contributions, fidelity_targets_table, gap_explanation, scale_sections,
                                       table5_beside_paper, targets_table)


def _entry(depth, g, p):
    kind = "ground truth" if depth == "gt" else "estimated"
    surface = lambda s: {"surface": {"overall": s}}  # noqa: E731
    return {"cell": {"depth_kind": kind, "segmentation_kind": "ground truth", "depth_source": depth,
                     "semantic_source": "gt"}, "name": f"depth-{depth}_seg-gt", "available": True,
            "results": {"methods": {"3dgs": surface(g), "point_cloud": surface(p)}}}


def _s(acc, prec, rec, f, h):
    return {"accuracy": acc, "precision": prec, "recall": rec, "fscore": f, "height_error": h}


SGBM = _entry("sgbm", _s(0.06, 0.50, 0.40, 0.44, 0.03), _s(0.07, 0.52, 0.41, 0.46, 0.031))
GT = _entry("gt", _s(0.04, 0.90, 0.80, 0.85, 0.01), _s(0.05, 0.85, 0.81, 0.83, 0.012))


def _rows(table):
    return [[c.strip() for c in ln.strip("|").split("|")] for ln in table.splitlines() if ln.startswith("| ")][1:]


def test_table5_puts_the_papers_cell_of_the_same_depth_kind_beside_ours():
    rows = {(r[0], r[1]): r for r in _rows(table5_beside_paper([SGBM, GT, {"available": False}]))}
    assert rows[("3DGS", "estimated (sgbm)")][3:] == ["6.0 / 5.4", "50.0 / 64.3", "40.0 / 68.6", "44.0 / 66.4",
                                                      "3.00 / 2.80"]
    assert rows[("Point cloud", "estimated (sgbm)")][3] == "7.0 / 9.0"
    assert rows[("3DGS", "ground truth (gt)")][3:] == ["4.0 / 4.7", "90.0 / —", "80.0 / —", "85.0 / 71.9", "1.00 / —"]


def test_targets_are_checked_cell_by_cell():
    met = {(r[0], r[2]): r[4] for r in _rows(targets_table([SGBM, GT]))}
    # SGBM: accuracy 6 against 7 cm is 14 % better (< 25 %); precision and F below the point cloud's;
    # recall 1 point lower (within 3); height 3.0 > 2.8 cm
    assert met[("estimated (sgbm)", "3DGS accuracy >= 25 % better than the point cloud's")] == "**no**"
    assert met[("estimated (sgbm)", "3DGS precision >= 5 points above the point cloud's")] == "**no**"
    assert met[("estimated (sgbm)", "3DGS recall within 3 points of the point cloud's")] == "yes"
    assert met[("estimated (sgbm)", "3DGS height error <= 2.8 cm")] == "**no**"
    assert met[("ground truth (gt)", "3DGS accuracy <= 4.7 cm")] == "yes"
    assert met[("ground truth (gt)", "3DGS F-score >= 71.9 %")] == "yes"
    assert met[("ground truth (gt)", "3DGS precision better than the point cloud's")] == "yes"


def _bins(rows):
    return [{"bin": b, "rec_share": s, "precision": p, "accuracy": a, "gt_share": s, "recall": p}
            for b, s, p, a in rows]


def test_the_bins_parts_sum_to_the_overall_difference_and_the_costliest_are_named():
    b3 = _bins([("near", 0.5, 0.8, 0.03), ("far", 0.5, 0.2, 0.10)])
    bp = _bins([("near", 0.6, 0.8, 0.03), ("far", 0.4, 0.3, 0.09)])
    overall = lambda b: sum(r["rec_share"] * r["precision"] for r in b)  # noqa: E731
    parts = _contributions(b3, bp, "rec_share", "precision")
    assert sum(d for _, d, *_ in parts) == pytest.approx(overall(b3) - overall(bp))
    breakdown = {"3dgs": {"range": b3, "views": b3, "class": b3}, "point_cloud": {"range": bp, "views": bp, "class": bp}}
    e = _entry("sgbm", _s(0.065, overall(b3), 0.4, 0.4, 0.03), _s(0.06, overall(bp), 0.4, 0.4, 0.03))
    text = gap_explanation(e, breakdown)
    assert "**Precision [%]**: 3DGS 50.0 against the point cloud's 60.0 (10.0 points worse)" in text
    assert "near −8.0" in text and "far −2.0" in text  # 0.5*0.8 - 0.6*0.8 and 0.5*0.2 - 0.4*0.3
    assert "**Accuracy [cm]**" in text
    gt = gap_explanation(GT, None)  # GT loses on recall only
    assert "**Recall [%]**: 3DGS 80.0 against the point cloud's 81.0 (1.0 points worse)" in gt
    assert all(m not in gt for m in ("Accuracy", "Precision", "F-score", "Height"))


def _with_lac(entry, g, p):
    e = {**entry, "results": {"methods": {m: {**entry["results"]["methods"][m], "lac": {"score": s}}
                                          for m, s in (("3dgs", g), ("point_cloud", p))}}}
    return e


def test_issue_29s_targets_are_checked_by_their_own_rules():
    # SGBM: accuracy 0.06 / 0.07 = 0.86x (> 0.6x); F 2 points below (< +8); recall 1 point below (within 2);
    # height 3.0 cm (> 2.8); LAC 0.93 against 0.88 (+5: met at the edge)
    met = {(r[0], r[2]): (r[3], r[4]) for r in _rows(fidelity_targets_table([_with_lac(SGBM, 0.93, 0.88)]))}
    assert met[("estimated (sgbm)", "3DGS accuracy <= 0.6x the point cloud's")] == ("6.00 against 7.00 cm (0.86x)",
                                                                                   "**no**")
    assert met[("estimated (sgbm)", "3DGS F-score >= the point cloud's + 8 points")][1] == "**no**"
    assert met[("estimated (sgbm)", "3DGS recall within 2 points of the point cloud's")] == ("-1.00 points", "yes")
    assert met[("estimated (sgbm)", "3DGS height error <= 2.8 cm")][1] == "**no**"
    assert met[("estimated (sgbm)", "3DGS exported DEM's LAC >= the point cloud's + 5 points")][1] == "yes"
    # ground truth: accuracy 1 cm better and height 0.2 cm lower (better than level is fine), F +2 points,
    # LAC below the point cloud's
    gt = {r[2]: r[4] for r in _rows(fidelity_targets_table([_with_lac(GT, 0.90, 0.91)]))}
    assert gt == {"3DGS accuracy within 0.1 cm of the point cloud's": "yes",
                  "3DGS F-score no more than 0.5 points below the point cloud's": "yes",
                  "3DGS height error within 0.1 cm of the point cloud's": "yes",
                  "3DGS exported DEM's LAC >= the point cloud's": "**no**"}
    worse = _entry("gt", _s(0.0055, 1.0, 0.93, 0.96, 0.0025), _s(0.0042, 1.0, 0.93, 0.96, 0.0009))
    gt = {r[2]: r[4] for r in _rows(fidelity_targets_table([worse]))}  # 0.13 cm and 0.16 cm worse
    assert gt["3DGS accuracy within 0.1 cm of the point cloud's"] == "**no**"
    assert gt["3DGS height error within 0.1 cm of the point cloud's"] == "**no**"
    level = _entry("gt", _s(0.0042, 1.0, 0.91, 0.953, 0.0009), _s(0.0042, 1.0, 0.93, 0.96, 0.0009))
    gt = {r[2]: r[4] for r in _rows(fidelity_targets_table([level]))}  # F 0.7 points below; no LAC scored
    assert gt["3DGS F-score no more than 0.5 points below the point cloud's"] == "**no**"
    assert gt["3DGS accuracy within 0.1 cm of the point cloud's"] == "yes"
    assert gt["3DGS exported DEM's LAC >= the point cloud's"] == "—"


def test_the_whole_traverse_gets_table_5_and_issue_29s_targets():
    text = scale_sections([_with_lac(SGBM, 0.9, 0.8), _with_lac(GT, 0.9, 0.9)])
    assert text.startswith("## Table 5: ours beside the seed paper's")
    assert "## Issue 29's targets: map fidelity" in text and "Issue 18" not in text
    assert "| ground truth (gt) | ground truth (gt) | 3DGS exported DEM's LAC >= the point cloud's | 90.0 against " \
           "90.0 % (0.0 points) | yes |" in text


def test_the_whole_traverse_says_where_3dgs_loses_when_the_cells_were_broken_down():
    b3 = _bins([("near", 0.5, 0.8, 0.03), ("far", 0.5, 0.2, 0.10)])
    bp = _bins([("near", 0.6, 0.8, 0.03), ("far", 0.4, 0.3, 0.09)])
    breakdown = {"3dgs": {"range": b3, "views": b3, "class": b3}, "point_cloud": {"range": bp, "views": bp, "class": bp}}
    assert "## Where 3DGS loses" not in scale_sections([SGBM, GT])  # the paper preset's default: no breakdown
    text = scale_sections([SGBM, GT], {SGBM["name"]: breakdown})
    where = text.split("## Where 3DGS loses to the point cloud, and why (measured)", 1)[1]
    sgbm, gt = where.split("### estimated (sgbm) depth, ground truth (gt) segmentation", 1)[1].split(
        "### ground truth (gt) depth, ground truth (gt) segmentation")
    assert "by range of the nearest mapped view: " in sgbm and "| near |" in sgbm  # the bins and their table
    assert "**Recall [%]**" in gt and "| near |" not in gt  # a cell not broken down: its gaps only
