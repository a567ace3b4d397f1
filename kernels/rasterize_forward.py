"""Front-to-back blending, one thread per pixel, over the depth-sorted list of the pixel's tile.

Per pixel: alpha = min(ALPHA_MAX, o * exp(-power)) (opacities o in [0, 1]); Gaussians with alpha <
ALPHA_MIN are skipped (those far out without evaluating exp: ``splat_alpha_at``); the
loop stops before the Gaussian that would bring the transmittance T below TRANSMITTANCE_MIN. Blends a
feature vector of any channel count (RGB, semantic probabilities, ...) plus the background, the
expected depth sum(w_i z_i) (z_i the splat's depth at the pixel: its centre's, or its plane's where
the projection gave depth slopes) and the alpha 1 - T, and keeps what the backward needs: the final T and
the number of list entries the pixel walked.
"""

import warp as wp

from .constants import TRANSMITTANCE_MIN
from .rasterize_common import SplatList, pixel_tile, splat_alpha_at, splat_depth

_T_MIN = wp.constant(TRANSMITTANCE_MIN)


@wp.kernel
def rasterize_fwd(
    s: SplatList,
    background: wp.array(dtype=float),  # [C]
    # outputs (zero-initialised)
    out_features: wp.array2d(dtype=float),  # [H*W, C]
    out_depth: wp.array(dtype=float),  # [H*W]
    out_alpha: wp.array(dtype=float),  # [H*W]
    final_T: wp.array(dtype=float),  # [H*W]
    n_walked: wp.array(dtype=int),  # [H*W]
):
    py, px = wp.tid()
    pix = py * s.width + px
    tile = pixel_tile(px, py, s.tiles_x, s.tile_size)
    start = s.tile_ranges[tile, 0]
    end = s.tile_ranges[tile, 1]
    fx = float(px) + 0.5
    fy = float(py) + 0.5
    C = s.features.shape[1]

    T = float(1.0)
    depth = float(0.0)
    walked = int(0)
    for k in range(start, end):
        g = s.gaussian_ids[k]
        m = s.means2d[g]
        dx = fx - m[0]
        dy = fy - m[1]
        alpha = splat_alpha_at(s.conics[g], s.opacities[g], dx, dy)
        if alpha == 0.0:  # skipped at this pixel
            continue
        next_T = T * (1.0 - alpha)
        if next_T < _T_MIN:
            break
        w = alpha * T
        for c in range(C):
            out_features[pix, c] = out_features[pix, c] + w * s.features[g, c]
        depth += w * splat_depth(s.depths[g], s.depth_slopes[g], dx, dy)
        T = next_T
        walked = k - start + 1

    for c in range(C):
        out_features[pix, c] = out_features[pix, c] + T * background[c]
    out_depth[pix] = depth
    out_alpha[pix] = 1.0 - T
    final_T[pix] = T
    n_walked[pix] = walked
