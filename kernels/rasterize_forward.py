"""Front-to-back blending, one thread per pixel, over the depth-sorted list of the pixel's tile.

Per pixel: alpha = min(ALPHA_MAX, o * exp(-power)); Gaussians with alpha < ALPHA_MIN are skipped; the
loop stops before the Gaussian that would bring the transmittance T below TRANSMITTANCE_MIN. Blends a
feature vector of any channel count (RGB, semantic probabilities, ...) plus the background, the
expected depth sum(w_i z_i) and the alpha 1 - T, and keeps what the backward needs: the final T and
the number of list entries the pixel walked.
"""

import warp as wp

from .constants import ALPHA_MIN, TRANSMITTANCE_MIN
from .rasterize_common import pixel_tile, splat_alpha, splat_power

_ALPHA_MIN = wp.constant(ALPHA_MIN)
_T_MIN = wp.constant(TRANSMITTANCE_MIN)


@wp.kernel
def rasterize_fwd(
    tile_ranges: wp.array2d(dtype=int),
    gaussian_ids: wp.array(dtype=int),
    means2d: wp.array(dtype=wp.vec2),
    conics: wp.array(dtype=wp.vec3),
    opacities: wp.array(dtype=float),
    features: wp.array2d(dtype=float),  # [N, C]
    depths: wp.array(dtype=float),
    background: wp.array(dtype=float),  # [C]
    width: int,
    tiles_x: int,
    # outputs (zero-initialised)
    out_features: wp.array2d(dtype=float),  # [H*W, C]
    out_depth: wp.array(dtype=float),  # [H*W]
    out_alpha: wp.array(dtype=float),  # [H*W]
    final_T: wp.array(dtype=float),  # [H*W]
    n_walked: wp.array(dtype=int),  # [H*W]
):
    py, px = wp.tid()
    pix = py * width + px
    tile = pixel_tile(px, py, tiles_x)
    start = tile_ranges[tile, 0]
    end = tile_ranges[tile, 1]
    fx = float(px) + 0.5
    fy = float(py) + 0.5
    C = features.shape[1]

    T = float(1.0)
    depth = float(0.0)
    walked = int(0)
    for k in range(start, end):
        g = gaussian_ids[k]
        m = means2d[g]
        power = splat_power(conics[g], fx - m[0], fy - m[1])
        if power < 0.0:
            continue
        alpha = splat_alpha(opacities[g], power)
        if alpha < _ALPHA_MIN:
            continue
        next_T = T * (1.0 - alpha)
        if next_T < _T_MIN:
            break
        w = alpha * T
        for c in range(C):
            out_features[pix, c] = out_features[pix, c] + w * features[g, c]
        depth += w * depths[g]
        T = next_T
        walked = k - start + 1

    for c in range(C):
        out_features[pix, c] = out_features[pix, c] + T * background[c]
    out_depth[pix] = depth
    out_alpha[pix] = 1.0 - T
    final_T[pix] = T
    n_walked[pix] = walked
