"""The seed paper's experiment's report sections: our Table 5 cells beside the seed paper's, the targets
met or not (issue 18's on the slice; issue 29's, map fidelity, on the slice and the whole traverse), and
where the 3DGS map loses to the point cloud, by how much and, for the cells broken down (the slices, or
``warpsplat demo --breakdown``), where (from the error breakdown of :mod:`.breakdown`: by range of the
nearest view, by number of views, by class).

Every function takes ablation entries (:func:`~.ablation.run_ablation`) and, for the explanation,
the breakdowns of :func:`~.breakdown.run_breakdown` by entry name.
"""

from __future__ import annotations

from typing import Optional

from .breakdown import breakdown_table
from .paper_reference import PAPER_CITATION, TABLE5
from .report_format import METHOD_NAMES, _cell_label, _ok, _table, fmt

# (key, column, scale, digits, lower is better)
TABLE5_METRICS = (("accuracy", "Acc. [cm]", 100, 1, True), ("precision", "Prec. [%]", 100, 1, False),
                  ("recall", "Recall [%]", 100, 1, False), ("fscore", "F-score [%]", 100, 1, False),
                  ("height_error", "Height err. [cm]", 100, 2, True))
METRIC_NAMES = {"accuracy": "Accuracy [cm]", "precision": "Precision [%]", "recall": "Recall [%]",
                "fscore": "F-score [%]", "height_error": "Height error [cm]"}
METHODS = ("3dgs", "point_cloud")
BREAKDOWNS = (("range", "range of the nearest mapped view"), ("views", "number of mapped views that saw it"),
              ("class", "class (of the nearest ground-truth sample)"))
TABLE5_TITLE = "## Table 5: ours beside the seed paper's"
FIDELITY_TITLE = "## Issue 29's targets: map fidelity"
FIDELITY_RULE = ("Ground-truth depth: the 3DGS map level with its point cloud (both are seeded from the same exact "
                 "points); estimated depth: ahead of it. LAC: of each map's exported DEM (the elevation models below).")
# issue 18's targets on the slice (fractions and metres, as the scores are stored)
GT_TARGET_ACCURACY, GT_TARGET_FSCORE = 0.047, 0.719
EST_TARGET_ACCURACY_GAIN = 0.25  # 3DGS accuracy at least 25 % better than the point cloud's
EST_TARGET_POINTS = 0.05  # precision and F-score at least 5 points above the point cloud's
EST_TARGET_RECALL = 0.03  # recall within 3 points of it
EST_TARGET_HEIGHT = 0.028
# issue 29's targets, map fidelity (the slice and the whole traverse): ground-truth depth, 3DGS level with the
# point cloud; estimated depth, 3DGS ahead of it (fractions and metres; LAC: the exported DEM's)
GT_FIDELITY_ACCURACY = 0.001  # accuracy within 0.1 cm of the point cloud's (or better)
GT_FIDELITY_FSCORE = 0.005  # F-score no more than 0.5 points below it
GT_FIDELITY_HEIGHT = 0.001  # height error within 0.1 cm of it (or lower)
EST_FIDELITY_ACCURACY_RATIO = 0.6  # accuracy at most 0.6x the point cloud's
EST_FIDELITY_FSCORE = 0.08  # F-score at least 8 points above it
EST_FIDELITY_RECALL = 0.02  # recall no more than 2 points below it
EST_FIDELITY_HEIGHT = 0.028
EST_FIDELITY_LAC = 0.05  # the exported DEM's LAC at least 5 points above the point cloud's


def _overall(entry: dict, method: str) -> dict:
    return entry["results"]["methods"][method]["surface"]["overall"]


def table5_beside_paper(entries: list[dict]) -> str:
    """One row per method and scored cell: each metric as "ours / paper" (the paper's row of the same
    depth kind; "—" where the paper's cell is not quoted)."""
    header = ["Method", "Depth", "Segmentation"] + [f"{col} ours / paper" for _, col, *_ in TABLE5_METRICS]
    rows = []
    for e in (e for e in entries if e["available"]):
        depth, seg = _cell_label(e)
        for m in METHODS:
            ours, paper = _overall(e, m), TABLE5[e["cell"]["depth_kind"]][m]
            rows.append([METHOD_NAMES[m], depth, seg] + [f"{fmt(ours.get(k), s, d)} / {fmt(paper.get(k), s, d)}"
                                                         for k, _, s, d, _ in TABLE5_METRICS])
    return (f"Surface metrics at 5 cm; the paper's ({PAPER_CITATION}, Table 5) from its RAFT-Stereo cell for our "
            "estimated (SGBM) depth and from its ground-truth-depth cell for ours. Different simulators: compare "
            "which method wins and by how much.\n\n" + _table(header, rows))


