"""The standard 3DGS rasterization constants, in one place (plain Python numbers).

Kernels turn them into ``wp.constant``s; the torch reference and the library import them from here
(through ``warpsplat.constants``), so the tiled kernels and the dense oracle can never disagree.
"""

TILE_SIZE = 16  # pixels per tile side
BLUR_2D = 0.3  # px^2 added to the 2D covariance diagonal (low-pass filter)
NEAR_PLANE = 0.01  # m; Gaussians closer than this (or behind the camera) are culled
FAR_PLANE = 1.0e10  # m; default far plane
ALPHA_MAX = 0.99  # alpha = min(ALPHA_MAX, opacity * exp(-power))
ALPHA_MIN = 1.0 / 255.0  # a Gaussian whose alpha is below this at a pixel is skipped there
TRANSMITTANCE_MIN = 1.0e-4  # stop blending a pixel once its transmittance would fall below this
FOV_CLAMP = 0.3  # the EWA Jacobian clamps x/z, y/z to the image extent plus this fraction of tan(fov/2)
