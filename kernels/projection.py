"""EWA splatting of 3D Gaussians into a pinhole camera: forward and hand-written backward.

Forward, per Gaussian: world-to-camera transform, 3D covariance ``R S S^T R^T`` from a quaternion and
log-scales, EWA 2D covariance ``J W Sigma W^T J^T`` (with the usual clamp of x/z, y/z to the image
extent), a low-pass ``BLUR_2D`` on the diagonal, the conic (inverse 2D covariance), the depth and an
opacity-aware screen extent: out to where ``opacity * exp(-power)`` falls below ``ALPHA_MIN``, so a
pixel outside the extent can never receive a visible contribution. Culled Gaussians (behind the near
plane, beyond far, degenerate covariance, too transparent, off-screen) get radius 0 and touch no tile.

With ``plane_depth`` the forward also writes each Gaussian's inverse-depth slope ``g`` [px^-1 m^-1]
(see ``kernels.constants``: the rasterizer draws depth 1 / (1/z_c + g . d) at a pixel offset d from
the 2D mean, the ray's intersection with the Gaussian's plane), scaled by the flatness
a = 1 - (s_min / s_mid)^2, so a Gaussian with no distinct shortest axis falls back to its centre
depth continuously; without it ``g`` = 0 (centre depth).

Backward, per Gaussian: from gradients of the 2D mean, the conic, the depth and the slope to the 3D
mean, the quaternion, the log-scales and the world-to-camera matrix (rotation and translation).
"""

import warp as wp

from .constants import ALPHA_MIN, BLUR_2D, FOV_CLAMP, PLANE_DEPTH_EPS

mat23 = wp.types.matrix(shape=(2, 3), dtype=wp.float32)

_BLUR = wp.constant(BLUR_2D)
_ALPHA_MIN = wp.constant(ALPHA_MIN)
_FOV_CLAMP = wp.constant(FOV_CLAMP)
_PLANE_EPS2 = wp.constant(PLANE_DEPTH_EPS * PLANE_DEPTH_EPS)


@wp.func
def quat_to_rotmat(q: wp.vec4):
    """Rotation matrix of a unit quaternion (w, x, y, z)."""
    w = q[0]
    x = q[1]
    y = q[2]
    z = q[3]
    return wp.mat33(
        1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
        2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
        2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y),
    )  # fmt: skip


@wp.func
def rotmat_to_quat_grad(q: wp.vec4, g: wp.mat33):
    """Gradient w.r.t. a unit quaternion (w, x, y, z) of a loss with gradient ``g`` w.r.t. its matrix."""
    w = q[0]
    x = q[1]
    y = q[2]
    z = q[3]
    gw = 2.0 * (-z * g[0, 1] + y * g[0, 2] + z * g[1, 0] - x * g[1, 2] - y * g[2, 0] + x * g[2, 1])
    gx = 2.0 * (y * g[0, 1] + z * g[0, 2] + y * g[1, 0] - 2.0 * x * g[1, 1] - w * g[1, 2]
                + z * g[2, 0] + w * g[2, 1] - 2.0 * x * g[2, 2])  # fmt: skip
    gy = 2.0 * (-2.0 * y * g[0, 0] + x * g[0, 1] + w * g[0, 2] + x * g[1, 0] + z * g[1, 2]
                - w * g[2, 0] + z * g[2, 1] - 2.0 * y * g[2, 2])  # fmt: skip
    gz = 2.0 * (-2.0 * z * g[0, 0] - w * g[0, 1] + x * g[0, 2] + w * g[1, 0] - 2.0 * z * g[1, 1]
                + y * g[1, 2] + x * g[2, 0] + y * g[2, 1])  # fmt: skip
    return wp.vec4(gw, gx, gy, gz)


@wp.func
def view_rotation(m: wp.mat44):
    return wp.mat33(m[0, 0], m[0, 1], m[0, 2], m[1, 0], m[1, 1], m[1, 2], m[2, 0], m[2, 1], m[2, 2])


@wp.func
def view_translation(m: wp.mat44):
    return wp.vec3(m[0, 3], m[1, 3], m[2, 3])