def _target_rows(entry: dict) -> list[tuple[str, str, Optional[bool]]]:
    """(target, ours, met) of one cell; met None where a score is missing."""
    g, p = _overall(entry, "3dgs"), _overall(entry, "point_cloud")

    def check(ok, *xs):
        return bool(ok) if all(_ok(x) for x in xs) else None

    rows = []
    if entry["cell"]["depth_kind"] == "ground truth":
        rows += [("3DGS accuracy <= 4.7 cm", f"{fmt(g['accuracy'], 100, 2)} cm",
                  check(_ok(g["accuracy"]) and g["accuracy"] <= GT_TARGET_ACCURACY, g["accuracy"])),
                 ("3DGS F-score >= 71.9 %", f"{fmt(g['fscore'], 100)} %",
                  check(_ok(g["fscore"]) and g["fscore"] >= GT_TARGET_FSCORE, g["fscore"]))]
        for k, what, lower in (("accuracy", "accuracy", True), ("precision", "precision", False),
                               ("fscore", "F-score", False)):
            better = _ok(g[k]) and _ok(p[k]) and (g[k] < p[k] if lower else g[k] > p[k])
            rows.append((f"3DGS {what} better than the point cloud's",
                         f"{fmt(g[k], 100, 2)} against {fmt(p[k], 100, 2)}", check(better, g[k], p[k])))
        return rows
    acc_ok = _ok(g["accuracy"]) and _ok(p["accuracy"]) and g["accuracy"] <= (1 - EST_TARGET_ACCURACY_GAIN) * p["accuracy"]
    gain = 1 - g["accuracy"] / p["accuracy"] if _ok(g["accuracy"]) and _ok(p["accuracy"]) and p["accuracy"] else None
    rows.append(("3DGS accuracy >= 25 % better than the point cloud's",
                 f"{fmt(g['accuracy'], 100, 2)} against {fmt(p['accuracy'], 100, 2)} cm ({fmt(gain, 100, 0)} % better)",
                 check(acc_ok, g["accuracy"], p["accuracy"])))
    for k, what in (("precision", "precision"), ("fscore", "F-score")):
        d = g[k] - p[k] if _ok(g[k]) and _ok(p[k]) else None
        rows.append((f"3DGS {what} >= 5 points above the point cloud's", f"{fmt(d, 100)} points",
                     check(d is not None and d >= EST_TARGET_POINTS, g[k], p[k])))
    d = g["recall"] - p["recall"] if _ok(g["recall"]) and _ok(p["recall"]) else None
    rows.append(("3DGS recall within 3 points of the point cloud's", f"{fmt(d, 100)} points",
                 check(d is not None and abs(d) <= EST_TARGET_RECALL, g["recall"], p["recall"])))
    rows.append(("3DGS height error <= 2.8 cm", f"{fmt(g['height_error'], 100, 2)} cm",
                 check(_ok(g["height_error"]) and g["height_error"] <= EST_TARGET_HEIGHT, g["height_error"])))
    return rows


def _lac(entry: dict, method: str) -> Optional[float]:
    """The LAC score of a method's exported DEM (None if not scored)."""
    return (entry["results"]["methods"][method].get("lac") or {}).get("score")


