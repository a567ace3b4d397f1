"""The seed paper's figures beside a run's: each row takes ours from the right ablation cell."""

from warpsplat.eval.paper_reference import paper_table


def _entry(depth, seg, height_3dgs, height_pc, f_3dgs, delta1=0.8, miou=0.7):
    surface = lambda h, f: {"surface": {"overall": {"height_error": h, "fscore": f}}}  # noqa: E731
    kind = "ground truth" if seg == "gt" else "estimated"
    return {"cell": {"depth_source": depth, "semantic_source": seg, "segmentation_kind": kind}, "available": True,
            "results": {"methods": {"3dgs": surface(height_3dgs, f_3dgs), "point_cloud": surface(height_pc, 0.1)},
                        "perception": {"depth": {"delta1": delta1, "fps": 25.0},
                                       "segmentation": {"mean_iou": miou, "pixel_accuracy": 0.97, "fps": 120.0}}}}


def _row(table: str, start: str) -> list[str]:
    line = next(ln for ln in table.splitlines() if ln.startswith(f"| {start}"))
    return [c.strip() for c in line.strip("|").split("|")]


def test_rows_come_from_the_learned_stereo_cells():
    """RAFT-Stereo's cells, as the paper maps, even where other estimated depth sources ran (listed first)."""
    entries = [_entry("gt", "gt", 0.01, 0.02, 0.9), _entry("bm", "manet", 0.2, 0.3, 0.1, delta1=0.2, miou=0.1),
               _entry("bm", "gt", 0.2, 0.3, 0.3), _entry("raft:/models/raft", "gt", 0.03, 0.05, 0.60),
               _entry("raft", "manet", 0.0312, 0.0456, 0.55, delta1=0.912, miou=0.801)]
    t = paper_table(entries)
    assert _row(t, "3DGS height error")[1:] == ["≈ 3 (abstract)", "3.12"]
    assert _row(t, "Point cloud height error")[2] == "4.56"
    assert _row(t, "F-score lost")[2] == "5.0", "F(raft x gt) - F(raft x manet) in points"
    assert _row(t, "Learned stereo δ")[2] == "0.912"
    assert _row(t, "MANet mean IoU")[2] == "80.1"


def test_missing_cells_show_a_dash():
    t = paper_table([_entry("gt", "gt", 0.01, 0.02, 0.9)])
    assert _row(t, "3DGS height error")[2] == "—"
    assert _row(t, "F-score lost")[2] == "—"


def test_the_segmentation_rows_come_from_any_estimated_segmentation_cell_without_learned_stereo():
    """The model's scores on the traverse's frames: the same whichever depth its cell mapped with."""
    t = paper_table([_entry("gt", "gt", 0.01, 0.02, 0.9), _entry("sgbm", "manet", 0.03, 0.08, 0.88, miou=0.687)])
    assert _row(t, "MANet mean IoU")[2] == "68.7" and _row(t, "MANet frames/s")[2] == "120.0"
    assert _row(t, "Learned stereo δ")[2] == "—" and _row(t, "3DGS height error")[2] == "—"
