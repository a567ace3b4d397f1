"""Random Gaussian scenes and cameras for the rasterizer tests (float32 on the CPU)."""

from __future__ import annotations

import math

import torch

from warpsplat.camera import intrinsics


def random_viewmat(gen: torch.Generator, max_angle=0.3, max_shift=0.3) -> torch.Tensor:
    """A world-to-camera rigid transform with a small random rotation and translation.  # [4, 4]"""
    axis = torch.randn(3, generator=gen, dtype=torch.float64)
    axis = axis / axis.norm()
    angle = (torch.rand(1, generator=gen, dtype=torch.float64) * 2 - 1) * max_angle
    Kx = torch.tensor([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]], dtype=torch.float64)
    R = torch.eye(3, dtype=torch.float64) + torch.sin(angle) * Kx + (1 - torch.cos(angle)) * Kx @ Kx
    V = torch.eye(4, dtype=torch.float64)
    V[:3, :3] = R
    V[:3, 3] = (torch.rand(3, generator=gen, dtype=torch.float64) * 2 - 1) * max_shift
    return V.float()


def random_scene(seed: int, n: int, width: int, height: int, channels: int = 3, spread: float = 1.3,
                 depth: float = 3.0, log_scale: float = -2.3):
    """n Gaussians in front of a camera, some reaching past the image borders.

    Returns a dict of means [n, 3], quats [n, 4], log_scales [n, 3], opacity_logits [n],
    features [n, C], viewmat [4, 4], K [3, 3], background [C], width, height."""
    g = torch.Generator().manual_seed(seed)
    f = 1.1 * max(width, height)
    K = intrinsics(f, f * 1.05, width / 2 + 1.3, height / 2 - 0.7)
    z = depth + (torch.rand(n, generator=g) * 2 - 1) * 1.5
    x = (torch.rand(n, generator=g) * 2 - 1) * spread * z * (width / 2) / f
    y = (torch.rand(n, generator=g) * 2 - 1) * spread * z * (height / 2) / f
    viewmat = random_viewmat(g, max_angle=0.05, max_shift=0.05)
    cam = torch.stack([x, y, z], -1)
    means = (cam - viewmat[:3, 3]) @ viewmat[:3, :3]  # world = R^T (cam - t)
    return dict(
        means=means,
        quats=torch.randn(n, 4, generator=g),
        log_scales=log_scale + 0.5 * torch.randn(n, 3, generator=g) + math.log(max(width, height) / 32),
        opacity_logits=torch.randn(n, generator=g) * 1.5 + 0.5,
        features=torch.rand(n, channels, generator=g),
        viewmat=viewmat,
        K=K,
        background=torch.rand(channels, generator=g),
        width=width,
        height=height,
    )


ARG_ORDER = ("means", "quats", "log_scales", "opacity_logits", "features", "viewmat", "K", "width", "height")
DIFF_INPUTS = ("means", "quats", "log_scales", "opacity_logits", "features", "viewmat", "background")