@wp.func
def covariance_3d_factor(quat: wp.vec4, log_scale: wp.vec3):
    """M = R(q) diag(exp(log_scale)), so that Sigma = M M^T."""
    R = quat_to_rotmat(wp.normalize(quat))
    s = wp.vec3(wp.exp(log_scale[0]), wp.exp(log_scale[1]), wp.exp(log_scale[2]))
    return R @ wp.diag(s)


@wp.func
def clamped_tangent(x: float, z: float, lim_neg: float, lim_pos: float):
    """z * clamp(x / z, -lim_neg, lim_pos): the EWA Jacobian's guard against far off-axis Gaussians."""
    return z * wp.min(lim_pos, wp.max(-lim_neg, x / z))


@wp.func
def ewa_jacobian(p: wp.vec3, fx: float, fy: float, tx: float, ty: float):
    rz = 1.0 / p[2]
    rz2 = rz * rz
    return mat23(fx * rz, 0.0, -fx * tx * rz2, 0.0, fy * rz, -fy * ty * rz2)


@wp.func
def shortest_axis(log_scale: wp.vec3):
    """One-hot e_k of the smallest scale (the first on ties): R e_k is the Gaussian's plane normal."""
    if log_scale[0] <= log_scale[1] and log_scale[0] <= log_scale[2]:
        return wp.vec3(1.0, 0.0, 0.0)
    if log_scale[1] <= log_scale[2]:
        return wp.vec3(0.0, 1.0, 0.0)
    return wp.vec3(0.0, 0.0, 1.0)


@wp.func
def middle_axis(log_scale: wp.vec3):
    """One-hot of the middle scale: the smaller of the two that are not :func:`shortest_axis`."""
    e = shortest_axis(log_scale)
    if e[0] > 0.5:
        if log_scale[1] <= log_scale[2]:
            return wp.vec3(0.0, 1.0, 0.0)
        return wp.vec3(0.0, 0.0, 1.0)
    if e[1] > 0.5:
        if log_scale[0] <= log_scale[2]:
            return wp.vec3(1.0, 0.0, 0.0)
        return wp.vec3(0.0, 0.0, 1.0)
    if log_scale[0] <= log_scale[1]:
        return wp.vec3(1.0, 0.0, 0.0)
    return wp.vec3(0.0, 1.0, 0.0)


@wp.func
def flatness(log_scale: wp.vec3):
    """a = 1 - (s_min / s_mid)^2 in [0, 1): how well the shortest axis defines a plane (0: isotropic
    in it, where the splat falls back to its centre depth; 0.99 for a disc 10x thinner than wide)."""
    return 1.0 - wp.exp(2.0 * (wp.dot(shortest_axis(log_scale), log_scale) - wp.dot(middle_axis(log_scale), log_scale)))


@wp.func
def plane_inverse_slope(n: wp.vec3, p: wp.vec3):
    """q ~ 1 / (n . p), smoothly 0 where the plane (normal n, through p, camera frame) holds the ray."""
    d = wp.dot(n, p)
    return d / (d * d + _PLANE_EPS2 * wp.dot(p, p))


@wp.func
def plane_depth_slope(n: wp.vec3, p: wp.vec3, fx: float, fy: float):
    """g = n_xy q / f: d(1/z)/d(pixel) on the plane through p with normal n (camera frame)."""
    q = plane_inverse_slope(n, p)
    return wp.vec2(n[0] * q / fx, n[1] * q / fy)


@wp.func
def plane_depth_slope_vjp_n(n: wp.vec3, p: wp.vec3, fx: float, fy: float, v_g: wp.vec2):
    """d loss / d n of :func:`plane_depth_slope`, given v_g = d loss / d g."""
    d = wp.dot(n, p)
    D = d * d + _PLANE_EPS2 * wp.dot(p, p)
    q = d / D
    v_q = v_g[0] * n[0] / fx + v_g[1] * n[1] / fy
    v_d = v_q * (D - 2.0 * d * d) / (D * D)
    return wp.vec3(v_g[0] * q / fx, v_g[1] * q / fy, 0.0) + v_d * p


