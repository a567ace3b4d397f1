"""Depth metrics against a per-pixel brute-force reference, and known cases (sky, invalid, range)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from warpsplat.constants import DEPTH_EVAL_MAX_RANGE
from warpsplat.eval import depth_metrics
from warpsplat.eval.depth_metrics import DepthAccumulator, FpsTimer, depth_scores

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


def brute_force(preds, gts, max_range):
    """Loop over every pixel of every frame; returns (mae, abs_rel, delta1, coverage)."""
    errs, rels, deltas, n_valid = [], [], [], 0
    for pred, gt in zip(preds, gts):
        for p, g in zip(pred.ravel().tolist(), gt.ravel().tolist()):
            if not (math.isfinite(g) and 0 < g <= max_range):
                continue
            n_valid += 1
            if not (math.isfinite(p) and p > 0):
                continue
            errs.append(abs(p - g))
            rels.append(abs(p - g) / g)
            deltas.append(max(p / g, g / p) < 1.25)
    return np.mean(errs), np.mean(rels), np.mean(deltas), len(errs) / n_valid


def random_frame(rng, shape=(7, 9)):
    """Ground truth with sky (inf), zeros, NaN and beyond-range pixels; a noisy prediction with holes."""
    gt = rng.uniform(0.5, 30.0, shape)  # part of it beyond the 20 m range
    kind = rng.integers(0, 6, shape)
    gt[kind == 0] = np.inf  # sky
    gt[kind == 1] = 0.0  # no value
    gt[kind == 2] = np.nan
    pred = gt * rng.uniform(0.7, 1.4, shape)
    pred[~np.isfinite(pred)] = rng.uniform(1, 5)
    hole = rng.integers(0, 5, shape)
    pred[hole == 0] = np.nan
    pred[hole == 1] = 0.0
    pred[hole == 2] = np.inf
    return pred.astype(np.float32), gt.astype(np.float32)


@pytest.mark.parametrize("device", DEVICES)
def test_accumulator_matches_brute_force_over_frames(device):
    rng = np.random.default_rng(0)
    frames = [random_frame(rng) for _ in range(4)]
    acc = DepthAccumulator()
    for pred, gt in frames:
        acc.update(torch.from_numpy(pred).to(device), torch.from_numpy(gt).to(device))
    got = acc.compute()
    mae, rel, d1, cov = brute_force(
        [p.astype(np.float64) for p, _ in frames], [g.astype(np.float64) for _, g in frames], DEPTH_EVAL_MAX_RANGE
    )
    assert got.mae == pytest.approx(mae, rel=1e-12)
    assert got.abs_rel == pytest.approx(rel, rel=1e-12)
    assert got.delta1 == pytest.approx(d1, rel=1e-12)
    assert got.coverage == pytest.approx(cov, rel=1e-12)
    assert 0 < got.coverage < 1 and 0 < got.delta1 < 1  # the random case exercises every branch


def test_batched_numpy_and_torch_agree():
    rng = np.random.default_rng(1)
    frames = [random_frame(rng) for _ in range(3)]
    per_frame = DepthAccumulator(max_range=10.0)
    for pred, gt in frames:
        per_frame.update(pred, gt)  # numpy
    batched = DepthAccumulator(max_range=10.0)
    batched.update(torch.from_numpy(np.stack([p for p, _ in frames])), torch.from_numpy(np.stack([g for _, g in frames])))
    assert per_frame.compute() == batched.compute()


def test_identical_and_scaled_predictions():
    rng = np.random.default_rng(2)
    gt = rng.uniform(1.0, 19.0, (6, 8))
    same = depth_scores(gt, gt)
    assert (same.mae, same.abs_rel, same.delta1, same.coverage) == (0.0, 0.0, 1.0, 1.0)
    scaled = depth_scores(1.1 * gt, gt)
    assert scaled.abs_rel == pytest.approx(0.1, rel=1e-12)
    assert scaled.mae == pytest.approx(0.1 * gt.mean(), rel=1e-12)
    assert scaled.delta1 == 1.0
    assert depth_scores(1.3 * gt, gt).delta1 == 0.0
    assert depth_scores(gt / 1.3, gt).delta1 == 0.0


def test_sky_invalid_and_out_of_range_pixels_are_not_scored():
    gt = np.full((4, 4), 5.0)
    gt[0, :] = np.inf  # sky
    gt[1, 0] = 0.0  # no ground truth
    gt[1, 1] = np.nan
    gt[1, 2] = 25.0  # beyond 20 m
    pred = gt.copy()
    pred[~np.isfinite(pred) | (pred == 0) | (pred > 20)] = 1000.0  # wild values where the GT is not valid
    pred[3, :2] = np.nan  # the prediction has no value at 2 of the 9 valid pixels
    pred[3, 2] = 6.0  # one error of 1 m
    s = depth_scores(pred, gt)
    assert s.n_valid_gt == 9 and s.n_scored == 7
    assert s.coverage == pytest.approx(7 / 9)
    assert s.mae == pytest.approx(1.0 / 7)
    assert s.abs_rel == pytest.approx(0.2 / 7)
    # the same frame at a 30 m range also scores the 25 m pixel (with its 975 m error)
    far = depth_scores(pred, gt, max_range=30.0)
    assert far.n_valid_gt == 10 and far.mae == pytest.approx((1.0 + 975.0) / 8)


def test_nothing_scored_gives_nan():
    gt = np.full((3, 3), np.inf)
    s = depth_scores(np.ones((3, 3)), gt)
    assert math.isnan(s.mae) and math.isnan(s.coverage) and s.n_valid_gt == 0
    s = depth_scores(np.full((3, 3), np.nan), np.ones((3, 3)))
    assert math.isnan(s.mae) and s.coverage == 0.0


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="pred"):
        depth_scores(np.ones((3, 4)), np.ones((4, 3)))
    with pytest.raises(TypeError, match="gt"):
        depth_scores(np.ones((3, 3)), [[1.0]])
    with pytest.raises(ValueError, match="max_range"):
        DepthAccumulator(max_range=-1.0)
    with pytest.raises(ValueError, match="pred"):
        depth_scores(np.ones(3), np.ones(3))


def test_fps_timer_counts_frames_over_measured_time(monkeypatch):
    clock = iter([10.0, 10.5, 20.0, 21.5])  # two steps: 0.5 s for 1 frame, 1.5 s for 3 frames
    monkeypatch.setattr(depth_metrics.time, "perf_counter", lambda: next(clock))
    timer = FpsTimer()
    assert math.isnan(timer.fps)
    with timer.measure():
        pass
    with timer.measure(n_frames=3):
        pass
    assert timer.frames == 4 and timer.seconds == pytest.approx(2.0)
    assert timer.fps == pytest.approx(2.0)
    with pytest.raises(ValueError, match="n_frames"):
        with timer.measure(n_frames=-1):
            pass
