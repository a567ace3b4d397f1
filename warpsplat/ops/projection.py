"""``ProjectGaussians``: the EWA projection kernels as a torch autograd op."""

from __future__ import annotations

import torch
import warp as wp

from .._warp import device_of, on_torch_stream, to_wp
from ..constants import TILE_SIZE
from ..kernels import projection as kp


class ProjectGaussians(torch.autograd.Function):
    """3D Gaussians -> 2D means [N, 2], conics [N, 3], depths [N], inverse-depth slopes [N, 2]
    (differentiable; 0 unless ``plane_depth``), plus radii [N], tile rectangles [N, 2] x2 and tiles
    touched [N] (integer, not differentiable) on tiles of ``tile_size`` px.

    Differentiable in means [N, 3], quats [N, 4], log_scales [N, 3] and viewmat [4, 4]. ``opacities``
    [N] (already activated) only sets the opacity-aware extent; its gradient flows through the
    rasterizer, not here. All inputs float32, contiguous, on one device.
    """

    @staticmethod
    def forward(ctx, means, quats, log_scales, viewmat, opacities, K, width, height, near, far, plane_depth=False,
                tile_size=TILE_SIZE):
        n = means.shape[0]
        dev = means.device
        # empty, not zeros: the kernel writes every output of every Gaussian (culled ones get zeros)
        means2d = torch.empty(n, 2, device=dev)
        conics = torch.empty(n, 3, device=dev)
        depths = torch.empty(n, device=dev)
        slopes = torch.empty(n, 2, device=dev)
        radii = torch.empty(n, dtype=torch.int32, device=dev)
        tile_min = torch.empty(n, 2, dtype=torch.int32, device=dev)
        tile_max = torch.empty(n, 2, dtype=torch.int32, device=dev)
        tiles_touched = torch.empty(n, dtype=torch.int32, device=dev)
        with on_torch_stream(dev):
            wp.launch(
                kp.project_gaussians_fwd,
                dim=n,
                inputs=[
                    to_wp(means, wp.vec3), to_wp(quats, wp.vec4), to_wp(log_scales, wp.vec3), to_wp(opacities),
                    to_wp(viewmat.reshape(1, 4, 4), wp.mat44), to_wp(K.reshape(1, 3, 3), wp.mat33),
                    width, height, float(near), float(far), int(bool(plane_depth)), int(tile_size),
                ],
                outputs=[
                    to_wp(means2d, wp.vec2), to_wp(conics, wp.vec3), to_wp(depths), to_wp(slopes, wp.vec2),
                    to_wp(radii),
                    to_wp(tile_min, wp.vec2i), to_wp(tile_max, wp.vec2i), to_wp(tiles_touched),
                ],
                device=device_of(means),
            )
        ctx.save_for_backward(means, quats, log_scales, viewmat, K, radii, conics)
        ctx.size = (width, height)
        ctx.plane_depth = bool(plane_depth)
        ctx.mark_non_differentiable(radii, tile_min, tile_max, tiles_touched)
        return means2d, conics, depths, slopes, radii, tile_min, tile_max, tiles_touched

    @staticmethod
    def backward(ctx, v_means2d, v_conics, v_depths, v_slopes, *_):
        means, quats, log_scales, viewmat, K, radii, conics = ctx.saved_tensors
        width, height = ctx.size
        n = means.shape[0]
        dev = means.device
        want_viewmat = ctx.needs_input_grad[3]
        v_means = torch.zeros_like(means)
        v_quats = torch.zeros_like(quats)
        v_log_scales = torch.zeros_like(log_scales)
        v_viewmats = torch.zeros(n if want_viewmat else 1, 4, 4, device=dev)
        with on_torch_stream(dev):
            wp.launch(
                kp.project_gaussians_bwd,
                dim=n,
                inputs=[
                    to_wp(means, wp.vec3), to_wp(quats, wp.vec4), to_wp(log_scales, wp.vec3),
                    to_wp(viewmat.reshape(1, 4, 4), wp.mat44), to_wp(K.reshape(1, 3, 3), wp.mat33),
                    width, height, to_wp(radii), to_wp(conics, wp.vec3),
                    to_wp(v_means2d.contiguous(), wp.vec2), to_wp(v_conics.contiguous(), wp.vec3),
                    to_wp(v_depths.contiguous()), to_wp(v_slopes.contiguous(), wp.vec2), int(ctx.plane_depth),
                    int(want_viewmat),
                ],
                outputs=[to_wp(v_means, wp.vec3), to_wp(v_quats, wp.vec4), to_wp(v_log_scales, wp.vec3),
                         to_wp(v_viewmats, wp.mat44)],
                device=device_of(means),
            )
        v_viewmat = v_viewmats.sum(0) if want_viewmat else None
        return v_means, v_quats, v_log_scales, v_viewmat, None, None, None, None, None, None, None, None
