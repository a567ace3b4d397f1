"""Band-limited 2D gradient (Perlin) noise, summed over octaves into fractal noise.

Deterministic in its integer seed and defined everywhere, so any tile of the world can be evaluated
on its own at any resolution and neighbouring tiles agree. Evaluated by one Warp kernel
(``warpsplat.kernels.sim_noise``) on the GPU when there is one, else on the CPU: uint32 lattice
hashes and float64 geometry, so every device gives the numpy original's heights to float64 rounding.
Inputs and outputs are numpy arrays (the rest of the world build is numpy).
"""

from __future__ import annotations

from typing import Optional

import numpy as np
import warp as wp

from .._warp import init
from ..kernels import sim_noise

BLOCK = 1 << 24  # points per kernel launch (bounds the device memory: 3 float64 arrays)
GRADIENTS = 256  # unit gradient directions of the lattice
HASH_SEED = 0xCB1AB31F  # the seed's multiplier in the lattice hash
OCTAVE_OFFSET = 0.37  # per-octave lattice offset, times the octave's number + 1
OCTAVE_SEED_STEP = 7919  # seed of octave k: seed + k * this
_ANGLES = np.arange(GRADIENTS) * (2.0 * np.pi / GRADIENTS)


def noise_device(device: Optional[str] = None):
    """The Warp device the noise runs on: ``device``, or ``cuda:0`` when Warp sees one, else the CPU."""
    init()
    return wp.get_device(device or ("cuda:0" if wp.is_cuda_available() else "cpu"))


def octaves(max_wavelength: float, min_wavelength: float) -> np.ndarray:
    """Wavelengths halving from ``max_wavelength`` down to ``min_wavelength`` (inclusive-ish)."""
    n = max(1, int(np.floor(np.log2(max_wavelength / min_wavelength) + 1e-9)) + 1)
    return max_wavelength / 2.0 ** np.arange(n)


def fractal(x, y, seed: int, wavelengths, amplitudes, device: Optional[str] = None) -> np.ndarray:
    """Sum of Perlin octaves ``amplitude * perlin(p / wavelength)``, each octave seeded apart.

    ``x, y`` broadcastable arrays -> float64 array of their shape, on ``device`` (:func:`noise_device`).
    """
    dev = noise_device(device)
    shape = np.broadcast(np.asarray(x), np.asarray(y)).shape
    x = np.broadcast_to(np.asarray(x, dtype=np.float64), shape).ravel()
    y = np.broadcast_to(np.asarray(y, dtype=np.float64), shape).ravel()
    lam = np.asarray(wavelengths, dtype=np.float64)
    k = np.arange(lam.shape[0])
    params = [lam, np.asarray(amplitudes, dtype=np.float64), OCTAVE_OFFSET * (k + 1.0)]
    params = [wp.array(np.ascontiguousarray(p), dtype=wp.float64, device=dev) for p in params]
    seeds = np.array([((int(seed) + OCTAVE_SEED_STEP * int(i)) * HASH_SEED) & 0xFFFFFFFF for i in k], np.uint32)
    params.append(wp.array(seeds, dtype=wp.uint32, device=dev))
    params += [wp.array(np.cos(_ANGLES), dtype=wp.float64, device=dev),
               wp.array(np.sin(_ANGLES), dtype=wp.float64, device=dev)]
    out = np.empty(x.shape[0])
    for start in range(0, x.shape[0], BLOCK):
        xb = wp.array(np.ascontiguousarray(x[start:start + BLOCK]), dtype=wp.float64, device=dev)
        yb = wp.array(np.ascontiguousarray(y[start:start + BLOCK]), dtype=wp.float64, device=dev)
        ob = wp.empty(xb.shape[0], dtype=wp.float64, device=dev)
        wp.launch(sim_noise.fractal_noise, dim=xb.shape[0], inputs=[xb, yb, *params], outputs=[ob], device=dev)
        out[start:start + BLOCK] = ob.numpy()
    return out.reshape(shape)
