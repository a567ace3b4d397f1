"""The report's written reading: from the scores, where the 3DGS map beats the point cloud and where it
loses, metric by metric over the cells, then cell by cell. Values are compared as the tables print
them (a difference the tables do not show is a tie)."""

from __future__ import annotations

from .report_format import _cell_label, _ok, _views

# name, the value of a method's results (and views), scale, decimals, unit, whether higher is better
COMPARED = (
    ("F-score", lambda r, v: r["surface"]["overall"]["fscore"], 100, 1, "%", True),
    ("accuracy", lambda r, v: r["surface"]["overall"]["accuracy"], 100, 1, " cm", False),
    ("completeness", lambda r, v: r["surface"]["overall"]["completeness"], 100, 1, " cm", False),
    ("height error", lambda r, v: r["surface"]["overall"]["height_error"], 100, 2, " cm", False),
    ("DEM MAE", lambda r, v: (r.get("dem") or {}).get("mean_abs_error"), 100, 2, " cm", False),
    ("LAC score", lambda r, v: r["lac"]["score"], 100, 1, "%", True),
    ("3-D mIoU", lambda r, v: r["semantics_3d"]["mean_iou"], 100, 1, "%", True),
    ("view mIoU", lambda r, v: v["segmentation"]["mean_iou"], 100, 1, "%", True),
    ("view depth MAE", lambda r, v: v["depth"]["mae"], 1, 3, " m", False),
)


def comparisons(entry: dict, view_set: str = "held_out") -> list[tuple[str, str, str]]:
    """``(metric, winner, text)`` for each metric both methods of ``entry`` have: the winner ``"3dgs"``,
    ``"point_cloud"`` or ``"tie"``; the text as ``"F-score 45.1% against 40.2%"`` (3DGS's value first)."""
    methods = entry["results"]["methods"]
    gs, pc = methods["3dgs"], methods["point_cloud"]
    out = []
    for name, value, scale, digits, unit, higher in COMPARED:
        a, b = value(gs, _views(gs, view_set)), value(pc, _views(pc, view_set))
        if not (_ok(a) and _ok(b)):
            continue
        a, b = round(a * scale, digits), round(b * scale, digits)
        winner = "tie" if a == b else ("3dgs" if (a > b) == higher else "point_cloud")
        out.append((name, winner, f"{name} {a:.{digits}f}{unit} against {b:.{digits}f}{unit}"))
    return out


def _by_metric(cells: list[list[tuple[str, str, str]]]) -> list[str]:
    """One sentence per method: the metrics it wins, with the share of the cells where it does."""
    names = [c[0] for c in COMPARED]
    lines = []
    for method, label in (("3dgs", "3DGS beats the point cloud"), ("point_cloud", "The point cloud beats 3DGS")):
        won = []
        for name in names:
            scored = [w for cell in cells for m, w, _ in cell if m == name]
            wins = scored.count(method)
            if wins:
                won.append(f"{name} ({'every cell' if wins == len(scored) else f'{wins} of {len(scored)} cells'})")
        lines.append(f"{label} on {', '.join(won)}." if won else f"{label} on no metric.")
    return lines


def reading(entries: list[dict], view_set: str = "held_out") -> str:
    """The written reading of the cells that ran ("" when none did): who wins each metric, then per cell
    where 3DGS wins and where it loses, with both values (3DGS first)."""
    available = [e for e in entries if e["available"]]
    cells = [comparisons(e, view_set) for e in available]
    if not any(cells):
        return ""
    lines = _by_metric(cells) + [""]
    for e, cell in zip(available, cells):
        depth, seg = _cell_label(e)
        parts = []
        for method, verb in (("3dgs", "3DGS wins on"), ("point_cloud", "it loses on"), ("tie", "level on")):
            texts = [name if method == "tie" else text for name, w, text in cell if w == method]
            if texts:
                parts.append(f"{verb} {', '.join(texts)}")
        lines.append(f"- {depth} depth x {seg} segmentation: {'; '.join(parts)}.")
    return "\n".join(lines)
