"""Render a random Gaussian scene, then fit a second random scene to that image (the rasterizer alone).

    python examples/fit_random_scene.py --out fit.png [--steps 300] [--device cuda]

Writes a PNG with the target, the start and the fitted image and prints the loss drop.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import torch

import warpsplat as ws
from warpsplat.camera import intrinsics
from warpsplat.cli import image_size


def random_gaussians(n: int, seed: int, device) -> dict:
    g = torch.Generator().manual_seed(seed)
    z = 3 + torch.rand(n, generator=g)
    xy = (torch.rand(n, 2, generator=g) * 2 - 1) * z[:, None] * 0.6
    return {"means": torch.cat([xy, z[:, None]], 1), "quats": torch.randn(n, 4, generator=g),
            "log_scales": math.log(0.08) + 0.4 * torch.randn(n, 3, generator=g),
            "opacity_logits": torch.randn(n, generator=g), "colors": torch.rand(n, 3, generator=g)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="fit.png")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--gaussians", type=int, default=200)
    ap.add_argument("--size", type=image_size, default="96x72", metavar="WxH")
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    args = ap.parse_args(argv)
    W, H = args.size
    K = intrinsics(0.9 * W, 0.9 * W, W / 2, H / 2).to(args.device)
    viewmat = torch.eye(4, device=args.device)

    def draw(p):
        return ws.render(p["means"], p["quats"], p["log_scales"], p["opacity_logits"], p["colors"], viewmat, K, W, H).rgb

    target_scene = {k: v.to(args.device) for k, v in random_gaussians(args.gaussians, 0, args.device).items()}
    with torch.no_grad():
        target = draw(target_scene)
    params = {k: v.to(args.device).requires_grad_(True) for k, v in random_gaussians(args.gaussians, 1, args.device).items()}
    lrs = {"means": 2e-3, "quats": 1e-2, "log_scales": 2e-2, "opacity_logits": 5e-2, "colors": 3e-2}
    opt = torch.optim.Adam([{"params": [params[k]], "lr": lr} for k, lr in lrs.items()])
    with torch.no_grad():
        start = draw(params)
    first = last = None
    for step in range(args.steps):
        loss = (draw(params) - target).abs().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        first = loss.item() if first is None else first
        last = loss.item()
    with torch.no_grad():
        fitted = draw(params)
    strip = torch.cat([target, start, fitted], dim=1).clamp(0, 1).cpu().numpy()
    import cv2

    cv2.imwrite(args.out, cv2.cvtColor((strip * 255).astype(np.uint8), cv2.COLOR_RGB2BGR))
    print(f"L1 {first:.4f} -> {last:.4f} in {args.steps} steps; target | start | fitted -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
