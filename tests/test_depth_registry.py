"""The depth sources end to end: registry names, RAFT's unsure-pixel logic with an oracle network on the
synthetic pair of test_depth_sgbm, ``warpsplat bench-depth`` and ``warpsplat map --depth`` with every
kind of estimator on the tiny traverse."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import torch

from test_depth_sgbm import BASELINE, BOX, BOX_DEPTH, FX, H, W, make_frame, synthetic_pair
from warpsplat.cli import main
from warpsplat.dataset import TraverseDataset
from warpsplat.perception.block_matching import BMDepth
from warpsplat.perception.depth import DEPTH_ESTIMATORS, depth_source, make_depth_estimator
from warpsplat.perception.mono.small_model import build_small_model, save_small_model
from warpsplat.perception.raft_stereo import io
from warpsplat.perception.raft_stereo.config import TINY
from warpsplat.perception.raft_stereo.estimator import RaftStereoDepth
from warpsplat.perception.raft_stereo.model import RAFTStereo

MAP_ARGS = ["--voxel-size", "0.2", "--iterations-per-frame", "1", "--final-iterations", "1", "--mode", "sync",
            "--device", "cpu", "--max-frames", "3", "--no-progress"]


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """Folders of an untrained tiny RAFT-Stereo and an untrained tiny monocular model."""
    root = tmp_path_factory.mktemp("models")
    torch.manual_seed(0)
    io.save(RAFTStereo(TINY), root / "raft")
    save_small_model(build_small_model("tiny"), root / "mono", {})
    return root / "raft", root / "mono"


def test_names():
    assert {"gt", "sgbm", "bm", "raft"} <= set(DEPTH_ESTIMATORS)
    assert isinstance(make_depth_estimator("bm"), BMDepth)
    for ok in ("gt", "bm", "raft:/some/dir", "mono:small", "mono:/x/y"):
        assert depth_source(ok) == ok
    for bad in ("lidar", "mono", "mono:", "bm:3", "raft:"):
        with pytest.raises(ValueError) as err:
            depth_source(bad)
        assert all(name in str(err.value) for name in ("gt", "sgbm", "bm", "raft", "mono:small", "raft:DIR",
                                                       "mono:DIR")), err.value
    with pytest.raises(FileNotFoundError, match="no model folder there"):
        make_depth_estimator("raft:/no/such/model")


def _right_disparity(d_box):
    """Disparity of what each right-image pixel sees in the synthetic scene.  # [H, W]"""
    v, u = np.mgrid[0:H, 0:W].astype(np.float32)
    d_bg = 12.0 + 8.0 * (v + 0.5) / H
    x = u + d_box
    in_box = (x >= BOX[0]) & (x < BOX[1]) & (v >= BOX[2]) & (v < BOX[3])
    return np.where(in_box, d_box, d_bg).astype(np.float32)


def test_raft_marks_occlusions_and_out_of_view_nan(models):
    """With a network that returns the exact disparities of both views, the estimator's depth is exact
    where the right camera sees the same point and NaN where it does not (occlusion, out of view)."""
    left, right, d_gt, occluded, out_of_view, _ = synthetic_pair(noise=0.0)
    est = RaftStereoDepth(models[0], device="cpu")
    d_right = _right_disparity(FX * BASELINE / BOX_DEPTH)
    calls = []

    def oracle(lefts, rights, iters, amp):
        calls.append(lefts.shape)
        return torch.from_numpy(np.stack([d_gt, d_right[:, ::-1]]).astype(np.float32))

    est.model.disparity = oracle
    depth = est(make_frame(left, right)).numpy()
    assert calls == [(2, 3, H, W)]  # one batch: the pair and its flipped, swapped twin
    valid = np.isfinite(depth)
    u = np.arange(W)[None, :]
    outside = u + 0.5 - d_gt < 0  # the match's centre falls left of the right image (pixel centres at +0.5)
    assert outside.sum() > 500 and (outside <= out_of_view).all()
    assert not valid[occluded].any() and not valid[outside].any()
    keep = ~occluded & ~out_of_view
    assert valid[keep].mean() > 0.99  # only rounding at the box's edges may disagree
    np.testing.assert_allclose(depth[valid], (FX * BASELINE / d_gt)[valid], rtol=1e-6)
    est.keep_outside = True
    kept = np.isfinite(est(make_frame(left, right)).numpy())
    assert kept[outside].all() and not kept[occluded].any()
    est.lr_check, est.keep_outside = False, False
    est.model.disparity = lambda lefts, rights, iters, amp: torch.from_numpy(d_gt[None].astype(np.float32))
    no_check = np.isfinite(est(make_frame(left, right)).numpy())
    assert no_check[occluded].all() and not no_check[outside].any()


