"""The experiment report as Markdown: the seed paper's Table 3 (summary) and Table 6 (per class)
analogues over the ablation cells, a written reading of who wins (:mod:`.reading`), the view metrics,
the perception inputs, the memory table (bytes per attribute) and the figures.

``write_report(path, entries, ...)`` takes the ablation entries of
:func:`~warpsplat.eval.ablation.run_ablation` (or :func:`entry_for` around one run's results);
the tables show only the cells that ran; the others are listed under the summary table with their
reason and how to get them, never with numbers.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Optional

from ..constants import CLASS_NAMES, NATURAL_CLASSES
from .evaluate import VIEW_SEGMENTATION_RULE
from .reading import reading
from .report_format import METHOD_NAMES, _cell_label, _count, _ok, _table, _views, fmt

HOW_TO_GET_MISSING = "register one there and run `warpsplat demo` again: each registered source is mapped"


def entry_for(results: dict, name: Optional[str] = None, wall_seconds: Optional[float] = None) -> dict:
    """An ablation-style entry around one run's :func:`~warpsplat.eval.evaluate.evaluate` results."""
    d, s = results.get("depth_source"), results.get("semantic_source")
    return {"cell": {"depth_kind": _kind(d), "segmentation_kind": _kind(s), "depth_source": d, "semantic_source": s},
            "name": name or Path(results.get("run", "run")).name, "available": True, "reason": "",
            "run_dir": results.get("run"), "wall_seconds": wall_seconds, "results": results}


def _kind(source: Optional[str]) -> str:
    return "ground truth" if source == "gt" else "estimated"


# -- tables ----------------------------------------------------------------------------------------

SUMMARY_HEADER = ["Method", "Depth", "Segmentation", "Acc. [cm]", "Comp. [cm]", "Prec. [%]", "Recall [%]",
                  "F-score [%]", "Height err. [cm]", "LAC score [%]", "3-D mIoU [%]", "View mIoU [%]",
                  "View depth MAE [m]", "Depth coverage [%]", "Elements", "Memory [MB]", "Views/s"]


def summary_table(entries: list[dict], view_set: str = "held_out") -> str:
    """Table 3 analogue: one row per method and ablation cell that ran; the cells that did not are
    listed under it, with their reason and how to get them."""
    rows, missing = [], {}
    for e in entries:
        depth, seg = _cell_label(e)
        if not e["available"]:
            missing.setdefault(e["reason"], []).append(f"{depth} depth x {seg} segmentation")
            continue
        for m in ("point_cloud", "3dgs"):
            r = e["results"]["methods"][m]
            s, v = r["surface"]["overall"], _views(r, view_set)
            rows.append([METHOD_NAMES[m], depth, seg, fmt(s["accuracy"], 100), fmt(s["completeness"], 100),
                         fmt(s["precision"], 100), fmt(s["recall"], 100), fmt(s["fscore"], 100),
                         fmt(s["height_error"], 100, 2), fmt(r["lac"]["score"], 100),
                         fmt(r["semantics_3d"]["mean_iou"], 100), fmt(v["segmentation"]["mean_iou"], 100),
                         fmt(v["depth"]["mae"], 1, 3), fmt(v["depth"]["coverage"], 100), _count(r["count"]),
                         fmt(r["memory"].get("total_bytes"), 1e-6, 2), fmt(r.get("views_per_second"), 1, 1)])
    text = _table(SUMMARY_HEADER, rows)
    if missing:
        text += "\n\nNot run (no numbers are given for them):\n\n" + "\n".join(
            f"- {', '.join(cells)}: {reason}; to get {'them' if len(cells) > 1 else 'it'}, {HOW_TO_GET_MISSING}."
            for reason, cells in missing.items())
    return text


def skipped_frames_note(entries: list[dict]) -> str:
    """One line per run that skipped damaged frames while mapping ("" when none did)."""
    lines = []
    for e in (e for e in entries if e["available"]):
        skipped = e["results"].get("timings", {}).get("skipped_frames") or []
        if skipped:
            depth, seg = _cell_label(e)
            lines.append(f"- {depth} depth x {seg} segmentation: {len(skipped)} damaged frame(s) skipped while "
                         "mapping (not mapped, not scored): "
                         + "; ".join(f"frame {k['frame']} ({k.get('file') or k.get('error')})" for k in skipped))
    return "\n".join(lines)


