"""The simulator's first noise, in numpy: the oracle of ``warpsplat.sim.noise`` (now torch, on a GPU
when there is one). Kept as it was written, so the torch port is tested against the old numbers."""

from __future__ import annotations

import numpy as np

BLOCK = 1 << 17  # points per block of fractal()
_ANGLES = np.arange(256) * (2.0 * np.pi / 256.0)
_GX, _GY = np.cos(_ANGLES), np.sin(_ANGLES)  # 256 unit gradients


def _hash(ix: np.ndarray, iy: np.ndarray, seed: int) -> np.ndarray:
    """A well-mixed 8-bit hash of integer lattice coordinates (uint32 arithmetic wraps).  # -> [...] in [0, 256)"""
    h = ix.astype(np.uint32) * np.uint32(0x8DA6B343)
    h ^= iy.astype(np.uint32) * np.uint32(0xD8163841)
    h ^= np.uint32((seed * 0xCB1AB31F) & 0xFFFFFFFF)
    h ^= h >> np.uint32(15)
    h *= np.uint32(0x2C1B3C6D)
    h ^= h >> np.uint32(12)
    h *= np.uint32(0x297A2D39)
    h ^= h >> np.uint32(15)
    return h & np.uint32(255)


def _fade(t: np.ndarray) -> np.ndarray:
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0)


def perlin(x: np.ndarray, y: np.ndarray, seed: int) -> np.ndarray:
    """Gradient noise of unit lattice period, values in about [-0.7, 0.7].  # [...] -> [...]"""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    ix, iy = x0.astype(np.int64), y0.astype(np.int64)

    def corner(dx: int, dy: int) -> np.ndarray:
        h = _hash(ix + dx, iy + dy, seed)
        return np.take(_GX, h) * (fx - dx) + np.take(_GY, h) * (fy - dy)

    u, v = _fade(fx), _fade(fy)
    bottom = corner(0, 0) + u * (corner(1, 0) - corner(0, 0))
    top = corner(0, 1) + u * (corner(1, 1) - corner(0, 1))
    return bottom + v * (top - bottom)


def fractal(x: np.ndarray, y: np.ndarray, seed: int, wavelengths, amplitudes) -> np.ndarray:
    """Sum of Perlin octaves ``amplitude * perlin(p / wavelength)``, each octave seeded apart.

    Evaluated in blocks of ``BLOCK`` points, so the temporaries stay small (large ones cost page faults).
    """
    shape = np.broadcast(np.asarray(x), np.asarray(y)).shape
    x = np.broadcast_to(np.asarray(x, dtype=np.float64), shape).ravel()
    y = np.broadcast_to(np.asarray(y, dtype=np.float64), shape).ravel()
    out = np.zeros(x.shape[0])
    for start in range(0, x.shape[0], BLOCK):
        xb, yb = x[start:start + BLOCK], y[start:start + BLOCK]
        acc = out[start:start + BLOCK]
        for k, (lam, amp) in enumerate(zip(wavelengths, amplitudes)):
            off = 0.37 * (k + 1)  # a per-octave offset keeps the octaves' lattices from lining up
            acc += amp * perlin(xb / lam + off, yb / lam - off, seed + 7919 * k)
    return out.reshape(shape)
