"""The report's written reading says who wins each metric and, per cell, where 3DGS beats the point cloud
and where it loses, from the scores as the tables print them; the stage table labels its memory columns."""

from __future__ import annotations

from warpsplat.eval.reading import comparisons, reading


def _method(fscore, height_error, dem_mae, miou_3d, view_miou=0.5, depth_mae=0.2):
    return {"surface": {"overall": {"fscore": fscore, "accuracy": 0.05, "completeness": 0.2,
                                    "height_error": height_error}},
            "dem": {"mean_abs_error": dem_mae}, "lac": {"score": 0.5}, "semantics_3d": {"mean_iou": miou_3d},
            "views": {"held_out": {"frames": 2, "segmentation": {"mean_iou": view_miou}, "depth": {"mae": depth_mae}}}}


def _entry(depth, seg, gs, pc):
    kind = {"gt": "ground truth"}
    return {"name": f"depth-{depth}_seg-{seg}", "available": True, "reason": "",
            "cell": {"depth_kind": kind.get(depth, "estimated"), "depth_source": depth,
                     "segmentation_kind": kind.get(seg, "estimated"), "semantic_source": seg},
            "results": {"methods": {"3dgs": gs, "point_cloud": pc}}}


# the demo's cell of exact depth and MANet (issue 33): 3DGS wins F-score and the views, loses 3-D mIoU,
# height error and DEM MAE
DEMO_CELL = _entry("gt", "manet", _method(0.473, 0.0032, 0.0103, 0.325, view_miou=0.441, depth_mae=0.152),
                   _method(0.471, 0.0014, 0.0018, 0.393, view_miou=0.275, depth_mae=1.250))


def test_a_cell_names_where_3dgs_wins_and_where_it_loses_with_both_values():
    won = {name: (winner, text) for name, winner, text in comparisons(DEMO_CELL)}
    assert won["3-D mIoU"] == ("point_cloud", "3-D mIoU 32.5% against 39.3%")
    assert won["height error"] == ("point_cloud", "height error 0.32 cm against 0.14 cm")
    assert won["DEM MAE"] == ("point_cloud", "DEM MAE 1.03 cm against 0.18 cm")
    assert won["F-score"][0] == won["view mIoU"][0] == won["view depth MAE"][0] == "3dgs"
    assert won["accuracy"][0] == won["LAC score"][0] == "tie"  # the same values


def test_the_reading_counts_each_metrics_wins_over_the_cells_and_leaves_out_what_is_missing():
    other = _entry("sgbm", "gt", _method(0.265, 0.0722, None, 0.605), _method(0.238, 0.1339, None, 0.586))
    unavailable = {"name": "x", "available": False, "reason": "no model", "cell": DEMO_CELL["cell"]}
    text = reading([DEMO_CELL, other, unavailable])
    lines = text.splitlines()
    assert lines[0].startswith("3DGS beats the point cloud on F-score (every cell), height error (1 of 2 cells)")
    assert "3-D mIoU (1 of 2 cells)" in lines[0]
    assert lines[1].startswith("The point cloud beats 3DGS on height error (1 of 2 cells), DEM MAE (every cell)")
    cells = [line for line in lines if line.startswith("- ")]
    assert len(cells) == 2  # the cell that did not run has no line
    assert cells[0].startswith("- ground truth (gt) depth x estimated (manet) segmentation: 3DGS wins on F-score")
    assert "it loses on height error 0.32 cm against 0.14 cm, DEM MAE 1.03 cm against 0.18 cm, 3-D mIoU" in cells[0]
    assert cells[0].endswith("level on accuracy, completeness, LAC score.")
    assert "DEM MAE" not in cells[1]  # no DEM scored in that cell: not compared


def test_no_cell_that_ran_gives_no_reading():
    assert reading([{"name": "x", "available": False, "reason": "no model", "cell": DEMO_CELL["cell"]}]) == ""


def test_the_stage_table_says_its_host_memory_is_a_running_peak(tmp_path):
    from warpsplat.stages import StageLog

    log = StageLog(tmp_path / "stages.json")
    with log.stage("simulate"):
        pass
    header = log.table().splitlines()[0]
    assert "host memory, running peak (GiB)" in header and "GPU memory, the stage's peak (GiB)" in header