def _fidelity_rows(entry: dict) -> list[tuple[str, str, Optional[bool]]]:
    """(target, ours, met) of issue 29's targets for one cell; met None where a score is missing."""
    g, p = _overall(entry, "3dgs"), _overall(entry, "point_cloud")
    lg, lp = _lac(entry, "3dgs"), _lac(entry, "point_cloud")

    def diff(a, b):
        return a - b if _ok(a) and _ok(b) else None

    def row(target, value, ours, ok):
        return target, ours, None if value is None else bool(ok(value))

    d_acc, d_f, d_r = (diff(g[k], p[k]) for k in ("accuracy", "fscore", "recall"))
    d_h, d_lac = diff(g["height_error"], p["height_error"]), diff(lg, lp)
    lac_text = f"{fmt(lg, 100)} against {fmt(lp, 100)} % ({fmt(d_lac, 100)} points)"
    if entry["cell"]["depth_kind"] == "ground truth":
        return [row("3DGS accuracy within 0.1 cm of the point cloud's", d_acc,
                    f"{fmt(g['accuracy'], 100, 2)} against {fmt(p['accuracy'], 100, 2)} cm",
                    lambda d: d <= GT_FIDELITY_ACCURACY),
                row("3DGS F-score no more than 0.5 points below the point cloud's", d_f,
                    f"{fmt(d_f, 100, 2)} points", lambda d: d >= -GT_FIDELITY_FSCORE),
                row("3DGS height error within 0.1 cm of the point cloud's", d_h,
                    f"{fmt(g['height_error'], 100, 2)} against {fmt(p['height_error'], 100, 2)} cm",
                    lambda d: d <= GT_FIDELITY_HEIGHT),
                row("3DGS exported DEM's LAC >= the point cloud's", d_lac, lac_text, lambda d: d >= 0)]
    ratio = g["accuracy"] / p["accuracy"] if d_acc is not None and p["accuracy"] else None
    return [row("3DGS accuracy <= 0.6x the point cloud's", ratio,
                f"{fmt(g['accuracy'], 100, 2)} against {fmt(p['accuracy'], 100, 2)} cm ({fmt(ratio, 1, 2)}x)",
                lambda r: r <= EST_FIDELITY_ACCURACY_RATIO),
            row("3DGS F-score >= the point cloud's + 8 points", d_f, f"{fmt(d_f, 100)} points",
                lambda d: d >= EST_FIDELITY_FSCORE),
            row("3DGS recall within 2 points of the point cloud's", d_r, f"{fmt(d_r, 100, 2)} points",
                lambda d: d >= -EST_FIDELITY_RECALL),
            row("3DGS height error <= 2.8 cm", g["height_error"] if _ok(g["height_error"]) else None,
                f"{fmt(g['height_error'], 100, 2)} cm", lambda h: h <= EST_FIDELITY_HEIGHT),
            row("3DGS exported DEM's LAC >= the point cloud's + 5 points", d_lac, lac_text,
                lambda d: d >= EST_FIDELITY_LAC)]


def targets_table(entries: list[dict], rows_of=_target_rows) -> str:
    """A set of targets (issue 18's by default, ``_fidelity_rows``: issue 29's), cell by cell: the target,
    ours, met or not."""
    rows = []
    for e in (e for e in entries if e["available"]):
        depth, seg = _cell_label(e)
        rows += [[depth, seg, t, ours, {True: "yes", False: "**no**", None: "—"}[met]]
                 for t, ours, met in rows_of(e)]
    return _table(["Depth", "Segmentation", "Target", "Ours", "Met"], rows)


def fidelity_targets_table(entries: list[dict]) -> str:
    """Issue 29's targets (map fidelity), cell by cell."""
    return targets_table(entries, _fidelity_rows)


def _contributions(b3: list[dict], bp: list[dict], share: str, value: str) -> list[tuple[str, float, dict, dict]]:
    """Per bin, its part of the overall difference 3DGS - point cloud of ``value`` (an overall mean is
    the share-weighted sum of the bins' means): ``(bin, part, 3DGS row, point-cloud row)``, largest
    loss first."""
    names = list(dict.fromkeys([r["bin"] for r in b3] + [r["bin"] for r in bp]))
    out = []
    for name in names:
        r3 = next((r for r in b3 if r["bin"] == name), {})
        rp = next((r for r in bp if r["bin"] == name), {})

        def part(r):
            return (r.get(share) or 0.0) * (r.get(value) or 0.0)

        out.append((name, part(r3) - part(rp), r3, rp))
    return out


