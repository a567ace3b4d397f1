"""Random streams of the simulator: one seed, one independent numpy Generator per named purpose.

Streams are keyed by name, so adding draws to one part of the world (more rocks) leaves every other
part (craters, noise, sensor noise) unchanged.
"""

from __future__ import annotations

import zlib

import numpy as np


def check_seed(seed) -> int:
    """``seed`` as an int; ``TypeError``/``ValueError`` naming it unless a non-negative integer."""
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
        raise TypeError(f"seed must be a non-negative integer, got {type(seed).__name__}")
    if seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed}")
    return int(seed)


def stream(seed: int, name: str, *index: int) -> np.random.Generator:
    """The Generator for ``name`` (and optional integer sub-indices, e.g. a frame) under ``seed``."""
    seed = check_seed(seed)
    key = (zlib.crc32(name.encode("utf-8")),) + tuple(int(i) for i in index)
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=key))


def int_seed(rng: np.random.Generator) -> int:
    """A 31-bit integer seed drawn from ``rng`` (for hashes and Warp's per-launch RNG)."""
    return int(rng.integers(0, 2**31 - 1))
