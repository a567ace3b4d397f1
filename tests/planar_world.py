"""A tiny analytic world for mapper tests: a textured ground plane z = 0 seen by a pitched camera."""

from __future__ import annotations


import torch

from warpsplat.camera import intrinsics, look_at, pixel_rays
from warpsplat.constants import REGOLITH, ROCK, SKY
from warpsplat.frame import Frame


def ground_frame(index: int, x: float, width: int = 32, height: int = 24, cam_height: float = 1.5) -> Frame:
    """Camera at (x, 0, cam_height) looking 4 m ahead at the ground; exact depth, colour, labels."""
    K = intrinsics(0.8 * width, 0.8 * width, width / 2, height / 2)
    c2w = look_at([x, 0.0, cam_height], [x + 4.0, 0.0, 0.0], dtype=torch.float64)
    rays = pixel_rays(K, width, height) @ c2w[:3, :3].T  # world direction of each pixel (z-depth 1)
    t = -cam_height / rays[..., 2]  # z-depth at which the ray meets z = 0
    hit = (rays[..., 2] < 0) & (t > 0)
    depth = torch.where(hit, t, torch.full_like(t, float("inf")))
    p = c2w[:3, 3] + rays * torch.where(hit, t, torch.zeros_like(t))[..., None]
    checker = ((torch.floor(p[..., 0] / 0.5) + torch.floor(p[..., 1] / 0.5)) % 2)  # 0.5 m squares
    shade = 0.25 + 0.5 * checker + 0.1 * torch.sin(3 * p[..., 0]) * torch.cos(2 * p[..., 1])
    rgb = (shade.clamp(0, 1) * 255).round().to(torch.uint8)[..., None].expand(height, width, 3).contiguous()
    rgb = torch.where(hit[..., None], rgb, torch.zeros_like(rgb))
    labels = torch.where(hit, torch.where(checker > 0, ROCK, REGOLITH), SKY).to(torch.uint8)
    return Frame(index=index, rgb=rgb, c2w=c2w.float(), K=K, timestamp=float(index), depth=depth.float(),
                 labels=labels)


def ground_traverse(n: int, step: float = 0.3, **kw) -> list[Frame]:
    return [ground_frame(i, i * step, **kw) for i in range(n)]
