"""benchmarks/bench_real_stereo.py: its scores count a pixel without an estimate as a miss and use the
pair's calibration (z = f B / (d + doffs)) for the depth terms."""

import importlib.util
from pathlib import Path

import pytest
import torch


def _module():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_real_stereo.py"
    spec = importlib.util.spec_from_file_location("bench_real_stereo", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_scores_count_misses_and_use_the_calibration():
    m = _module()
    fb = m.FOCAL * m.BASELINE
    gt = torch.tensor([[10.0, 20.0, 30.0, float("nan")]])
    est_disp = torch.tensor([[10.5, float("nan"), 33.0, 5.0]])  # good, missing, 3 px off, no ground truth
    s = m.scores(fb / est_disp, gt)
    assert s["gt_pixels"] == 3 and s["coverage"] == pytest.approx(2 / 3)
    assert s["epe"] == pytest.approx((0.5 + 3.0) / 2, rel=1e-5)
    assert s["bad1"] == pytest.approx(2 / 3) and s["bad2"] == pytest.approx(2 / 3)
    z = lambda d: fb / (d + m.DOFFS)  # noqa: E731
    rel = [abs(z(10.5) - z(10.0)) / z(10.0), abs(z(33.0) - z(30.0)) / z(30.0)]
    assert s["abs_rel"] == pytest.approx(sum(rel) / 2, rel=1e-4)
    assert s["delta1"] == 1.0 and s["delta1_all"] == pytest.approx(2 / 3)
    frame = m.pair_frame(torch.zeros(5, 7, 3, dtype=torch.uint8).numpy(), torch.zeros(5, 7, 3, dtype=torch.uint8).numpy())
    assert frame.K[0, 0] == pytest.approx(m.FOCAL) and frame.baseline == m.BASELINE and frame.right.shape == (5, 7, 3)
