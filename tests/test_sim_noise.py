"""The Warp fractal noise against the simulator's original numpy noise (tests/reference_noise.py)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import reference_noise
from warpsplat.sim.noise import fractal, octaves

DEVICES = ["cpu"] + (["cuda:0"] if torch.cuda.is_available() else [])


@pytest.mark.parametrize("device", DEVICES)
def test_fractal_equals_numpy_original(device):
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(-300.0, 300.0, 5000), [-1.0e6, 1.0e6, -0.5, 0.0, 3.7e5]])
    y = np.concatenate([rng.uniform(-300.0, 300.0, 5000), [2.0e6, -3.0e5, 0.25, -0.0, -1.0]])
    lam = octaves(24.0, 0.04)
    amp = 0.35 * (lam / 24.0) ** 0.9
    for seed in (0, 12345, 2**31 - 2):
        want = reference_noise.fractal(x, y, seed, lam, amp)
        got = fractal(x, y, seed, lam, amp, device=device)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert np.abs(want).max() > 0.1  # not a degenerate field


def test_fractal_shapes_broadcast_like_numpy():
    lam, amp = octaves(4.0, 0.5), np.ones(4)
    X, Y = np.meshgrid(np.linspace(0, 3, 7), np.linspace(-1, 1, 5))
    got = fractal(X, 0.5, 7, lam, amp)
    assert got.shape == (5, 7)
    np.testing.assert_allclose(got, reference_noise.fractal(X, 0.5, 7, lam, amp), rtol=0, atol=1e-12)
    assert fractal(np.zeros(0), np.zeros(0), 1, lam, amp).shape == (0,)
