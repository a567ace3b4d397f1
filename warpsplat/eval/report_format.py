"""The report's number formatting, table layout and cell labels, shared by its tables
(:mod:`.report`), its written reading (:mod:`.reading`) and the slice's tables (:mod:`.paper_slice`)."""

from __future__ import annotations

import math

METHOD_NAMES = {"point_cloud": "Point cloud", "3dgs": "3DGS"}


# -- number formatting -----------------------------------------------------------------------------

def _ok(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def fmt(x, scale: float = 1.0, digits: int = 1) -> str:
    """``x * scale`` with ``digits`` decimals; "—" for None / NaN (a metric with nothing to score)."""
    return f"{x * scale:.{digits}f}" if _ok(x) else "—"


def _count(x) -> str:
    return f"{int(x):,}" if _ok(x) else "—"


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _cell_label(entry: dict) -> tuple[str, str]:
    c = entry["cell"]
    depth = f"{c['depth_kind']} ({c['depth_source']})" if c.get("depth_source") else c["depth_kind"]
    seg = f"{c['segmentation_kind']} ({c['semantic_source']})" if c.get("semantic_source") else c["segmentation_kind"]
    return depth, seg


def _views(method: dict, view_set: str) -> dict:
    """The view scores of ``view_set``, falling back to the mapped frames when none were held out."""
    views = method["views"]
    v = views.get(view_set)
    return v if v and v.get("frames") else views.get("mapped", v)
