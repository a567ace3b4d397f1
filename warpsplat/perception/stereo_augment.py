"""Camera augmentations of stereo training batches, so that a network trained on renders holds on
real cameras; each keeps the pair consistent with its disparity target.

- camera effects, drawn for the left and the right image apart (two cameras never match exactly):
  brightness, contrast, saturation and hue (kornia ``ColorJiggle``), gamma, exposure gain, vignetting
  (radial fall-off), Gaussian defocus blur, read and shot noise. They move no pixel, so the disparity
  stays;
- zoom of the whole pair then a crop back to its size (the same window for left, right and depth):
  disparities grow with the zoom, which the target follows through ``fx``;
- rectification error: a small vertical shift and in-plane rotation of the right image alone (the
  target is defined on the left image, which stays).

Random baselines come from the data (``make-depth-data`` draws one per set). Draws come from the
``torch.Generator`` passed in (the trainer's, checkpointed), so a resumed run sees the same ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from ..constants import (STEREO_AUG_BLUR_PROB, STEREO_AUG_BLUR_SIGMA, STEREO_AUG_COLOUR, STEREO_AUG_EXPOSURE,
                         STEREO_AUG_GAMMA, STEREO_AUG_HUE, STEREO_AUG_NOISE, STEREO_AUG_RECTIFY_ROTATION,
                         STEREO_AUG_RECTIFY_SHIFT, STEREO_AUG_SCALE, STEREO_AUG_VIGNETTE)


@dataclass(frozen=True)
class StereoAugmentConfig:
    colour: float = STEREO_AUG_COLOUR
    hue: float = STEREO_AUG_HUE
    gamma: tuple = STEREO_AUG_GAMMA
    exposure: tuple = STEREO_AUG_EXPOSURE
    vignette: float = STEREO_AUG_VIGNETTE
    blur_sigma: tuple = STEREO_AUG_BLUR_SIGMA
    blur_prob: float = STEREO_AUG_BLUR_PROB
    noise: float = STEREO_AUG_NOISE
    scale: tuple = STEREO_AUG_SCALE
    rectify_shift: float = STEREO_AUG_RECTIFY_SHIFT
    rectify_rotation: float = STEREO_AUG_RECTIFY_ROTATION


def _uniform(n: int, lo: float, hi: float, gen: torch.Generator) -> torch.Tensor:
    return lo + (hi - lo) * torch.rand(n, generator=gen)  # [n]


def vignette(height: int, width: int, strength: torch.Tensor) -> torch.Tensor:
    """Brightness factors ``1 - s r^2`` (``r`` = 1 at the corners).  # [B] -> [B, 1, H, W]"""
    y = torch.linspace(-1.0, 1.0, height)[:, None]
    x = torch.linspace(-1.0, 1.0, width)[None, :]
    r2 = (x * x + y * y) / 2.0
    return 1.0 - strength.view(-1, 1, 1, 1) * r2


def camera_effects(images: torch.Tensor, gen: torch.Generator, cfg: StereoAugmentConfig = StereoAugmentConfig()
                   ) -> torch.Tensor:
    """Colour, gamma, exposure, vignetting, blur and noise, each image of the batch with its own draw.
    # [B, 3, H, W] float 0..255 -> same, in [0, 255]"""
    import kornia.augmentation as K

    B, _, H, W = images.shape
    x = images / 255.0
    seed = int(torch.randint(0, 2**31 - 1, (1,), generator=gen))
    with torch.random.fork_rng(devices=[x.device] if x.is_cuda else []):
        torch.manual_seed(seed)  # kornia draws from the global generator: seed it from ours
        x = K.ColorJiggle(brightness=cfg.colour, contrast=cfg.colour, saturation=cfg.colour, hue=cfg.hue, p=1.0)(x)
        x = K.RandomGamma(gamma=cfg.gamma, p=1.0)(x)
        kernel = 2 * math.ceil(3 * cfg.blur_sigma[1]) + 1
        x = K.RandomGaussianBlur((kernel, kernel), cfg.blur_sigma, p=cfg.blur_prob)(x)
    log_gain = _uniform(B, math.log(cfg.exposure[0]), math.log(cfg.exposure[1]), gen).exp()
    x = x * log_gain.view(-1, 1, 1, 1).to(x) * vignette(H, W, _uniform(B, 0.0, cfg.vignette, gen)).to(x)
    read, shot = (_uniform(B, 0.0, cfg.noise, gen).view(-1, 1, 1, 1).to(x) for _ in range(2))
    noise = torch.randn(x.shape, generator=gen).to(x)
    x = x + noise * torch.sqrt(read ** 2 + shot ** 2 * x.clamp_min(0.0))
    return x.clamp(0.0, 1.0) * 255.0