@wp.func
def plane_depth_slope_vjp_p(n: wp.vec3, p: wp.vec3, fx: float, fy: float, v_g: wp.vec2):
    """d loss / d p of :func:`plane_depth_slope`, given v_g = d loss / d g."""
    d = wp.dot(n, p)
    D = d * d + _PLANE_EPS2 * wp.dot(p, p)
    v_q = v_g[0] * n[0] / fx + v_g[1] * n[1] / fy
    v_d = v_q * (D - 2.0 * d * d) / (D * D)
    return v_d * n - v_q * (2.0 * _PLANE_EPS2 * d / (D * D)) * p


@wp.kernel
def project_gaussians_fwd(
    means: wp.array(dtype=wp.vec3),
    quats: wp.array(dtype=wp.vec4),
    log_scales: wp.array(dtype=wp.vec3),
    opacities: wp.array(dtype=float),
    viewmat: wp.array(dtype=wp.mat44),
    intrinsics: wp.array(dtype=wp.mat33),
    width: int,
    height: int,
    near: float,
    far: float,
    plane_depth: int,
    tile_size: int,  # px per tile side of the binning
    # outputs
    means2d: wp.array(dtype=wp.vec2),
    conics: wp.array(dtype=wp.vec3),
    depths: wp.array(dtype=float),
    depth_slopes: wp.array(dtype=wp.vec2),
    radii: wp.array(dtype=int),
    tile_min: wp.array(dtype=wp.vec2i),
    tile_max: wp.array(dtype=wp.vec2i),
    tiles_touched: wp.array(dtype=int),
):
    i = wp.tid()
    radii[i] = 0
    tiles_touched[i] = 0
    tile_min[i] = wp.vec2i(0, 0)
    tile_max[i] = wp.vec2i(0, 0)
    means2d[i] = wp.vec2(0.0, 0.0)
    conics[i] = wp.vec3(0.0, 0.0, 0.0)
    depths[i] = 0.0
    depth_slopes[i] = wp.vec2(0.0, 0.0)

    V = viewmat[0]
    W = view_rotation(V)
    p = W @ means[i] + view_translation(V)
    z = p[2]
    if z < near or z > far:
        return
    o = opacities[i]
    if o < _ALPHA_MIN:
        return

    Kmat = intrinsics[0]
    fx = Kmat[0, 0]
    fy = Kmat[1, 1]
    cx = Kmat[0, 2]
    cy = Kmat[1, 2]
    M = covariance_3d_factor(quats[i], log_scales[i])
    S = W @ (M @ wp.transpose(M)) @ wp.transpose(W)
    tan_x = 0.5 * float(width) / fx
    tan_y = 0.5 * float(height) / fy
    tx = clamped_tangent(p[0], z, cx / fx + _FOV_CLAMP * tan_x, (float(width) - cx) / fx + _FOV_CLAMP * tan_x)
    ty = clamped_tangent(p[1], z, cy / fy + _FOV_CLAMP * tan_y, (float(height) - cy) / fy + _FOV_CLAMP * tan_y)
    J = ewa_jacobian(p, fx, fy, tx, ty)
    C = J @ S @ wp.transpose(J)
    a = C[0, 0] + _BLUR
    b = C[0, 1]
    c = C[1, 1] + _BLUR
    det = a * c - b * b
    if not (det > 0.0):
        return
    inv_det = 1.0 / det

    u = fx * p[0] / z + cx
    v = fy * p[1] / z + cy
    # opacity-aware extent: alpha >= ALPHA_MIN  <=>  0.5 d^T C^-1 d <= log(o / ALPHA_MIN) =: t
    t = wp.log(o / _ALPHA_MIN)
    ext_x = wp.sqrt(2.0 * t * a) + 1.0  # +1 px: a margin for rounding at the ellipse's edge
    ext_y = wp.sqrt(2.0 * t * c) + 1.0
    tiles_x = (width + tile_size - 1) / tile_size
    tiles_y = (height + tile_size - 1) / tile_size
    # a pixel (px, py) is centred at (px + 0.5, py + 0.5); clamp in float before int conversion
    x0 = int(wp.clamp(wp.floor((u - ext_x - 0.5) / float(tile_size)), 0.0, float(tiles_x)))
    x1 = int(wp.clamp(wp.floor((u + ext_x - 0.5) / float(tile_size)) + 1.0, 0.0, float(tiles_x)))
    y0 = int(wp.clamp(wp.floor((v - ext_y - 0.5) / float(tile_size)), 0.0, float(tiles_y)))
    y1 = int(wp.clamp(wp.floor((v + ext_y - 0.5) / float(tile_size)) + 1.0, 0.0, float(tiles_y)))
    if x1 <= x0 or y1 <= y0:
        return

    means2d[i] = wp.vec2(u, v)
    conics[i] = wp.vec3(c * inv_det, -b * inv_det, a * inv_det)
    depths[i] = z
    if plane_depth != 0:
        ls_i = log_scales[i]
        n_world = quat_to_rotmat(wp.normalize(quats[i])) @ shortest_axis(ls_i)
        depth_slopes[i] = flatness(ls_i) * plane_depth_slope(W @ n_world, p, fx, fy)
    radii[i] = int(wp.ceil(wp.max(ext_x, ext_y)))
    tile_min[i] = wp.vec2i(x0, y0)
    tile_max[i] = wp.vec2i(x1, y1)
    tiles_touched[i] = (x1 - x0) * (y1 - y0)