def test_raft_bad_inputs(models):
    left, right, *_ = synthetic_pair(noise=0.0)
    est = RaftStereoDepth(models[0], device="cpu")
    with pytest.raises(ValueError, match="right"):
        est(make_frame(left, None))
    with pytest.raises(ValueError, match="right"):
        est(make_frame(left, right[:-4]))
    with pytest.raises(ValueError, match="iters"):
        RaftStereoDepth(models[0], iters=0)
    with pytest.raises(FileNotFoundError, match="no model folder there"):
        RaftStereoDepth(models[0].parent / "nothing")


def test_bench_depth_table(tiny_traverse, models, tmp_path):
    out = tmp_path / "table"
    code = main(["bench-depth", str(tiny_traverse), "--methods", "gt", "bm", "sgbm", f"raft:{models[0]}",
                 f"mono:{models[1]}", "--out", str(out), "--device", "cpu", "--no-progress"])
    assert code == 0
    rows = {r["method"]: r for r in json.loads(out.with_suffix(".json").read_text())["rows"]}
    gt = rows["gt"]
    assert gt["mae"] == 0 and gt["coverage"] == 1 and gt["delta1_all"] == 1 and gt["parameters"] == 0
    assert 0 < rows["sgbm"]["coverage"] < 1 and rows["bm"]["fps"] > 0
    raft = rows[f"raft:{models[0]}"]
    assert raft["parameters"] == sum(p.numel() for p in RAFTStereo(TINY).parameters())
    assert raft["delta1_all"] == pytest.approx(raft["delta1"] * raft["coverage"])
    mono = rows[f"mono:{models[1]}"]  # 64x48 frames are too small for ORB: every fit fails, and says so
    assert mono["warnings"] == 5 and mono["coverage"] == 0 and mono["n_valid_gt"] == gt["n_valid_gt"]
    table = out.with_suffix(".md").read_text()
    assert table.count("\n| ") == 2 + 5 and "δ<1.25 (all valid)" in table  # header, rule, 5 methods


@pytest.mark.parametrize("kind", ["bm", "raft", "mono"])
def test_map_runs_with_each_estimator(tiny_traverse, models, tmp_path, kind):
    source = {"bm": "bm", "raft": f"raft:{models[0]}", "mono": f"mono:{models[1]}"}[kind]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code = main(["map", str(tiny_traverse), "--out", str(tmp_path / "run"), "--depth", source, *MAP_ARGS])
    assert code == 0
    assert json.loads((tmp_path / "run" / "run.json").read_text())["depth_source"] == source
    empty = [w for w in caught if "the map is empty" in str(w.message)]
    gaussians = json.loads((tmp_path / "run" / "timings.json").read_text())["gaussians"]
    if kind == "mono":  # 64x48 frames are too small for ORB: every scale fit fails (each says so), no depth, no map
        assert any(issubclass(w.category, RuntimeWarning) for w in caught)
        assert gaussians == 0 and len(empty) == 1
    else:
        assert gaussians > 0 and empty == []


