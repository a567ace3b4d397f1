"""``RasterizeGaussians``: the blending kernels as a torch autograd op, on one of three paths.

"tile" (``kernels.rasterize_tiled``): one block per 16x16 tile, batches of the tile's list in shared
memory, block-wide early exit and gradient reduction, for CUDA; "warp": the same kernels with one
32-thread block (a warp) per 8x4 part of a tile, so every reduction is a warp's and each warp skips
what none of its pixels uses. Both need a binning on TILE_SIZE tiles; "warp" is CUDA's default
(``DEFAULT_RASTERIZER_PATHS``). "pixel" (``kernels.rasterize_forward`` / ``rasterize_backward``): one
thread per pixel, on a binning of any tile side (the CPU's default: CPU_TILE_SIZE), the CPU's path and
the reference. All three give the same images and gradients (to float32 rounding). The path is chosen
here and only here: the op's ``path`` argument, else the innermost :func:`rasterizer_path`, else the
device's default; the tile side with it (:func:`resolve_tiling`).
"""

from __future__ import annotations

import contextlib
import contextvars
import os

import torch
import warp as wp

from .._warp import cpu_blocks_supported, device_of, launch_tiled, on_torch_stream, to_wp
from ..constants import DEFAULT_RASTERIZER_PATHS, TILE_SIZE
from ..kernels import rasterize_backward as krb
from ..kernels import rasterize_forward as krf
from ..kernels import rasterize_tiled as krt
from ..kernels.rasterize_common import SplatGrads, SplatList
from .binning import check_tile_size, default_tile_size, tile_grid

PATHS = ("tile", "warp", "pixel")
TILED_BLOCKS = {"tile": krt.TILE_BLOCK, "warp": krt.WARP_BLOCK}  # the tiled paths' block shapes
RASTERIZER_PATH_ENV = "WARPSPLAT_RASTERIZER"  # overrides the device's default path (whole runs, benchmarks)
_path_choice = contextvars.ContextVar("rasterizer_path", default=None)


def check_path(path) -> str:
    """``path`` if it names a rasterizer path; ``ValueError`` naming the argument otherwise."""
    if path not in PATHS:
        raise ValueError(f"path must be one of {PATHS}, got {path!r}")
    return path


def default_path(device: torch.device) -> str:
    """The ``WARPSPLAT_RASTERIZER`` environment variable (one of ``PATHS``) where set, else the
    device type's entry of ``DEFAULT_RASTERIZER_PATHS``."""
    chosen = os.environ.get(RASTERIZER_PATH_ENV)
    if chosen:
        if chosen not in PATHS:
            raise ValueError(f"{RASTERIZER_PATH_ENV} must be one of {PATHS}, got {chosen!r}")
        return chosen if tile_path_available(device) else "pixel"
    return DEFAULT_RASTERIZER_PATHS.get(device.type, "pixel")


def tile_path_available(device: torch.device) -> bool:
    """Whether the tiled kernels run on ``device`` (always on CUDA; on the CPU with warp >= 1.20)."""
    return device.type == "cuda" or cpu_blocks_supported()


@contextlib.contextmanager
def rasterizer_path(path: str):
    """Render with ``path`` (one of ``PATHS``) meanwhile, on every device (tests, benchmarks)."""
    token = _path_choice.set(check_path(path))
    try:
        yield
    finally:
        _path_choice.reset(token)


def resolve_path(path, device: torch.device) -> str:
    """The path a launch on ``device`` takes: ``path``, else the current :func:`rasterizer_path`, else
    :func:`default_path`. ``ValueError`` for an unknown name or a tiled path where it cannot run."""
    path = path if path is not None else _path_choice.get()
    if path is None:
        return default_path(device)
    if check_path(path) in TILED_BLOCKS and not tile_path_available(device):
        raise ValueError(f"path {path!r} needs warp >= 1.20 on the CPU (this is {wp.__version__}); use 'pixel'")
    return path


def resolve_tiling(path, tile_size, device: torch.device) -> tuple[str, int]:
    """(path, tile side in px) of a launch on ``device``: the path as :func:`resolve_path` picks it;
    ``tile_size`` None: ``TILE_SIZE`` on the tiled paths (their blocks cover TILE_SIZE tiles, compile-time),
    the device's (``binning.default_tile_size``) on "pixel", which honours any side. ``ValueError``
    naming ``tile_size`` for a bad one, or for any side but ``TILE_SIZE`` on a tiled path."""
    path = resolve_path(path, device)
    if tile_size is None:
        return path, TILE_SIZE if path in TILED_BLOCKS else default_tile_size(device)
    if check_tile_size(tile_size) != TILE_SIZE and path in TILED_BLOCKS:
        raise ValueError(f"tile_size must be {TILE_SIZE} on the {path!r} rasterizer path (its blocks cover "
                         f"{TILE_SIZE}x{TILE_SIZE} px tiles), got {tile_size}; other sides need the 'pixel' path")
    return path, tile_size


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


