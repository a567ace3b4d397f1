"""Training augmentations that fit a rover camera, through kornia, on the batch's device: brightness
shift and exposure (gamma) on the image; horizontal flip and random resized crop on image and labels
alike (labels resampled nearest). No vertical flip or rotation: the sky stays up, the horizon level.
Random draws come from torch's global generator (seeded and checkpointed by the trainer)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from ...constants import SEG_AUG_BRIGHTNESS, SEG_AUG_CROP_SCALE, SEG_AUG_FLIP_PROB, SEG_AUG_GAMMA


class RoverAugment(torch.nn.Module):
    """``(images [B, 3, H, W] float in [0, 1], labels [B, H, W] int) -> the same, augmented``."""

    def __init__(self, height: int, width: int, brightness: float = SEG_AUG_BRIGHTNESS,
                 gamma: tuple = SEG_AUG_GAMMA, crop_scale: tuple = SEG_AUG_CROP_SCALE,
                 flip_prob: float = SEG_AUG_FLIP_PROB):
        super().__init__()
        import kornia.augmentation as K

        aspect = width / height
        self.photometric = K.AugmentationSequential(
            K.RandomBrightness(brightness=(1.0 - brightness, 1.0 + brightness), p=0.8),
            K.RandomGamma(gamma=gamma, p=0.8),
        )
        self.geometric = K.AugmentationSequential(
            K.RandomHorizontalFlip(p=flip_prob),
            K.RandomResizedCrop((height, width), scale=crop_scale, ratio=(0.8 * aspect, 1.25 * aspect), p=0.7),
            data_keys=["input", "mask"],
        )

    def forward(self, images: torch.Tensor, labels: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        images = self.photometric(images).clamp(0.0, 1.0)
        images, mask = self.geometric(images, labels[:, None].to(images.dtype))
        return images, mask[:, 0].round().long()


def random_crop(images: torch.Tensor, labels: torch.Tensor, size: tuple) -> tuple[torch.Tensor, torch.Tensor]:
    """One random ``size`` (width, height) window of the whole batch (offsets from torch's global
    generator); the batch itself if it is not larger.  # [B, C, H, W], [B, H, W] -> [B, C, h, w], [B, h, w]"""
    w, h = size
    H, W = images.shape[-2:]
    if h >= H and w >= W:
        return images, labels
    h, w = min(h, H), min(w, W)
    top = int(torch.randint(0, H - h + 1, ()))
    left = int(torch.randint(0, W - w + 1, ()))
    return images[..., top:top + h, left:left + w], labels[..., top:top + h, left:left + w]


def resize_batch(images: torch.Tensor, labels: torch.Tensor, size: tuple) -> tuple[torch.Tensor, torch.Tensor]:
    """The batch at ``size`` (width, height): images area-averaged, labels nearest.
    # [B, C, H, W], [B, H, W] -> [B, C, h, w], [B, h, w]"""
    w, h = size
    if tuple(images.shape[-2:]) == (h, w):
        return images, labels
    return (F.interpolate(images, size=(h, w), mode="area"),
            F.interpolate(labels[:, None].float(), size=(h, w), mode="nearest")[:, 0].to(labels.dtype))


def scaled_window(frame: tuple, crop: tuple, scale: float) -> tuple[tuple, tuple]:
    """For frames of ``frame`` (width, height) px trained at ``scale``: the window (W, H) to cut from
    the frame, ``crop`` / scale clipped to the frame, and the size (W, H) it is resized to."""
    W, H = frame
    window = (min(W, round(crop[0] / scale)), min(H, round(crop[1] / scale)))
    return window, (max(1, round(window[0] * scale)), max(1, round(window[1] * scale)))