def view_table(entries: list[dict]) -> str:
    """Depth and segmentation of each method's view, on held-out and on mapped frames."""
    header = ["Method", "Depth", "Segmentation", "Frames", "MAE [m]", "AbsRel", "δ<1.25 [%]", "Coverage [%]",
              "mIoU [%]", "Pixel acc. [%]", "Sky as surface [%]", "Views/s"]
    rows = []
    for e in (e for e in entries if e["available"]):
        depth, seg = _cell_label(e)
        for m in ("point_cloud", "3dgs"):
            r = e["results"]["methods"][m]
            for name in ("held_out", "mapped"):
                v = r["views"].get(name)
                if not v or not v.get("frames"):
                    continue
                d, sg = v["depth"], v["segmentation"]
                rows.append([METHOD_NAMES[m], depth, seg, f"{name.replace('_', '-')} ({v['frames']})",
                             fmt(d["mae"], 1, 3), fmt(d["abs_rel"], 1, 3), fmt(d["delta1"], 100),
                             fmt(d["coverage"], 100), fmt(sg["mean_iou"], 100), fmt(sg["pixel_accuracy"], 100),
                             fmt(v.get("sky_as_surface"), 100), fmt(r.get("views_per_second"), 1, 1)])
    return _table(header, rows)


def perception_table(entries: list[dict]) -> str:
    """The sources the mapper was given, scored on every frame (the paper's depth / segmentation tables)."""
    header = ["Source", "MAE [m]", "AbsRel", "δ<1.25 [%]", "Coverage [%]", "mIoU [%]", "Pixel acc. [%]", "FPS"]
    rows, seen = [], set()
    for e in (e for e in entries if e["available"] and "perception" in e["results"]):
        p = e["results"]["perception"]
        d, s = p["depth"], p["segmentation"]
        if ("depth", d["source"]) not in seen:
            seen.add(("depth", d["source"]))
            rows.append([f"depth: {d['source']}", fmt(d["mae"], 1, 3), fmt(d["abs_rel"], 1, 3), fmt(d["delta1"], 100),
                         fmt(d["coverage"], 100), "", "", fmt(d["fps"], 1, 1)])
        if ("seg", s["source"]) not in seen:
            seen.add(("seg", s["source"]))
            rows.append([f"segmentation: {s['source']}", "", "", "", "", fmt(s["mean_iou"], 100),
                         fmt(s["pixel_accuracy"], 100), fmt(s["fps"], 1, 1)])
    return _table(header, rows)


def per_class_table(entry: dict, view_set: str = "held_out") -> str:
    """Table 6 analogue for one cell: per ground-truth class, each method's surface metrics and IoUs
    (height errors for the natural classes only: the ground-truth DEM has no objects)."""
    methods = ("point_cloud", "3dgs")
    cols = ["Acc. [cm]", "Comp. [cm]", "F-score [%]", "Height err. [cm]", "3-D IoU [%]", "View IoU [%]"]
    natural = {CLASS_NAMES[c] for c in NATURAL_CLASSES}  # the ground-truth DEM describes these only
    header = ["Class", "GT samples"] + [f"{METHOD_NAMES[m]} {c}" for m in methods for c in cols]
    rows = []
    res = entry["results"]["methods"]
    for name in CLASS_NAMES:
        per = {m: res[m]["surface"]["per_class"].get(name) for m in methods}
        view_iou = {m: _views(res[m], view_set)["segmentation"]["iou"].get(name) for m in methods}
        if all(p is None for p in per.values()) and not any(_ok(v) for v in view_iou.values()):
            continue  # e.g. sky: no surface sample and no view IoU (not a scored class)
        n_gt = next((p["n_gt"] for p in per.values() if p), 0)
        row = [name, _count(n_gt)]
        for m in methods:
            p = per[m] or {}
            row += [fmt(p.get("accuracy"), 100), fmt(p.get("completeness"), 100), fmt(p.get("fscore"), 100),
                    fmt(p.get("height_error") if name in natural else None, 100, 2), fmt(res[m]["semantics_3d"]["iou"].get(name), 100),
                    fmt(view_iou[m], 100)]
        rows.append(row)
    return _table(header, rows)