def test_make_depth_data_and_train_stereo_cli(tmp_path):
    """Training data with a random baseline, kept on a re-run; two CLI training calls (the second resumes)."""
    from warpsplat.dataset import SpiralsDataset
    from warpsplat.perception.depth_data import BASELINE_RANGE

    data = tmp_path / "data"
    assert main(["make-depth-data", "--out", str(data), "--preset", "tiny", "--spirals", "1", "--no-progress",
                 "--device", "cpu"]) == 0
    seq = SpiralsDataset(data / "spirals_00", "train").sequences[0]
    assert BASELINE_RANGE[0] <= seq.baseline <= BASELINE_RANGE[1] and seq.baseline != 0.3
    stamp = (data / "spirals_00" / "meta.json").stat().st_mtime_ns
    assert main(["make-depth-data", "--out", str(data), "--preset", "tiny", "--spirals", "1", "--no-progress"]) == 0
    assert (data / "spirals_00" / "meta.json").stat().st_mtime_ns == stamp  # written sets are kept
    args = ["train-stereo", str(data), "--out", str(tmp_path / "m"), "--preset", "tiny", "--steps", "3",
            "--batch-size", "1", "--crop", "48x32", "--workers", "0", "--device", "cpu", "--no-progress"]
    assert main(args + ["--max-minutes", "1e-9"]) == 0  # the budget ends before the first step
    card = json.loads((tmp_path / "m" / "card.json").read_text())
    assert card["training"]["steps_done"] == 0 and not card["training"]["complete"]
    assert card["training"]["crop"] == [32, 48]  # --crop WxH, kept as (h, w)
    assert main(args) == 0
    card = json.loads((tmp_path / "m" / "card.json").read_text())
    assert card["training"]["steps_done"] == 3 and card["training"]["complete"]
    assert card["training"]["validation"]["frames"] > 0 and card["weights"]["parameters"] > 0
    est = make_depth_estimator(f"raft:{tmp_path / 'm'}", device="cpu")
    assert est(seq[0]).shape == (seq.height, seq.width)


def test_shipped_raft_model(tiny_traverse):
    """The model in the package loads from its card, fits the size budget and marks unsure pixels NaN.
    (Its accuracy is the card's validation; the estimator's logic is tested with the oracle above.)"""
    from warpsplat.constants import RAFT_MODEL
    from warpsplat.perception.model_dir import packaged_model

    folder = packaged_model(RAFT_MODEL)
    card = json.loads((folder / "card.json").read_text())
    assert card["kind"] == "raft-stereo" and card["training"]["steps_done"] > 0 and card["weights"]["dtype"] == "float16"
    assert (folder / "weights.pt").stat().st_size <= 20e6
    est = make_depth_estimator("raft", device="cpu")
    assert est.num_parameters() == card["weights"]["parameters"]
    depth = est(TraverseDataset(tiny_traverse)[2])
    valid = torch.isfinite(depth)
    assert 0 < valid.float().mean() < 1 and (depth[valid] > 0).all()


def test_shipped_mono_model(tiny_traverse):
    """The small monocular model in the package loads as ``mono:small`` and fits the size budget."""
    from warpsplat.constants import MONO_MODEL
    from warpsplat.perception.model_dir import packaged_model

    folder = packaged_model(MONO_MODEL)
    card = json.loads((folder / "card.json").read_text())
    assert card["kind"] == "mono-depth" and card["training"]["complete"] and card["weights"]["dtype"] == "float16"
    assert (folder / "model.safetensors").stat().st_size <= 20e6
    est = make_depth_estimator("mono:small", device="cpu")
    assert est.num_parameters() == card["weights"]["parameters"] and est.net.inverse
    rel = est.net(TraverseDataset(tiny_traverse)[0].rgb)
    assert rel.shape == (48, 64) and torch.isfinite(rel).all() and rel.std() > 0


def test_the_command_line_checks_the_names_the_registries_hold():
    # the names module lets the command line check --depth and --semantics without torch: it must
    # name every registered source and no other
    from warpsplat.perception import semantics, source_names
    from warpsplat.perception.depth import PARAMETRIC_ESTIMATORS

    assert sorted(DEPTH_ESTIMATORS) == sorted(source_names.DEPTH_SOURCES)
    assert sorted(PARAMETRIC_ESTIMATORS) == sorted(source_names.PARAMETRIC_DEPTH_SOURCES)
    assert sorted(semantics.SEMANTIC_SOURCES) == source_names.semantic_source_names()
