"""What the forward and backward rasterizers share: one Gaussian evaluated at one pixel centre."""

import warp as wp

from .constants import ALPHA_MAX, TILE_SIZE

_ALPHA_MAX = wp.constant(ALPHA_MAX)
TILE = wp.constant(TILE_SIZE)


@wp.func
def splat_power(conic: wp.vec3, dx: float, dy: float):
    """0.5 d^T C^-1 d for the offset d = pixel centre - 2D mean."""
    return 0.5 * (conic[0] * dx * dx + conic[2] * dy * dy) + conic[1] * dx * dy


@wp.func
def splat_alpha(opacity: float, power: float):
    """alpha = min(ALPHA_MAX, opacity * exp(-power))."""
    return wp.min(_ALPHA_MAX, opacity * wp.exp(-power))


@wp.func
def pixel_tile(px: int, py: int, tiles_x: int):
    return (py / TILE) * tiles_x + px / TILE
