"""Figures name a run by its sources in a reader's words, and the breakdown's range picture draws what
it is given."""

from __future__ import annotations

import matplotlib.image as mpimg

from warpsplat.eval.breakdown_figure import range_precision_figure, range_rows
from warpsplat.eval.titles import run_title, source_words, sources_title, titled


def test_sources_read_as_words():
    assert sources_title("sgbm", "manet") == "SGBM depth, MANet labels"
    assert sources_title("gt", "gt") == "ground-truth depth, ground-truth labels"
    assert source_words("raft") == "RAFT-Stereo" and source_words("raft:runs/models/stereo1") == "RAFT-Stereo (stereo1)"
    assert source_words("mono:small") == "monocular (small)" and source_words("model:runs/seg/zoo/unet") == "model unet"
    assert source_words("something-new") == "something-new"


def test_a_run_is_titled_by_its_settings_else_by_the_fallback():
    assert run_title({"depth_source": "bm", "semantic_source": "gt"}) == "block-matching depth, ground-truth labels"
    assert run_title({}, "depth-bm_seg-gt") == "depth-bm_seg-gt"
    assert titled("SGBM depth, MANet labels", "from above") == "SGBM depth, MANet labels: from above"
    assert titled("", "from above") == "from above"


def test_the_range_figure_draws_each_method_and_leaves_out_the_unseen_bin(tmp_path):
    def rows(p):
        return [{"bin": b, "precision": p, "rec_share": 0.5, "recall": 0.8, "gt_share": 0.5}
                for b in ("0-5 m", ">= 5 m", "unseen")]

    kept = range_rows({"3dgs": {"range": rows(0.9)}, "point_cloud": {"range": rows(0.7)}})
    assert list(kept) == ["3dgs", "point_cloud"] and [r["bin"] for r in kept["3dgs"]] == ["0-5 m", ">= 5 m"]
    path = range_precision_figure(tmp_path / "r.png", kept, "SGBM depth, MANet labels: by range")
    assert mpimg.imread(path).shape[0] > 200
