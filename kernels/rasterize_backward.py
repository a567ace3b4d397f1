"""Hand-written backward of the blending, one thread per pixel, front to back.

With weights w_i = alpha_i T_i, an output channel is C = sum_i w_i f_i + T_final bg, and

    dC/dalpha_i = T_i f_i - (C - sum_{j<=i} w_j f_j) / (1 - alpha_i),

so with v the output gradients, the gradient of alpha_i needs only two scalars per pixel: the
projection Q = v . (features, depth, alpha) of the forward outputs and the running sum
P_i = sum_{j<=i} w_j (v . f_j). No per-channel state, any channel count, and T is recomputed by the
same products as the forward (no divisions). The pixel walks exactly the entries the forward walked
(``n_walked``), with the same skip rules, so the stop at TRANSMITTANCE_MIN is reproduced. A splat's
per-pixel depth z_i(z_c, g, d) (``splat_depth``) passes its gradient to the centre depth, the slope
and the 2D mean through ``splat_depth_vjp``.
"""

import warp as wp

from .rasterize_common import (SplatGrads, SplatList, pixel_tile, splat_alpha_at, splat_alpha_vjp, splat_depth,
                               splat_depth_vjp)


@wp.kernel
def rasterize_bwd(
    s: SplatList,
    out_features: wp.array2d(dtype=float),  # [H*W, C] forward outputs
    out_depth: wp.array(dtype=float),
    out_alpha: wp.array(dtype=float),
    n_walked: wp.array(dtype=int),
    v_out_features: wp.array2d(dtype=float),  # [H*W, C] output gradients
    v_out_depth: wp.array(dtype=float),
    v_out_alpha: wp.array(dtype=float),
    v: SplatGrads,  # output
):
    py, px = wp.tid()
    pix = py * s.width + px
    n = n_walked[pix]
    if n == 0:
        return
    tile = pixel_tile(px, py, s.tiles_x, s.tile_size)
    start = s.tile_ranges[tile, 0]
    fx = float(px) + 0.5
    fy = float(py) + 0.5
    C = s.features.shape[1]

    vd = v_out_depth[pix]
    va = v_out_alpha[pix]
    Q = vd * out_depth[pix] + va * out_alpha[pix]
    for c in range(C):
        Q += v_out_features[pix, c] * out_features[pix, c]

    T = float(1.0)
    P = float(0.0)
    for k in range(start, start + n):
        g = s.gaussian_ids[k]
        m = s.means2d[g]
        dx = fx - m[0]
        dy = fy - m[1]
        cn = s.conics[g]
        o = s.opacities[g]
        alpha = splat_alpha_at(cn, o, dx, dy)
        if alpha == 0.0:  # skipped at this pixel, as in the forward
            continue
        w = alpha * T
        z_c = s.depths[g]
        slope = s.depth_slopes[g]
        vf = vd * splat_depth(z_c, slope, dx, dy) + va
        for c in range(C):
            vc = v_out_features[pix, c]
            vf += vc * s.features[g, c]
            wp.atomic_add(v.features, g, c, w * vc)
        vz = splat_depth_vjp(z_c, slope, dx, dy, w * vd)
        wp.atomic_add(v.depths, g, vz[0])
        wp.atomic_add(v.depth_slopes, g, wp.vec2(vz[1], vz[2]))
        P += w * vf
        v_alpha = T * vf - (Q - P) / (1.0 - alpha)
        T = T * (1.0 - alpha)
        ga = splat_alpha_vjp(cn, o, alpha, dx, dy, v_alpha)
        wp.atomic_add(v.opacities, g, ga[0])
        wp.atomic_add(v.means2d, g, wp.vec2(ga[1] - vz[3], ga[2] - vz[4]))  # d = pixel - mean
        wp.atomic_add(v.conics, g, wp.vec3(ga[3], ga[4], ga[5]))
