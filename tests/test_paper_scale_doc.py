"""benchmarks/paper_scale_doc.py: the whole traverse's report brought into the docs from the tar a GPU
machine packed: the sections a report written before them lacks, where it ran, the figures kept."""

from __future__ import annotations

import io
import json
import tarfile

import cv2
import numpy as np
import pytest

from benchmark_scripts import load_script


def _surface(acc, prec, rec, f, h):
    return {"surface": {"overall": {"accuracy": acc, "precision": prec, "recall": rec, "fscore": f,
                                    "height_error": h}}}


CELL = {"cell": {"depth_kind": "estimated", "segmentation_kind": "estimated", "depth_source": "sgbm",
                 "semantic_source": "manet"}, "name": "depth-sgbm_seg-manet", "available": True,
        "results": {"methods": {"3dgs": {**_surface(0.03, 0.9, 0.86, 0.88, 0.029), "lac": {"score": 0.88}},
                                "point_cloud": {**_surface(0.07, 0.7, 0.88, 0.78, 0.085), "lac": {"score": 0.85}}},
                    "perception": {"segmentation": {"mean_iou": 0.687, "pixel_accuracy": 0.959, "fps": 11.5}}}}
FIGURES = """## Figures

### estimated (sgbm) depth, estimated (manet) segmentation

**top down**

![top_down](figures/depth-sgbm_seg-manet_top_down.png)

**losses**

![losses](runs/depth-sgbm_seg-manet/losses.png)

**final holdout views**

![final_holdout_views](runs/depth-sgbm_seg-manet/renders/final_holdout_views.png)

## Notes

- a note

## The seed paper's figures beside ours

An old table.

| Figure | Paper | warpsplat |
|---|---|---|
| MANet mean IoU on the traverse's frames [%] (the paper: its spirals test split) | 83.1 | — |

## Wall time and peak memory of each stage

a table
"""


def _tar(path, report: str, cells=(CELL,)):
    png = cv2.imencode(".png", np.full((8, 8, 3), 128, np.uint8))[1].tobytes()
    files = {"report.md": report.encode(), "ablation.json": json.dumps({"cells": list(cells)}).encode(),
             "figures/depth-sgbm_seg-manet_top_down.png": png, "runs/depth-sgbm_seg-manet/losses.png": png,
             "runs/depth-sgbm_seg-manet/renders/final_holdout_views.png": png}
    with tarfile.open(path, "w:gz") as t:
        for name, data in files.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            t.addfile(info, io.BytesIO(data))
    return path


REPORT = "# warpsplat demo: the 'paper' lunar traverse\n\nSynthetic traverse.\n\n## Summary (the paper's Table 3)\n\n" \
         "| a |\n|---|\n\n" + FIGURES


def test_an_older_report_gets_the_sections_where_it_ran_and_its_figures_beside_it(tmp_path):
    psd = load_script("paper_scale_doc")
    doc = psd.paper_scale_doc(_tar(tmp_path / "paper_report.tar.gz", REPORT), "a test card", tmp_path / "docs" / "x.md")
    text = doc.read_text()
    lines = text.splitlines()
    assert lines[0] == "# warpsplat demo: the 'paper' lunar traverse" and "on a test card" in lines[2]
    # the sections before the summary, once
    assert text.index("## Table 5: ours beside the seed paper's") < text.index("## Issue 29's targets") \
        < text.index("## Summary (the paper's Table 3)")
    assert "| estimated (sgbm) | estimated (manet) | 3DGS exported DEM's LAC >= the point cloud's + 5 points | 88.0 " \
           "against 85.0 % (3.0 points) | **no** |" in text
    # the kept figures copied and linked beside the doc (the render as JPEG); the losses plot left out
    images = tmp_path / "docs" / "images" / "x"
    assert sorted(p.name for p in images.iterdir()) == ["depth-sgbm_seg-manet_final_holdout_views.jpg",
                                                        "depth-sgbm_seg-manet_top_down.png"]
    assert "![top_down](images/x/depth-sgbm_seg-manet_top_down.png)" in text
    assert "![final_holdout_views](images/x/depth-sgbm_seg-manet_final_holdout_views.jpg)" in text
    assert "losses" not in text and "runs/" not in text
    assert cv2.imread(str(images / "depth-sgbm_seg-manet_final_holdout_views.jpg")).shape == (8, 8, 3)
    # the seed paper's figures drawn again by today's rules: the model's scores from the estimated-segmentation cell
    assert "An old table" not in text
    assert "| MANet mean IoU on the traverse's frames [%] (the paper: its spirals test split) | 83.1 | 68.7 |" in text
    assert "## Notes\n\n- a note\n" in text and text.endswith("## Wall time and peak memory of each stage\n\na table\n")


def test_a_report_that_has_the_sections_keeps_them_once(tmp_path):
    psd = load_script("paper_scale_doc")
    first = psd.paper_scale_doc(_tar(tmp_path / "a.tar.gz", REPORT), "a card", tmp_path / "a.md").read_text()
    body = first.split("\n", 3)[3]  # without the title and the line saying where it ran
    again = psd.paper_scale_doc(_tar(tmp_path / "b.tar.gz", "# title\n" + body), "a card", tmp_path / "b.md")
    assert again.read_text().count("## Table 5") == 1


def test_a_tar_that_is_not_a_demo_report_is_refused_by_name(tmp_path):
    psd = load_script("paper_scale_doc")
    with pytest.raises(ValueError, match="bad.tar.gz.*no '## Summary"):
        psd.paper_scale_doc(_tar(tmp_path / "bad.tar.gz", "# a report\n\nno tables\n"), "a card", tmp_path / "c.md")
    with tarfile.open(tmp_path / "empty.tar.gz", "w:gz"):
        pass
    with pytest.raises(FileNotFoundError, match="empty.tar.gz: no report.md"):
        psd.paper_scale_doc(tmp_path / "empty.tar.gz", "a card", tmp_path / "d.md")