def memory_table(entry: dict) -> str:
    """Bytes per attribute of the 3DGS map and the point cloud (the paper's memory table)."""
    mem = {m: entry["results"]["methods"][m]["memory"] for m in ("3dgs", "point_cloud")}
    header = ["Map", "Attribute", "Values per element", "dtype", "Bytes per element", "Total [MB]"]
    rows = []
    for m, rep in mem.items():
        n = rep.get("num_gaussians", rep.get("num_points", 0))
        for attr, a in rep.get("attributes", {}).items():
            per = math.prod(a["shape"][1:]) if len(a["shape"]) > 1 else 1
            rows.append([METHOD_NAMES[m], attr, str(per), a["dtype"], fmt(a["bytes"] / n if n else None, 1, 0),
                         fmt(a["bytes"], 1e-6, 3)])
        per_el = rep.get("bytes_per_gaussian", rep.get("bytes_per_point"))
        rows.append([METHOD_NAMES[m], f"**all ({_count(n)} elements)**", "", "", f"**{fmt(per_el, 1, 0)}**",
                     f"**{fmt(rep.get('total_bytes'), 1e-6, 3)}**"])
        if "voxel_hash_bytes" in rep:
            rows.append([METHOD_NAMES[m], "voxel hash (front-end, not the map)", "", "", "",
                         fmt(rep["voxel_hash_bytes"], 1e-6, 3)])
    return _table(header, rows)


def dem_table(entries: list[dict]) -> str:
    """Each method's elevation model (the map products' raster) against the natural ground-truth DEM."""
    header = ["Method", "Depth", "Segmentation", "Cell [cm]", "DEM MAE [cm]", "DEM RMSE [cm]", "Median [cm]",
              "Cells scored [%]", "LAC score [%]", "LAC of the means [%]"]
    methods = [(_cell_label(e), m, e["results"]["methods"][m]) for e in entries if e["available"]
               for m in ("point_cloud", "3dgs")]
    rows = [[METHOD_NAMES[m], depth, seg, fmt(r["dem"]["cell_size"], 100, 0), fmt(r["dem"]["mean_abs_error"], 100, 2),
             fmt(r["dem"]["rmse"], 100, 2), fmt(r["dem"]["median_abs_error"], 100, 2), fmt(r["dem"]["coverage"], 100),
             fmt(r["lac"]["score"], 100), fmt(r.get("lac_means", r["lac"])["score"], 100)]
            for (depth, seg), m, r in methods if r.get("dem")]
    return _table(header, rows) if rows else ""


TIMING_RULE = ("Wall times of the job that mapped and scored each run (a demo; a run it kept from an earlier "
               "invocation keeps that one's times): the mapping (the run, its renders and files) and the evaluation "
               "after it. A map resumed from its checkpoint counts the resumed part; '—': not timed by that job "
               "('warpsplat eval' of a run mapped before, or a demo that found the map already done). Process: the "
               "worker process (its pid) of a demo that ran cells side by side, else the torchrun rank (rank 0: "
               "the one process). A demo's stage table at the end sums every stage over every invocation.")


def _process(entry: dict) -> str:
    """The process that mapped and scored a cell: a worker (its pid) or the torchrun rank, and its device."""
    if entry.get("worker_pid"):
        return f"worker pid {entry['worker_pid']} ({entry.get('device')})"
    return f"rank {entry['rank']} ({entry.get('device')})" if entry.get("rank") is not None else "—"


def timing_table(entries: list[dict]) -> str:
    """Each run's counts and speed; its wall time split into the mapping (``map_seconds``: the run
    itself, renders and files included; None when the invocation that scored it found the map done) and
    the scoring after it (``wall_seconds`` less that); an entry without them (no ``cell.json``) shows '—'."""
    header = ["Depth", "Segmentation", "Frames mapped", "Damaged frames skipped", "Gaussians", "Optimiser iterations",
              "Mapping FPS (3DGS)", "Iterations/s", "Mapping wall time [s]", "Evaluation wall time [s]",
              "Process (device)"]
    rows = []
    for e in (e for e in entries if e["available"]):
        t = e["results"]["timings"]
        depth, seg = _cell_label(e)
        mapping, wall = e.get("map_seconds"), e.get("wall_seconds")
        scoring = wall - (mapping or 0.0) if wall is not None else None
        rows.append([depth, seg, _count(t.get("frames_mapped")), _count(len(t.get("skipped_frames") or [])),
                     _count(t.get("gaussians")),
                     _count(t.get("iterations")), fmt(t.get("frames_per_second"), 1, 2),
                     fmt(t.get("iterations_per_second"), 1, 2), fmt(mapping, 1, 0), fmt(scoring, 1, 0),
                     _process(e)])
    return _table(header, rows)


