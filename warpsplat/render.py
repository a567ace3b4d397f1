"""The public rendering entry: Gaussians + camera -> RGB, depth, alpha and semantics in one pass."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch

from .constants import FAR_PLANE, NEAR_PLANE
from .ops.binning import bin_gaussians
from .ops.checks import check_finite, check_image_size, check_tensor
from .ops.projection import ProjectGaussians
from .ops.rasterize import RasterizeGaussians, resolve_tiling

_DEPTH_EPS = 1e-6  # alpha below which the alpha-normalised depth is 0 (no surface)
DEPTH_MODES = ("plane", "center")


def check_depth_mode(depth_mode) -> bool:
    """True for "plane" (ray-plane depth per pixel), False for "center"; ValueError otherwise."""
    if depth_mode not in DEPTH_MODES:
        raise ValueError(f"depth_mode must be one of {DEPTH_MODES}, got {depth_mode!r}")
    return depth_mode == "plane"


@dataclass
class Rasterization:
    """Raw output of :func:`rasterize_features`."""

    features: torch.Tensor  # [H, W, C] blended features, background included
    depth: torch.Tensor  # [H, W] expected depth sum_i w_i z_i (z_i per pixel, see depth_mode)
    alpha: torch.Tensor  # [H, W] 1 - final transmittance
    means2d: torch.Tensor  # [N, 2] projected centres (px), 0 for culled Gaussians
    depths: torch.Tensor  # [N] camera-frame z (m), 0 for culled Gaussians
    radii: torch.Tensor  # [N] int32 opacity-aware screen radius (px), 0 = culled
    num_intersections: int  # Gaussian-tile pairs blended


@dataclass
class RenderOutput:
    """What :func:`render` draws for one camera."""

    rgb: torch.Tensor  # [H, W, 3]
    depth: torch.Tensor  # [H, W] expected depth sum_i w_i z_i (m)
    depth_normalized: torch.Tensor  # [H, W] depth / alpha (m), 0 where alpha ~ 0
    alpha: torch.Tensor  # [H, W]
    semantics: Optional[torch.Tensor]  # [H, W, K] blended class probabilities (not alpha-normalised)
    extra: Optional[torch.Tensor]  # [H, W, E] blended extra features
    means2d: torch.Tensor  # [N, 2]
    depths: torch.Tensor  # [N]
    radii: torch.Tensor  # [N] int32

    @property
    def visible(self) -> torch.Tensor:
        """[N] bool: the Gaussian touched at least one tile of this view."""
        return self.radii > 0


def rasterize_features(means, quats, log_scales, opacity_logits, features, viewmat, K, width, height,
                       background=None, near=NEAR_PLANE, far=FAR_PLANE, validate=True,
                       depth_mode="plane", tile_size=None) -> Rasterization:
    """Project, bin, sort and blend N Gaussians with a feature vector each (any channel count C).

    ``depth_mode`` "plane": a splat's depth at a pixel is where the pixel's ray meets the Gaussian's
    plane (through its mean, normal = its shortest axis; near-parallel planes fall back to the centre
    depth, see ``kernels.constants``), as 2DGS / RaDe-GS / PGSR draw it; "center": its centre's depth
    everywhere (3DGS; biased near on surfaces seen at grazing angles).

    means [N, 3], quats [N, 4] (w, x, y, z; normalised inside), log_scales [N, 3],
    opacity_logits [N], features [N, C], viewmat [4, 4] world-to-camera, K [3, 3], background [C]
    (default zeros). Runs on the inputs' device (CPU or CUDA); computes in float32 and returns
    gradients in the inputs' dtypes. Differentiable in every floating input but K. ``tile_size``: the
    binning's tile side in px (None: the rasterizer path's, ``ops.rasterize.resolve_tiling``: 16 on
    the tiled paths ("tile", "warp"), which take no other, ``CPU_TILE_SIZE`` on the CPU's "pixel" path); it changes
    the speed only, not the result.
    """
    width, height = check_image_size(width, height)
    plane_depth = check_depth_mode(depth_mode)
    dev = means.device if isinstance(means, torch.Tensor) else None
    check_tensor("means", means, (None, 3))
    n = means.shape[0]
    check_tensor("quats", quats, (n, 4), dev)
    check_tensor("log_scales", log_scales, (n, 3), dev)
    check_tensor("opacity_logits", opacity_logits, (n,), dev)
    check_tensor("features", features, (n, None), dev)
    check_tensor("viewmat", viewmat, (4, 4), dev)
    check_tensor("K", K, (3, 3), dev)
    C = features.shape[1]
    path, tile_size = resolve_tiling(None, tile_size, means.device)
    if background is None:
        background = torch.zeros(C, device=dev)
    check_tensor("background", background, (C,), dev)
    if not (near > 0 and far > near):
        raise ValueError(f"near and far must satisfy 0 < near < far, got near={near}, far={far}")
    if validate:
        check_finite({"means": means, "quats": quats, "log_scales": log_scales, "features": features,
                      "opacity_logits": opacity_logits, "viewmat": viewmat, "K": K, "background": background})
        if not (K[0, 0] > 0 and K[1, 1] > 0):
            raise ValueError("K must have positive focal lengths fx = K[0, 0] and fy = K[1, 1]")

    f32 = [t.float().contiguous() for t in (means, quats, log_scales, opacity_logits, features, viewmat, K, background)]
    means, quats, log_scales, opacity_logits, features, viewmat, K, background = f32
    opacities = torch.sigmoid(opacity_logits)
    means2d, conics, depths, slopes, radii, tile_min, tile_max, tiles_touched = ProjectGaussians.apply(
        means, quats, log_scales, viewmat, opacities.detach(), K, width, height, near, far, plane_depth, tile_size
    )
    with torch.no_grad():
        tile_ranges, gaussian_ids = bin_gaussians(tile_min, tile_max, depths, tiles_touched, width, height, tile_size)
    out, depth, alpha = RasterizeGaussians.apply(
        means2d, conics, opacities, features, depths, slopes, background, tile_ranges, gaussian_ids, width, height,
        tile_size, path
    )
    return Rasterization(out, depth, alpha, means2d, depths, radii, int(gaussian_ids.shape[0]))


def render(means, quats, log_scales, opacity_logits, colors, viewmat, K, width, height, *,
           semantic_logits=None, extra_features=None, background=None, near=NEAR_PLANE, far=FAR_PLANE,
           validate=True, depth_mode="plane", tile_size=None) -> RenderOutput:
    """Render colours, depth, alpha and semantic probabilities of N Gaussians in one pass.

    colors [N, 3] (linear RGB), semantic_logits [N, K] (softmax inside, blended as probabilities),
    extra_features [N, E]; background [3] is the RGB behind everything (default black; semantics and
    extra features have a zero background); ``depth_mode`` "plane" | "center"; ``tile_size`` px or None. See
    :func:`rasterize_features` for the other inputs.
    """
    check_tensor("colors", colors, (None, 3))
    parts, sizes = [colors], [3]
    if semantic_logits is not None:
        check_tensor("semantic_logits", semantic_logits, (colors.shape[0], None), colors.device)
        parts.append(torch.softmax(semantic_logits.float(), dim=-1))
        sizes.append(semantic_logits.shape[1])
    if extra_features is not None:
        check_tensor("extra_features", extra_features, (colors.shape[0], None), colors.device)
        parts.append(extra_features)
        sizes.append(extra_features.shape[1])
    bg = torch.zeros(sum(sizes), device=colors.device)
    if background is not None:
        check_tensor("background", background, (3,), colors.device)
        bg = torch.cat([background.float(), bg[3:]])
    feats = torch.cat([p.float() for p in parts], dim=1)
    r = rasterize_features(means, quats, log_scales, opacity_logits, feats, viewmat, K, width, height,
                           background=bg, near=near, far=far, validate=validate, depth_mode=depth_mode,
                           tile_size=tile_size)
    chunks = list(torch.split(r.features, sizes, dim=-1))
    rgb = chunks.pop(0)
    semantics = chunks.pop(0) if semantic_logits is not None else None
    extra = chunks.pop(0) if extra_features is not None else None
    depth_normalized = torch.where(r.alpha > _DEPTH_EPS, r.depth / r.alpha.clamp_min(_DEPTH_EPS),
                                   torch.zeros_like(r.depth))
    return RenderOutput(rgb, r.depth, depth_normalized, r.alpha, semantics, extra, r.means2d, r.depths, r.radii)
