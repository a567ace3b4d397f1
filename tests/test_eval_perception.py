"""The evaluation's perception scores (``evaluate.score_perception``): the first frames timed one at a time,
the rest perceived side by side, with the scores of a sequential pass; a damaged frame is named."""

from __future__ import annotations

import shutil

import pytest

import warpsplat.eval.evaluate as evaluate
from warpsplat.dataset import DatasetError, TraverseDataset


def _without_fps(scores: dict) -> dict:
    return {part: {k: v for k, v in s.items() if k != "fps"} for part, s in scores.items()}


def test_side_by_side_perception_scores_what_a_sequential_pass_does(tiny_traverse, monkeypatch):
    monkeypatch.setattr(evaluate, "PERCEPTION_TIMED_FRAMES", 2)  # the tiny traverse has 5 frames: 3 side by side
    ds = TraverseDataset(tiny_traverse)
    frames = list(range(len(ds)))
    sequential = evaluate.score_perception(ds, "sgbm", "gt", frames, threads=0)
    for threads in (1, 3):
        side_by_side = evaluate.score_perception(ds, "sgbm", "gt", frames, threads=threads)
        assert _without_fps(side_by_side) == _without_fps(sequential)
        assert side_by_side["depth"]["fps"] > 0 and side_by_side["segmentation"]["fps"] > 0
    assert 0 < sequential["depth"]["coverage"] < 1 and sequential["segmentation"]["mean_iou"] == 1.0
    assert 1 <= evaluate.perception_threads() <= evaluate.PERCEPTION_EVAL_THREADS


def test_a_damaged_frame_among_the_side_by_side_ones_is_named(tiny_traverse, tmp_path, monkeypatch):
    monkeypatch.setattr(evaluate, "PERCEPTION_TIMED_FRAMES", 1)
    data = tmp_path / "data"
    shutil.copytree(tiny_traverse, data)
    ds = TraverseDataset(data)
    damaged = next(p for p in sorted((data / "left").iterdir()) if p.name.startswith("000003"))
    damaged.write_bytes(b"not an image")
    with pytest.raises(DatasetError, match=damaged.name):
        evaluate.score_perception(ds, "gt", "gt", list(range(len(ds))), threads=2)