@wp.kernel
def project_gaussians_bwd(
    means: wp.array(dtype=wp.vec3),
    quats: wp.array(dtype=wp.vec4),
    log_scales: wp.array(dtype=wp.vec3),
    viewmat: wp.array(dtype=wp.mat44),
    intrinsics: wp.array(dtype=wp.mat33),
    width: int,
    height: int,
    radii: wp.array(dtype=int),
    conics: wp.array(dtype=wp.vec3),
    v_means2d: wp.array(dtype=wp.vec2),
    v_conics: wp.array(dtype=wp.vec3),
    v_depths: wp.array(dtype=float),
    v_depth_slopes: wp.array(dtype=wp.vec2),
    plane_depth: int,
    want_viewmat_grad: int,
    # outputs
    v_means: wp.array(dtype=wp.vec3),
    v_quats: wp.array(dtype=wp.vec4),
    v_log_scales: wp.array(dtype=wp.vec3),
    v_viewmats: wp.array(dtype=wp.mat44),
):
    i = wp.tid()
    v_means[i] = wp.vec3(0.0, 0.0, 0.0)
    v_quats[i] = wp.vec4(0.0, 0.0, 0.0, 0.0)
    v_log_scales[i] = wp.vec3(0.0, 0.0, 0.0)
    if want_viewmat_grad != 0:
        v_viewmats[i] = wp.mat44(0.0)
    if radii[i] <= 0:
        return

    V = viewmat[0]
    W = view_rotation(V)
    pw = means[i]
    p = W @ pw + view_translation(V)
    x = p[0]
    y = p[1]
    z = p[2]
    Kmat = intrinsics[0]
    fx = Kmat[0, 0]
    fy = Kmat[1, 1]
    cx = Kmat[0, 2]
    cy = Kmat[1, 2]

    q_raw = quats[i]
    q_norm = wp.length(q_raw)
    q = q_raw / q_norm
    R = quat_to_rotmat(q)
    ls = log_scales[i]
    s = wp.vec3(wp.exp(ls[0]), wp.exp(ls[1]), wp.exp(ls[2]))
    M = R @ wp.diag(s)
    Sigma = M @ wp.transpose(M)
    S = W @ Sigma @ wp.transpose(W)

    tan_x = 0.5 * float(width) / fx
    tan_y = 0.5 * float(height) / fy
    lim_xn = cx / fx + _FOV_CLAMP * tan_x
    lim_xp = (float(width) - cx) / fx + _FOV_CLAMP * tan_x
    lim_yn = cy / fy + _FOV_CLAMP * tan_y
    lim_yp = (float(height) - cy) / fy + _FOV_CLAMP * tan_y
    tx = clamped_tangent(x, z, lim_xn, lim_xp)
    ty = clamped_tangent(y, z, lim_yn, lim_yp)
    J = ewa_jacobian(p, fx, fy, tx, ty)

    # conic = inverse(cov2d): dL/dcov = -C^-1 G C^-1, G the symmetric matrix gradient of the conic
    cn = conics[i]
    Ci = wp.mat22(cn[0], cn[1], cn[1], cn[2])
    vc = v_conics[i]
    G = wp.mat22(vc[0], 0.5 * vc[1], 0.5 * vc[1], vc[2])
    v_cov = -(Ci @ G @ Ci)

    # cov2d = J S J^T + blur
    v_S = wp.transpose(J) @ v_cov @ J
    v_J = 2.0 * (v_cov @ J @ S)

    rz = 1.0 / z
    rz2 = rz * rz
    rz3 = rz2 * rz
    # J00 = fx/z, J11 = fy/z, J02 = -fx tx/z^2, J12 = -fy ty/z^2 with tx = z clamp(x/z)
    x_free = 1.0
    if x * rz < -lim_xn or x * rz > lim_xp:
        x_free = 0.0
    y_free = 1.0
    if y * rz < -lim_yn or y * rz > lim_yp:
        y_free = 0.0
    v_p = wp.vec3(
        -fx * rz2 * v_J[0, 2] * x_free,
        -fy * rz2 * v_J[1, 2] * y_free,
        -fx * rz2 * v_J[0, 0] - fy * rz2 * v_J[1, 1]
        + (1.0 + x_free) * fx * tx * rz3 * v_J[0, 2]
        + (1.0 + y_free) * fy * ty * rz3 * v_J[1, 2],
    )
    # mean2d = (fx x/z + cx, fy y/z + cy); depth = z
    vm = v_means2d[i]
    v_p += wp.vec3(fx * rz * vm[0], fy * rz * vm[1], -(fx * x * vm[0] + fy * y * vm[1]) * rz2 + v_depths[i])
    # plane depth: g = slope(n, p) with n = W r_k, r_k the shortest axis of R
    # g = a(ls) slope(n, p) with a the flatness
    v_W_plane = wp.mat33(0.0)
    v_R_plane = wp.mat33(0.0)
    v_ls_plane = wp.vec3(0.0)
    if plane_depth != 0:
        e_k = shortest_axis(ls)
        e_mid = middle_axis(ls)
        r_k = R @ e_k
        n = W @ r_k
        a = flatness(ls)
        v_a = wp.dot(v_depth_slopes[i], plane_depth_slope(n, p, fx, fy))
        v_ls_plane = (2.0 * (a - 1.0) * v_a) * (e_k - e_mid)  # da/dl_min = -2 (1 - a), da/dl_mid = +2 (1 - a)
        v_g = a * v_depth_slopes[i]
        v_p += plane_depth_slope_vjp_p(n, p, fx, fy, v_g)
        v_n = plane_depth_slope_vjp_n(n, p, fx, fy, v_g)
        v_W_plane = wp.outer(v_n, r_k)
        v_R_plane = wp.outer(wp.transpose(W) @ v_n, e_k)

    # S = W Sigma W^T, p = W pw + t
    v_Sigma = wp.transpose(W) @ v_S @ W
    v_means[i] = wp.transpose(W) @ v_p
    if want_viewmat_grad != 0:
        v_W = 2.0 * (v_S @ W @ Sigma) + wp.outer(v_p, pw) + v_W_plane
        v_viewmats[i] = wp.mat44(
            v_W[0, 0], v_W[0, 1], v_W[0, 2], v_p[0],
            v_W[1, 0], v_W[1, 1], v_W[1, 2], v_p[1],
            v_W[2, 0], v_W[2, 1], v_W[2, 2], v_p[2],
            0.0, 0.0, 0.0, 0.0,
        )  # fmt: skip

    # Sigma = M M^T, M = R diag(s)
    v_M = 2.0 * (v_Sigma @ M)
    v_R = v_M @ wp.diag(s) + v_R_plane
    v_s = wp.vec3(
        v_M[0, 0] * R[0, 0] + v_M[1, 0] * R[1, 0] + v_M[2, 0] * R[2, 0],
        v_M[0, 1] * R[0, 1] + v_M[1, 1] * R[1, 1] + v_M[2, 1] * R[2, 1],
        v_M[0, 2] * R[0, 2] + v_M[1, 2] * R[1, 2] + v_M[2, 2] * R[2, 2],
    )
    v_log_scales[i] = wp.cw_mul(v_s, s) + v_ls_plane
    v_q = rotmat_to_quat_grad(q, v_R)
    # q = q_raw / |q_raw|
    v_quats[i] = (v_q - q * wp.dot(q, v_q)) / q_norm
