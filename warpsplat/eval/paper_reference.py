"""The seed paper's own figures beside ours (Casadesus Vila, Dai, Gao: "Semantic Segmentation and Depth
Estimation for Real-Time Lunar Surface Mapping Using 3D Gaussian Splatting", arXiv:2603.18218).

Only figures we could read are quoted: the abstract's height accuracy, the numbers the tracker's
issues quote from its Tables 2 and 4, and the Table 5 cells that issue 18 quotes (:data:`TABLE5`); no
other cell is invented here. Its data (LuPNT renders) and ours (warpsplat's simulator) differ, so the
comparison is of orders of magnitude and of which method wins, not of decimals.

``paper_table(entries)`` is a Markdown table: one row per quoted figure, with ours from the ablation
entries of the run (the RAFT-Stereo x estimated-segmentation cell, as the paper maps; RAFT-Stereo x
ground-truth segmentation for the cost of estimated labels).
"""

from __future__ import annotations

from typing import Callable, Optional

from .report import _table, fmt

PAPER_CITATION = "Casadesus Vila, Dai, Gao, arXiv:2603.18218 (2026)"


# The paper's Table 5 (surface metrics at 5 cm of its 3DGS map and its point cloud, 1024x768, 5 cm
# voxels), as issue 18 quotes it: by depth kind (estimated: its RAFT-Stereo), method and metric (m and
# fractions, as ours are stored). With ground-truth depth the issue quotes accuracy and F-score only.
TABLE5 = {
    "estimated": {"3dgs": {"accuracy": 0.054, "precision": 0.643, "recall": 0.686, "fscore": 0.664, "height_error": 0.028},
                  "point_cloud": {"accuracy": 0.090, "precision": 0.478, "recall": 0.688, "fscore": 0.564,
                                  "height_error": 0.035}},
    "ground truth": {"3dgs": {"accuracy": 0.047, "fscore": 0.719}, "point_cloud": {"accuracy": 0.057, "fscore": 0.676}},
}

LEARNED_STEREO = "raft"  # the paper's depth source (RAFT-Stereo); ``raft:DIR`` counts too


def _cell(entries: list[dict], seg_gt: bool) -> Optional[dict]:
    """The scored learned-stereo entry with ground-truth (or estimated) segmentation, or None."""
    for e in entries:
        c = e["cell"]
        if (e["available"] and (c.get("depth_source") or "").split(":")[0] == LEARNED_STEREO
                and (c.get("segmentation_kind") == "ground truth") == seg_gt):
            return e
    return None


def _segmentation_cell(entries: list[dict]) -> Optional[dict]:
    """The entry whose segmentation model's scores the MANet rows show: the learned-stereo one, else any scored
    entry of estimated segmentation (the model's scores on the traverse's frames do not depend on the depth)."""
    return _cell(entries, False) or next((e for e in entries if e["available"] and
                                          e["cell"].get("segmentation_kind") == "estimated"), None)


def _surface(e: Optional[dict], method: str, key: str):
    return e["results"]["methods"][method]["surface"]["overall"].get(key) if e else None


def _perception(e: Optional[dict], kind: str, key: str):
    return ((e or {}).get("results", {}).get("perception") or {}).get(kind, {}).get(key)


def _sub(a, b):
    return a - b if isinstance(a, (int, float)) and isinstance(b, (int, float)) else None


# (what, the paper's figure as written, ours from the entries, how ours is formatted)
ROWS: list[tuple[str, str, Callable[[list[dict]], object], Callable[[object], str]]] = [
    ("3DGS height error, RAFT-Stereo depth and estimated segmentation [cm]", "≈ 3 (abstract)",
     lambda es: _surface(_cell(es, False), "3dgs", "height_error"), lambda x: fmt(x, 100, 2)),
    ("Point cloud height error, same inputs [cm] (the paper: the 3DGS map beats it)", "> 3DGS's",
     lambda es: _surface(_cell(es, False), "point_cloud", "height_error"), lambda x: fmt(x, 100, 2)),
    ("F-score lost to estimated segmentation, 3DGS, RAFT-Stereo depth [points]", "≈ 1",
     lambda es: _sub(_surface(_cell(es, True), "3dgs", "fscore"), _surface(_cell(es, False), "3dgs", "fscore")),
     lambda x: fmt(x, 100)),
    ("Learned stereo δ<1.25 (the paper: its own metric; ours: over all valid ground-truth pixels)", "0.45 (SGBM 0.39)",
     lambda es: _perception(_cell(es, False), "depth", "delta1"), lambda x: fmt(x, 1, 3)),
    ("Learned stereo frames/s", "4.4",
     lambda es: _perception(_cell(es, False), "depth", "fps"), lambda x: fmt(x, 1, 1)),
    ("MANet mean IoU on the traverse's frames [%] (the paper: its spirals test split)", "83.1",
     lambda es: _perception(_segmentation_cell(es), "segmentation", "mean_iou"), lambda x: fmt(x, 100)),
    ("MANet pixel accuracy [%] (the paper: its spirals test split)", "98.8",
     lambda es: _perception(_segmentation_cell(es), "segmentation", "pixel_accuracy"), lambda x: fmt(x, 100)),
    ("MANet frames/s", "154",
     lambda es: _perception(_segmentation_cell(es), "segmentation", "fps"), lambda x: fmt(x, 1, 1)),
]


def paper_table(entries: list[dict]) -> str:
    """The quoted figures of the seed paper beside this run's ("—" where the run has no such cell)."""
    rows = [[what, paper, show(ours(entries))] for what, paper, ours, show in ROWS]
    return (f"The seed paper ({PAPER_CITATION}) beside this run. Different simulators and data: compare "
            "which method wins and the order of magnitude.\n\n" + _table(["Figure", "Paper", "warpsplat"], rows))