def zoom_pair(left: torch.Tensor, right: torch.Tensor, depth: torch.Tensor, fx: torch.Tensor, scale: float,
              top: int, left_px: int):
    """Zoom the pair and its depth by ``scale`` >= 1 and crop the original size back from (``top``,
    ``left_px``) of the zoomed frame; returns (left, right, depth, fx) with ``fx`` scaled as the width.
    # [B, 3, H, W] x2, [B, H, W], [B] -> same shapes"""
    if scale < 1.0:
        raise ValueError(f"scale must be >= 1, got {scale}")
    H, W = depth.shape[-2:]
    h, w = round(H * scale), round(W * scale)
    if not (0 <= top <= h - H and 0 <= left_px <= w - W):
        raise ValueError(f"crop offset ({top}, {left_px}) outside the zoomed {w}x{h} frame")
    big = lambda x, mode: F.interpolate(x, size=(h, w), mode=mode, **({} if mode == "nearest" else  # noqa: E731
                                                                     {"align_corners": False}))
    win = lambda x: x[..., top:top + H, left_px:left_px + W]  # noqa: E731
    left, right = (win(big(x, "bilinear")) for x in (left, right))
    depth = win(big(depth[:, None], "nearest"))[:, 0]
    return left, right, depth, fx * (w / W)


def rectification_error(images: torch.Tensor, shift_px: torch.Tensor, rotation_deg: torch.Tensor) -> torch.Tensor:
    """Each image shifted down by ``shift_px`` and rotated by ``rotation_deg`` about its centre (bilinear,
    borders replicated).  # [B, 3, H, W], [B], [B] -> [B, 3, H, W]"""
    B, _, H, W = images.shape
    a = torch.deg2rad(rotation_deg.to(images))
    cos, sin = torch.cos(a), torch.sin(a)
    # output pixel (x, y) samples the input at R^-1 (x - c, y - c - shift) + c, in normalised coordinates
    theta = torch.zeros(B, 2, 3, dtype=images.dtype, device=images.device)
    sx, sy = (W - 1) / 2.0, (H - 1) / 2.0  # pixel -> normalised scale (align_corners=True)
    theta[:, 0, 0], theta[:, 0, 1] = cos, sin * sy / sx
    theta[:, 1, 0], theta[:, 1, 1] = -sin * sx / sy, cos
    shift = shift_px.to(images)
    theta[:, 0, 2], theta[:, 1, 2] = -sin * shift / sx, -cos * shift / sy
    grid = F.affine_grid(theta, (B, 3, H, W), align_corners=True)
    return F.grid_sample(images, grid, mode="bilinear", padding_mode="border", align_corners=True)


def augment_stereo(batch: dict, gen: torch.Generator, cfg: StereoAugmentConfig = StereoAugmentConfig()) -> dict:
    """A training batch (``left, right`` [B, 3, H, W] 0..255, ``depth`` [B, H, W], ``fx``, ``baseline`` [B])
    with every augmentation applied: zoom (one per batch), rectification error of the right image,
    camera effects apart for left and right. Returns a new dict with float images."""
    left, right = batch["left"].float(), batch["right"].float()
    depth, fx = batch["depth"], batch["fx"].float()
    B, _, H, W = left.shape
    scale = float(_uniform(1, *cfg.scale, gen))
    if scale > 1.0:
        h, w = round(H * scale), round(W * scale)
        top, left_px = (int(torch.randint(0, n + 1, (1,), generator=gen)) for n in (h - H, w - W))
        left, right, depth, fx = zoom_pair(left, right, depth, fx, scale, top, left_px)
    shift = _uniform(B, -cfg.rectify_shift, cfg.rectify_shift, gen)
    rotation = _uniform(B, -cfg.rectify_rotation, cfg.rectify_rotation, gen)
    right = rectification_error(right, shift, rotation)
    left, right = camera_effects(left, gen, cfg), camera_effects(right, gen, cfg)
    return {**batch, "left": left, "right": right, "depth": depth, "fx": fx}
