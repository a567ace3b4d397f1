"""What the forward and backward rasterizers share: one Gaussian evaluated at one pixel centre."""

import math

import warp as wp

from .constants import ALPHA_MAX, ALPHA_MIN, PLANE_DEPTH_RATIO

_ALPHA_MAX = wp.constant(ALPHA_MAX)
_ALPHA_MIN = wp.constant(ALPHA_MIN)
_RATIO_MAX = wp.constant(PLANE_DEPTH_RATIO)
_RATIO_MIN = wp.constant(1.0 / PLANE_DEPTH_RATIO)
vec5 = wp.types.vector(length=5, dtype=wp.float32)
vec6 = wp.types.vector(length=6, dtype=wp.float32)
# beyond this power, alpha = opacity * exp(-power) < ALPHA_MIN for every opacity <= 1 (the 0.1% margin
# covers float32 exp's rounding), so a pixel skips the splat without evaluating exp: the same skip
# as the alpha test, cheaper
_POWER_SKIP = wp.constant(-math.log(ALPHA_MIN) * 1.001)


@wp.struct
class SplatList:
    """The depth-sorted splats of every tile: what the forward and the backward blending both read."""

    tile_ranges: wp.array2d(dtype=int)  # [T, 2] [start, end) into gaussian_ids
    gaussian_ids: wp.array(dtype=int)  # [M] Gaussians of each tile, front to back
    means2d: wp.array(dtype=wp.vec2)  # [N]
    conics: wp.array(dtype=wp.vec3)  # [N]
    opacities: wp.array(dtype=float)  # [N]
    features: wp.array2d(dtype=float)  # [N, C]
    depths: wp.array(dtype=float)  # [N] centre depths z_c (the sort key)
    depth_slopes: wp.array(dtype=wp.vec2)  # [N] inverse-depth slopes g (0: the centre depth everywhere)
    width: int
    tiles_x: int
    tile_size: int  # px per tile side


@wp.struct
class SplatGrads:
    """The blending's gradients w.r.t. the splats of a SplatList (zero-initialised, accumulated atomically)."""

    means2d: wp.array(dtype=wp.vec2)  # [N]
    conics: wp.array(dtype=wp.vec3)  # [N]
    opacities: wp.array(dtype=float)  # [N]
    features: wp.array2d(dtype=float)  # [N, C]
    depths: wp.array(dtype=float)  # [N]
    depth_slopes: wp.array(dtype=wp.vec2)  # [N]


@wp.func
def splat_power(conic: wp.vec3, dx: float, dy: float):
    """0.5 d^T C^-1 d for the offset d = pixel centre - 2D mean."""
    return 0.5 * (conic[0] * dx * dx + conic[2] * dy * dy) + conic[1] * dx * dy


@wp.func
def splat_alpha(opacity: float, power: float):
    """alpha = min(ALPHA_MAX, opacity * exp(-power))."""
    return wp.min(_ALPHA_MAX, opacity * wp.exp(-power))


@wp.func
def splat_alpha_at(conic: wp.vec3, opacity: float, dx: float, dy: float):
    """The splat's alpha at the offset d (opacity in [0, 1]), or 0 where the pixel skips it: power < 0
    (degenerate conic) or alpha < ALPHA_MIN, tested without exp where power > ``_POWER_SKIP``."""
    power = splat_power(conic, dx, dy)
    if power < 0.0 or power > _POWER_SKIP:
        return 0.0
    alpha = splat_alpha(opacity, power)
    if alpha < _ALPHA_MIN:
        return 0.0
    return alpha


@wp.func
def splat_alpha_vjp(conic: wp.vec3, opacity: float, alpha: float, dx: float, dy: float, v_alpha: float):
    """(d/dopacity, d/dmean_x, d/dmean_y, d/dconic a, b, c) of v_alpha * alpha at the offset
    d = pixel centre - 2D mean, packed in a vec6, from the pixel's ``alpha`` (> 0, as
    :func:`splat_alpha_at` gave it: no second exp); all 0 where alpha is clamped at ALPHA_MAX."""
    if alpha >= _ALPHA_MAX:
        return vec6()
    v_power = -v_alpha * alpha  # alpha = opacity * exp(-power) below the clamp
    # power = 0.5 (a dx^2 + c dy^2) + b dx dy, and d moves against the mean
    return vec6(v_alpha * alpha / opacity, -(conic[0] * dx + conic[1] * dy) * v_power,
                -(conic[2] * dy + conic[1] * dx) * v_power, 0.5 * dx * dx * v_power, dx * dy * v_power,
                0.5 * dy * dy * v_power)


@wp.func
def pixel_tile(px: int, py: int, tiles_x: int, tile_size: int):
    return (py / tile_size) * tiles_x + px / tile_size


@wp.func
def splat_depth_factor(z_c: float, g: wp.vec2, dx: float, dy: float):
    """z_c / z at the offset d: 1 + z_c g . d, clamped to [1 / ratio, ratio]."""
    return wp.clamp(1.0 + z_c * (g[0] * dx + g[1] * dy), _RATIO_MIN, _RATIO_MAX)


@wp.func
def splat_depth(z_c: float, g: wp.vec2, dx: float, dy: float):
    """The splat's depth at the offset d = pixel centre - 2D mean: 1 / (1/z_c + g . d), clamped."""
    return z_c / splat_depth_factor(z_c, g, dx, dy)


@wp.func
def splat_depth_vjp(z_c: float, g: wp.vec2, dx: float, dy: float, v_z: float):
    """(d/dz_c, d/dg_x, d/dg_y, d/ddx, d/ddy) of v_z * splat_depth, packed in a vec5."""
    f = 1.0 + z_c * (g[0] * dx + g[1] * dy)
    if f < _RATIO_MIN or f > _RATIO_MAX:  # clamped: z = z_c / const
        return vec5(v_z * splat_depth(z_c, g, dx, dy) / z_c, 0.0, 0.0, 0.0, 0.0)
    c = v_z / (f * f)
    zc2 = z_c * z_c
    return vec5(c, -c * zc2 * dx, -c * zc2 * dy, -c * zc2 * g[0], -c * zc2 * g[1])
