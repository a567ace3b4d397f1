"""Dense plain-torch reference renderer: every Gaussian against every pixel, sorted by depth.

Slow and obviously right, with the same model and constants as the Warp kernels; the oracle of the
tests (run it in float64) and the baseline of the benchmarks. No tiles, no radii, no culling of
off-screen Gaussians: the kernels' opacity-aware tiling must give the same images.
"""

from __future__ import annotations

import torch

from .constants import (ALPHA_MAX, ALPHA_MIN, BLUR_2D, FAR_PLANE, FOV_CLAMP, NEAR_PLANE, PLANE_DEPTH_EPS,
                        PLANE_DEPTH_RATIO, TRANSMITTANCE_MIN)


def quat_to_rotmat(quats: torch.Tensor) -> torch.Tensor:
    """Rotation matrices of quaternions (w, x, y, z), normalised here.  # [N, 4] -> [N, 3, 3]"""
    w, x, y, z = (quats / quats.norm(dim=-1, keepdim=True)).unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(-1, 3, 3)  # fmt: skip


def project_reference(means, quats, log_scales, viewmat, K, width, height, near=NEAR_PLANE, far=FAR_PLANE):
    """EWA projection. Returns means2d [N, 2], conics [N, 3] (a, b, c of the inverse 2D covariance),
    depths [N] and a validity mask [N] (in front of the near plane, before far, non-degenerate)."""
    R, t = viewmat[:3, :3], viewmat[:3, 3]
    p = means @ R.T + t
    x, y, z = p.unbind(-1)
    M = quat_to_rotmat(quats) * torch.exp(log_scales)[:, None, :]
    S = R @ (M @ M.transpose(1, 2)) @ R.T
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    tan_x, tan_y = 0.5 * width / fx, 0.5 * height / fy
    tx = z * torch.clamp(x / z, -(cx / fx + FOV_CLAMP * tan_x), (width - cx) / fx + FOV_CLAMP * tan_x)
    ty = z * torch.clamp(y / z, -(cy / fy + FOV_CLAMP * tan_y), (height - cy) / fy + FOV_CLAMP * tan_y)
    zero = torch.zeros_like(z)
    J = torch.stack([fx / z, zero, -fx * tx / z**2, zero, fy / z, -fy * ty / z**2], -1).reshape(-1, 2, 3)
    cov = J @ S @ J.transpose(1, 2)
    a, b, c = cov[:, 0, 0] + BLUR_2D, cov[:, 0, 1], cov[:, 1, 1] + BLUR_2D
    det = a * c - b * b
    valid = (z >= near) & (z <= far) & (det > 0)
    det = torch.where(valid, det, torch.ones_like(det))
    conics = torch.stack([c / det, -b / det, a / det], -1)
    means2d = torch.stack([fx * x / z + cx, fy * y / z + cy], -1)
    return means2d, conics, z, valid


def plane_depth_slopes_reference(means, quats, log_scales, viewmat, K):
    """Inverse-depth slopes g [N, 2] of the Gaussians' planes (normal = the shortest axis): a splat's
    depth at pixel offset d from its 2D mean is 1 / (1/z_c + g . d); g -> 0 where the plane holds
    the ray to the mean (smoothly, through PLANE_DEPTH_EPS), and g is scaled by the flatness
    1 - (s_min / s_mid)^2 (0: no distinct shortest axis, the centre depth)."""
    R, t = viewmat[:3, :3], viewmat[:3, 3]
    p = means @ R.T + t
    k = torch.argmin(log_scales.detach(), dim=1)  # first minimum on ties, as the kernel
    axis = quat_to_rotmat(quats).gather(2, k[:, None, None].expand(-1, 3, 1))[..., 0]  # [N, 3]
    n = axis @ R.T
    d = (n * p).sum(-1)
    q = d / (d * d + PLANE_DEPTH_EPS**2 * (p * p).sum(-1))
    ordered = torch.sort(log_scales, dim=1, stable=True).values
    flatness = 1 - torch.exp(2 * (ordered[:, 0] - ordered[:, 1]))  # 1 - (s_min / s_mid)^2
    return flatness[:, None] * torch.stack([n[:, 0] * q / K[0, 0], n[:, 1] * q / K[1, 1]], -1)


def blend_reference(means2d, conics, opacities, features, depths, valid, background, width, height,
                    depth_slopes=None):
    """Front-to-back blending of every valid Gaussian at every pixel centre; ``depth_slopes`` [N, 2]
    (None: centre depths) gives each splat the per-pixel depth z_c / clamp(1 + z_c g . d).

    Returns features [H, W, C] (background included), expected depth [H, W] and alpha [H, W]."""
    order = torch.argsort(torch.where(valid, depths, torch.full_like(depths, float("inf"))), stable=True)
    order = order[: int(valid.sum())]
    if depth_slopes is None:
        depth_slopes = torch.zeros_like(means2d)
    m, cn, o, f, z = means2d[order], conics[order], opacities[order], features[order], depths[order]
    g = depth_slopes[order]
    dtype, device = means2d.dtype, means2d.device
    v, u = torch.meshgrid(
        torch.arange(height, dtype=dtype, device=device) + 0.5,
        torch.arange(width, dtype=dtype, device=device) + 0.5,
        indexing="ij",
    )
    dx = u.reshape(-1, 1) - m[None, :, 0]  # [P, N]
    dy = v.reshape(-1, 1) - m[None, :, 1]
    power = 0.5 * (cn[:, 0] * dx * dx + cn[:, 2] * dy * dy) + cn[:, 1] * dx * dy
    alpha = torch.clamp(o * torch.exp(-power), max=ALPHA_MAX)
    alpha = torch.where((power < 0) | (alpha < ALPHA_MIN), torch.zeros_like(alpha), alpha)
    T_before = torch.cumprod(torch.cat([torch.ones_like(alpha[:, :1]), 1 - alpha[:, :-1]], 1), 1)
    keep = (T_before * (1 - alpha)) >= TRANSMITTANCE_MIN  # monotone: once dropped, all later are too
    w = alpha * T_before * keep
    T_final = torch.prod(1 - alpha * keep, dim=1)
    out = w @ f + T_final[:, None] * background
    factor = torch.clamp(1 + z * (g[:, 0] * dx + g[:, 1] * dy), 1 / PLANE_DEPTH_RATIO, PLANE_DEPTH_RATIO)
    depth = (w * (z / factor)).sum(1)
    return out.reshape(height, width, -1), depth.reshape(height, width), (1 - T_final).reshape(height, width)


def render_reference(means, quats, log_scales, opacity_logits, features, viewmat, K, width, height,
                     background=None, near=NEAR_PLANE, far=FAR_PLANE, depth_mode="plane"):
    """Dense reference of :func:`warpsplat.rasterize_features`: features [H, W, C], depth [H, W],
    alpha [H, W]. Differentiable by torch autograd in every input, the view matrix included.
    ``depth_mode`` "plane" (ray-plane depth per pixel) or "center" (centre depth)."""
    if depth_mode not in ("plane", "center"):
        raise ValueError(f"depth_mode must be 'plane' or 'center', got {depth_mode!r}")
    if background is None:
        background = torch.zeros(features.shape[1], dtype=features.dtype, device=features.device)
    means2d, conics, depths, valid = project_reference(means, quats, log_scales, viewmat, K, width, height, near, far)
    slopes = plane_depth_slopes_reference(means, quats, log_scales, viewmat, K) if depth_mode == "plane" else None
    return blend_reference(means2d, conics, torch.sigmoid(opacity_logits), features, depths, valid,
                           background, width, height, slopes)