# -- the document ----------------------------------------------------------------------------------

def _rel(path, base: Path) -> str:
    return Path(os.path.relpath(Path(path).resolve(), base.resolve())).as_posix()


def write_report(path, entries: list[dict], title: str = "warpsplat report", intro: str = "",
                 figures: Optional[dict] = None, notes: Optional[list[str]] = None, sections: str = "") -> Path:
    """Write the Markdown report; ``figures`` maps an entry name to ``{figure name: png path}``
    (linked relative to the report), ``notes`` are extra bullet points (settings, caveats), ``sections``
    Markdown put after the intro (e.g. the paper slice's comparison)."""
    path = Path(path)
    if not isinstance(entries, list) or not entries:
        raise ValueError("entries must be a non-empty list of ablation entries")
    available = [e for e in entries if e["available"]]
    if not available:
        raise ValueError("entries holds no available (scored) cell to report")
    main = next((e for e in available if e["cell"].get("depth_source") == "gt"
                 and e["cell"].get("semantic_source") == "gt"), available[0])
    r0 = main["results"]
    parts = [f"# {title}", intro.strip(), sections.strip(),
             "## Summary (the paper's Table 3)",
             f"Surface metrics against the ground-truth surface samples at a {r0['threshold'] * 100:g} cm "
             "threshold; height error against the ground-truth DEM of the natural surface; LAC score: 15 cm "
             "cells with height error under 5 cm, over the seen natural area. View metrics on the "
             f"{'held-out (novel)' if r0['frames']['held_out'] else 'mapped'} frames, depth up to "
             f"{r0['max_range']:g} m. Point-cloud views are one pixel a point (nearest point per pixel, so "
             "occluded points show through the gaps between near ones); 3DGS views are dense renders. "
             + VIEW_SEGMENTATION_RULE,
             summary_table(entries), skipped_frames_note(entries),
             "## Reading: 3DGS against the point cloud",
             "Written from the scores (as the tables print them; views on the "
             f"{'held-out' if r0['frames']['held_out'] else 'mapped'} frames, DEM MAE from the elevation models "
             "below); each pair gives 3DGS's value first.", reading(entries),
             "## Views: depth and segmentation of each map, held-out vs mapped frames",
             "Segmentation (mIoU, pixel accuracy) by the rule stated above the summary table; 'sky as surface': "
             "the fraction of ground-truth sky pixels where the view shows a surface.", view_table(entries),
             "## Perception inputs (what the mapper was given, every frame)", perception_table(entries),
             "## Elevation models (the exported DEM raster of each map against the ground-truth DEM)",
             dem_table(entries),
             "## Timing", TIMING_RULE, timing_table(entries)]
    for e in available:
        depth, seg = _cell_label(e)
        parts += [f"## Per class (the paper's Table 6): {depth} depth, {seg} segmentation", per_class_table(e)]
    parts += ["## Memory: bytes per attribute "
              f"({_cell_label(main)[0]} depth, {_cell_label(main)[1]} segmentation)", memory_table(main)]
    if figures:
        base = path.parent
        parts.append("## Figures")
        for e in available:
            figs = figures.get(e["name"], {})
            if not figs:
                continue
            depth, seg = _cell_label(e)
            parts.append(f"### {depth} depth, {seg} segmentation")
            parts += [f"**{k.replace('_', ' ')}**\n\n![{k}]({_rel(p, base)})" for k, p in figs.items()]
    if notes:
        parts += ["## Notes"] + ["\n".join(f"- {n}" for n in notes)]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n\n".join(p for p in parts if p) + "\n")
    return path
