"""``RasterizeGaussians``: the per-pixel blending kernels as a torch autograd op."""

from __future__ import annotations

import torch
import warp as wp

from .._warp import device_of, on_torch_stream, to_wp
from ..kernels import rasterize_backward as krb
from ..kernels import rasterize_forward as krf
from ..kernels.rasterize_common import SplatList
from .binning import tile_grid


def splat_list(tile_ranges, gaussian_ids, means2d, conics, opacities, features, depths, slopes,
               width: int, tile_size: int) -> SplatList:
    """The kernels' view of the sorted splats (zero-copy)."""
    s = SplatList()
    s.tile_ranges, s.gaussian_ids = to_wp(tile_ranges), to_wp(gaussian_ids)
    s.means2d, s.conics = to_wp(means2d, wp.vec2), to_wp(conics, wp.vec3)
    s.opacities, s.features, s.depths = to_wp(opacities), to_wp(features), to_wp(depths)
    s.depth_slopes = to_wp(slopes, wp.vec2)
    s.width, s.tiles_x, s.tile_size = width, tile_grid(width, 1, tile_size)[0], tile_size
    return s


class RasterizeGaussians(torch.autograd.Function):
    """Blend depth-sorted 2D Gaussians into an image.

    Inputs: means2d [N, 2], conics [N, 3], opacities [N] in [0, 1], features [N, C], depths [N], inverse-depth
    slopes [N, 2] (zeros: every splat at its centre depth), background [C] (differentiable), then
    the binning (tile_ranges [T, 2], gaussian_ids [M]), the image size and the binning's tile side
    (px). Outputs: features
    [H, W, C], expected depth [H, W], alpha [H, W].
    """

    @staticmethod
    def forward(ctx, means2d, conics, opacities, features, depths, slopes, background, tile_ranges, gaussian_ids,
                width, height, tile_size):
        dev = means2d.device
        C = features.shape[1]
        P = width * height
        out_features = torch.zeros(P, C, device=dev)
        out_depth = torch.zeros(P, device=dev)
        out_alpha = torch.zeros(P, device=dev)
        final_T = torch.zeros(P, device=dev)
        n_walked = torch.zeros(P, dtype=torch.int32, device=dev)
        with on_torch_stream(dev):
            wp.launch(
                krf.rasterize_fwd,
                dim=(height, width),
                inputs=[splat_list(tile_ranges, gaussian_ids, means2d, conics, opacities, features, depths, slopes,
                                   width, tile_size),
                        to_wp(background)],
                outputs=[to_wp(out_features), to_wp(out_depth), to_wp(out_alpha), to_wp(final_T), to_wp(n_walked)],
                device=device_of(means2d),
            )
        ctx.save_for_backward(means2d, conics, opacities, features, depths, slopes, tile_ranges, gaussian_ids,
                              out_features, out_depth, out_alpha, final_T, n_walked)
        ctx.size = (width, height, tile_size)
        return out_features.view(height, width, C), out_depth.view(height, width), out_alpha.view(height, width)

    @staticmethod
    def backward(ctx, v_features_out, v_depth_out, v_alpha_out):
        (means2d, conics, opacities, features, depths, slopes, tile_ranges, gaussian_ids,
         out_features, out_depth, out_alpha, final_T, n_walked) = ctx.saved_tensors
        width, height, tile_size = ctx.size
        P, C = out_features.shape
        v_features_out = v_features_out.reshape(P, C).contiguous()
        v_depth_out = v_depth_out.reshape(P).contiguous()
        v_alpha_out = v_alpha_out.reshape(P).contiguous()
        v_means2d = torch.zeros_like(means2d)
        v_conics = torch.zeros_like(conics)
        v_opacities = torch.zeros_like(opacities)
        v_features = torch.zeros_like(features)
        v_depths = torch.zeros_like(depths)
        v_slopes = torch.zeros_like(slopes)
        with on_torch_stream(means2d.device):
            wp.launch(
                krb.rasterize_bwd,
                dim=(height, width),
                inputs=[splat_list(tile_ranges, gaussian_ids, means2d, conics, opacities, features, depths, slopes,
                                   width, tile_size),
                        to_wp(out_features), to_wp(out_depth), to_wp(out_alpha), to_wp(n_walked),
                        to_wp(v_features_out), to_wp(v_depth_out), to_wp(v_alpha_out)],
                outputs=[to_wp(v_means2d, wp.vec2), to_wp(v_conics, wp.vec3), to_wp(v_opacities),
                         to_wp(v_features), to_wp(v_depths), to_wp(v_slopes, wp.vec2)],
                device=device_of(means2d),
            )
        v_background = None
        if ctx.needs_input_grad[6]:
            v_background = final_T @ v_features_out  # [C]: d out / d bg = T_final per pixel
        return (v_means2d, v_conics, v_opacities, v_features, v_depths, v_slopes, v_background,
                None, None, None, None, None)
