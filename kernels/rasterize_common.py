"""What the forward and backward rasterizers share: one Gaussian evaluated at one pixel centre."""

import warp as wp

from .constants import ALPHA_MAX, TILE_SIZE

_ALPHA_MAX = wp.constant(ALPHA_MAX)
TILE = wp.constant(TILE_SIZE)


@wp.struct
class SplatList:
    """The depth-sorted splats of every tile: what the forward and the backward blending both read."""

    tile_ranges: wp.array2d(dtype=int)  # [T, 2] [start, end) into gaussian_ids
    gaussian_ids: wp.array(dtype=int)  # [M] Gaussians of each tile, front to back
    means2d: wp.array(dtype=wp.vec2)  # [N]
    conics: wp.array(dtype=wp.vec3)  # [N]
    opacities: wp.array(dtype=float)  # [N]
    features: wp.array2d(dtype=float)  # [N, C]
    depths: wp.array(dtype=float)  # [N]
    width: int
    tiles_x: int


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