def gap_explanation(entry: dict, breakdown: Optional[dict]) -> str:
    """Where 3DGS loses to the point cloud on a cell's surface metrics: by how much, and which bins of
    the breakdown the loss comes from (their share of the points and their rate on each side)."""
    g, p = _overall(entry, "3dgs"), _overall(entry, "point_cloud")
    lines = []
    for k, col, scale, digits, lower in TABLE5_METRICS:
        if not (_ok(g.get(k)) and _ok(p.get(k))) or (g[k] <= p[k] if lower else g[k] >= p[k]):
            continue
        if round(abs(g[k] - p[k]) * scale, digits) == 0:  # a loss too small to show
            continue
        unit = "cm" if scale == 100 and lower else "points"
        lines.append(f"- **{METRIC_NAMES[k]}**: 3DGS {fmt(g[k], scale, digits)} against the point cloud's "
                     f"{fmt(p[k], scale, digits)} ({fmt(abs(g[k] - p[k]), scale, digits)} {unit} worse).")
        if breakdown is None or k not in ("accuracy", "precision", "recall"):
            continue
        side = ("rec_share", k) if k in ("accuracy", "precision") else ("gt_share", k)
        for key, what in BREAKDOWNS:
            parts = _contributions(breakdown["3dgs"][key], breakdown["point_cloud"][key], *side)
            parts.sort(key=lambda t: t[1] if lower else -t[1], reverse=lower)
            worst = [t for t in parts if (t[1] > 0 if lower else t[1] < 0)
                     and round(abs(t[1]) * scale, digits) > 0][:3]
            if not worst:
                continue
            n = "means / points" if side[0] == "rec_share" else "ground-truth samples"
            lines.append(f"  - by {what}: " + "; ".join(
                f"{name} {'+' if d > 0 else '−'}{fmt(abs(d), scale, digits)} ({fmt(r3.get(side[0]), 100, 0)} / "
                f"{fmt(rp.get(side[0]), 100, 0)} % of the {n} there, at {fmt(r3.get(k), scale, digits)} / "
                f"{fmt(rp.get(k), scale, digits)})" for name, d, r3, rp in worst))
    if not lines:
        return "3DGS is at least as good as the point cloud on every surface metric of this cell."
    return ("Each bin's part of the overall difference (its share of the points times its rate, 3DGS minus point "
            "cloud; the parts sum to the difference), the three costliest bins per binning; in brackets 3DGS / point "
            "cloud.\n\n" + "\n".join(lines))


def breakdown_tables(breakdown: dict) -> str:
    """The breakdown of both maps of one cell, one table per binning."""
    parts = []
    for key, what in BREAKDOWNS:
        parts.append(f"By {what}:\n\n" + breakdown_table(
            breakdown, key, {METHOD_NAMES[m]: breakdown[m] for m in METHODS}))
    return "\n\n".join(parts)


LOSSES_TITLE = "## Where 3DGS loses to the point cloud, and why (measured)"
LOSSES_RULE = ("Accuracy and precision are of the map's elements (3DGS means, points), recall of the ground-truth "
               "samples; each is binned by the range of the element's (sample's) nearest mapped view, by how many "
               "mapped views saw it (ground-truth depth decides occlusion), and by the class of the nearest "
               "ground-truth sample (`warpsplat.eval.breakdown`). 'unseen': no mapped view sees it (an element "
               "there lies off every mapped view's surface, e.g. below it).")


def loss_sections(entries: list[dict], breakdowns: dict) -> str:
    """Where 3DGS loses to the point cloud, cell by cell (Markdown): the gaps and, for the cells in
    ``breakdowns`` (by entry name), the bins they come from and the breakdown's tables."""
    parts = [LOSSES_TITLE, LOSSES_RULE]
    for e in (e for e in entries if e["available"]):
        depth, seg = _cell_label(e)
        b = breakdowns.get(e["name"])
        parts += [f"### {depth} depth, {seg} segmentation", gap_explanation(e, b)]
        if b:
            parts.append(breakdown_tables(b))
    return "\n\n".join(parts)


def scale_sections(entries: list[dict], breakdowns: Optional[dict] = None) -> str:
    """The whole traverse's sections (Markdown): Table 5 beside the paper's, issue 29's targets and, with
    ``breakdowns`` (by entry name; the demo's ``--breakdown``), where 3DGS loses to the point cloud."""
    parts = [TABLE5_TITLE, table5_beside_paper(entries), FIDELITY_TITLE, FIDELITY_RULE, fidelity_targets_table(entries)]
    if breakdowns:
        parts.append(loss_sections(entries, breakdowns))
    return "\n\n".join(parts)


def slice_sections(entries: list[dict], breakdowns: dict) -> str:
    """The report's paper-slice sections (Markdown)."""
    return "\n\n".join([scale_sections(entries), "## Issue 18's targets on the slice", targets_table(entries),
                         loss_sections(entries, breakdowns)])
