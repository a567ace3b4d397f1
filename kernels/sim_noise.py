"""Fractal gradient (Perlin) noise of the lunar simulator's height field and albedo, one thread a point.

Octave k adds ``amplitude[k] * perlin(x / wavelength[k] + offset[k], y / wavelength[k] - offset[k])``
with its own lattice hash seed; the hash is uint32 arithmetic (wrapping), the geometry float64, so the
CPU and CUDA agree with each other and with the numpy original to float64 rounding.
"""

from __future__ import annotations

import warp as wp

HASH_IX = wp.constant(wp.uint32(0x8DA6B343))
HASH_IY = wp.constant(wp.uint32(0xD8163841))
HASH_MIX1 = wp.constant(wp.uint32(0x2C1B3C6D))
HASH_MIX2 = wp.constant(wp.uint32(0x297A2D39))
HASH_LOW_BITS = wp.constant(wp.uint32(255))  # 256 gradient directions


@wp.func
def lattice_hash(ix: wp.int64, iy: wp.int64, seed_term: wp.uint32) -> int:
    """8-bit hash of a lattice point; ``seed_term`` = (seed * 0xCB1AB31F) mod 2^32."""
    h = wp.uint32(ix) * HASH_IX
    h = h ^ (wp.uint32(iy) * HASH_IY)
    h = h ^ seed_term
    h = h ^ (h >> wp.uint32(15))
    h = h * HASH_MIX1
    h = h ^ (h >> wp.uint32(12))
    h = h * HASH_MIX2
    h = h ^ (h >> wp.uint32(15))
    return int(h & HASH_LOW_BITS)


@wp.func
def fade(t: wp.float64) -> wp.float64:
    return t * t * t * (t * (t * wp.float64(6.0) - wp.float64(15.0)) + wp.float64(10.0))


@wp.func
def corner(ix: wp.int64, iy: wp.int64, dx: int, dy: int, fx: wp.float64, fy: wp.float64, seed_term: wp.uint32,
           gx: wp.array(dtype=wp.float64), gy: wp.array(dtype=wp.float64)) -> wp.float64:
    h = lattice_hash(ix + wp.int64(dx), iy + wp.int64(dy), seed_term)
    return gx[h] * (fx - wp.float64(dx)) + gy[h] * (fy - wp.float64(dy))


@wp.func
def perlin(x: wp.float64, y: wp.float64, seed_term: wp.uint32, gx: wp.array(dtype=wp.float64),
           gy: wp.array(dtype=wp.float64)) -> wp.float64:
    x0 = wp.floor(x)
    y0 = wp.floor(y)
    fx = x - x0
    fy = y - y0
    ix = wp.int64(x0)
    iy = wp.int64(y0)
    u = fade(fx)
    v = fade(fy)
    c00 = corner(ix, iy, 0, 0, fx, fy, seed_term, gx, gy)
    bottom = c00 + u * (corner(ix, iy, 1, 0, fx, fy, seed_term, gx, gy) - c00)
    c01 = corner(ix, iy, 0, 1, fx, fy, seed_term, gx, gy)
    top = c01 + u * (corner(ix, iy, 1, 1, fx, fy, seed_term, gx, gy) - c01)
    return bottom + v * (top - bottom)


@wp.kernel
def fractal_noise(
    x: wp.array(dtype=wp.float64),  # [P]
    y: wp.array(dtype=wp.float64),  # [P]
    wavelengths: wp.array(dtype=wp.float64),  # [O]
    amplitudes: wp.array(dtype=wp.float64),  # [O]
    offsets: wp.array(dtype=wp.float64),  # [O]
    seed_terms: wp.array(dtype=wp.uint32),  # [O] (seed_k * 0xCB1AB31F) mod 2^32
    gx: wp.array(dtype=wp.float64),  # [256] unit gradients
    gy: wp.array(dtype=wp.float64),
    out: wp.array(dtype=wp.float64),  # [P]
):
    i = wp.tid()
    acc = wp.float64(0.0)
    for k in range(wavelengths.shape[0]):
        lam = wavelengths[k]
        off = offsets[k]
        acc += amplitudes[k] * perlin(x[i] / lam + off, y[i] / lam - off, seed_terms[k], gx, gy)
    out[i] = acc