def _vectors(t: torch.Tensor) -> wp.array:
    """[P, C] (or [C]: one row) as a Warp array of P length-C vectors, the tiled kernels' layout."""
    t = t.reshape(-1, t.shape[-1])
    return to_wp(t, wp.types.vector(length=t.shape[1], dtype=wp.float32))


class RasterizeGaussians(torch.autograd.Function):
    """Blend depth-sorted 2D Gaussians into an image.

    Inputs: means2d [N, 2], conics [N, 3], opacities [N] in [0, 1], features [N, C], depths [N], inverse-depth
    slopes [N, 2] (zeros: every splat at its centre depth), background [C] (differentiable), then
    the binning (tile_ranges [T, 2], gaussian_ids [M]), the image size, the binning's tile side (px)
    and optionally the path ("tile" | "warp" | "pixel"; None: see :func:`resolve_path`; a tiled path needs a
    TILE_SIZE side, :func:`resolve_tiling`). Outputs: features [H, W, C], expected depth [H, W],
    alpha [H, W].
    """

    @staticmethod
    def forward(ctx, means2d, conics, opacities, features, depths, slopes, background, tile_ranges, gaussian_ids,
                width, height, tile_size, path=None):
        dev = means2d.device
        C = features.shape[1]
        # no channels: nothing to keep in registers
        path, tile_size = resolve_tiling(path if C > 0 else "pixel", tile_size, dev)
        P = width * height
        out_features = torch.zeros(P, C, device=dev)
        out_depth = torch.zeros(P, device=dev)
        out_alpha = torch.zeros(P, device=dev)
        final_T = torch.zeros(P, device=dev)
        n_walked = torch.zeros(P, dtype=torch.int32, device=dev)
        s = splat_list(tile_ranges, gaussian_ids, means2d, conics, opacities, features, depths, slopes, width,
                       tile_size)
        outputs = [to_wp(out_depth), to_wp(out_alpha), to_wp(final_T), to_wp(n_walked)]
        wdev = device_of(means2d)
        with on_torch_stream(dev):
            if path in TILED_BLOCKS:
                block = TILED_BLOCKS[path]
                launch_tiled(krt.forward_kernel(C, block), tile_ranges.shape[0] * krt.blocks_per_tile(block),
                             krt.block_threads(block),
                             inputs=[s, _vectors(features), _vectors(background), height],
                             outputs=[_vectors(out_features), *outputs], device=wdev)
            else:
                wp.launch(krf.rasterize_fwd, dim=(height, width), inputs=[s, to_wp(background)],
                          outputs=[to_wp(out_features), *outputs], device=wdev)
        ctx.save_for_backward(means2d, conics, opacities, features, depths, slopes, background, tile_ranges,
                              gaussian_ids, out_features, out_depth, out_alpha, final_T, n_walked)
        ctx.size = (width, height, tile_size)
        ctx.path = path
        return out_features.view(height, width, C), out_depth.view(height, width), out_alpha.view(height, width)

    @staticmethod
    def backward(ctx, v_features_out, v_depth_out, v_alpha_out):
        (means2d, conics, opacities, features, depths, slopes, background, tile_ranges, gaussian_ids,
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
        s = splat_list(tile_ranges, gaussian_ids, means2d, conics, opacities, features, depths, slopes, width,
                       tile_size)
        v = SplatGrads()
        v.means2d, v.conics, v.opacities = to_wp(v_means2d, wp.vec2), to_wp(v_conics, wp.vec3), to_wp(v_opacities)
        v.features, v.depths, v.depth_slopes = to_wp(v_features), to_wp(v_depths), to_wp(v_slopes, wp.vec2)
        wdev = device_of(means2d)
        with on_torch_stream(means2d.device):
            if ctx.path in TILED_BLOCKS:
                block = TILED_BLOCKS[ctx.path]
                launch_tiled(krt.backward_kernel(C, block), tile_ranges.shape[0] * krt.blocks_per_tile(block),
                             krt.block_threads(block),
                             inputs=[s, _vectors(features), _vectors(background), height, to_wp(final_T),
                                     to_wp(n_walked), _vectors(v_features_out), to_wp(v_depth_out),
                                     to_wp(v_alpha_out)],
                             outputs=[v], device=wdev)
            else:
                wp.launch(krb.rasterize_bwd, dim=(height, width),
                          inputs=[s, to_wp(out_features), to_wp(out_depth), to_wp(out_alpha), to_wp(n_walked),
                                  to_wp(v_features_out), to_wp(v_depth_out), to_wp(v_alpha_out)],
                          outputs=[v], device=wdev)
        v_background = None
        if ctx.needs_input_grad[6]:
            v_background = final_T @ v_features_out  # [C]: d out / d bg = T_final per pixel
        return (v_means2d, v_conics, v_opacities, v_features, v_depths, v_slopes, v_background,
                None, None, None, None, None, None)
