"""The standard 3DGS rasterization constants, in one place (plain Python numbers).

Kernels turn them into ``wp.constant``s; the torch reference and the library import them from here
(through ``warpsplat.constants``), so the tiled kernels and the dense oracle can never disagree.
"""

TILE_SIZE = 16  # pixels per tile side (3DGS's), the default on a CUDA device
# pixels per tile side on the CPU device: Warp's CPU backend runs one pixel after another, so nothing
# is shared across a tile and a pixel's cost is the length of its tile's list; a Gaussian of extent
# r px is listed in ~ N (tile + 2 r)^2 / image area of the tiles, so smaller tiles walk fewer entries
# (the image and its gradients are the same for any tile size). Measured: benchmarks/RESULTS.md
CPU_TILE_SIZE = 4
BLUR_2D = 0.3  # px^2 added to the 2D covariance diagonal (low-pass filter)
NEAR_PLANE = 0.01  # m; Gaussians closer than this (or behind the camera) are culled
FAR_PLANE = 1.0e10  # m; default far plane
ALPHA_MAX = 0.99  # alpha = min(ALPHA_MAX, opacity * exp(-power))
ALPHA_MIN = 1.0 / 255.0  # a Gaussian whose alpha is below this at a pixel is skipped there
TRANSMITTANCE_MIN = 1.0e-4  # stop blending a pixel once its transmittance would fall below this
FOV_CLAMP = 0.3  # the EWA Jacobian clamps x/z, y/z to the image extent plus this fraction of tan(fov/2)
# Plane depth (depth_mode "plane"): each splat's depth at a pixel is where the pixel's ray meets the
# Gaussian's local plane (through the mean, normal = its shortest axis). Inverse depth is linear in the
# pixel offset, 1/z = 1/z_c + g . d, with g = n_xy / (f (n . p)); near-parallel planes fall back to
# the centre depth smoothly by using (n . p) / ((n . p)^2 + eps^2 |p|^2) in place of 1 / (n . p).
PLANE_DEPTH_EPS = 0.02  # eps: the fall-back angle's cosine (ray to the mean vs the plane normal)
PLANE_DEPTH_RATIO = 2.0  # per-pixel depth stays within [z_c / ratio, z_c * ratio] of the centre's
