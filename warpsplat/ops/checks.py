"""Input checks at the torch/Warp boundary: each failure names the argument."""

from __future__ import annotations

import torch


def check_tensor(name: str, t, shape: tuple, device: torch.device | None = None) -> torch.Tensor:
    """Check a floating-point tensor's shape; ``None`` in ``shape`` matches any size.  # returns t"""
    if not isinstance(t, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(t).__name__}")
    if not t.dtype.is_floating_point:
        raise TypeError(f"{name} must be a floating-point tensor, got {t.dtype}")
    if t.dim() != len(shape) or any(s is not None and s != d for s, d in zip(shape, t.shape)):
        want = "[" + ", ".join("*" if s is None else str(s) for s in shape) + "]"
        raise ValueError(f"{name} must have shape {want}, got {list(t.shape)}")
    if device is not None and t.device != device:
        raise ValueError(f"{name} is on {t.device}, but the other inputs are on {device}")
    return t


def check_finite(named: dict) -> None:
    """Raise ``ValueError`` naming the first tensor with a NaN or infinity (one device sync in all)."""
    names = [n for n, t in named.items() if t is not None and t.numel() > 0]
    if not names:
        return
    flags = torch.stack([torch.isfinite(named[n]).all() for n in names]).tolist()
    for name, ok in zip(names, flags):
        if not ok:
            raise ValueError(f"{name} contains NaN or infinite values")


def check_positive_int(name: str, v) -> int:
    """``v`` if it is an int >= 1 (not a bool); ``ValueError`` naming ``name`` otherwise."""
    if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
        raise ValueError(f"{name} must be a positive int, got {v!r}")
    return v


def check_image_size(width, height) -> tuple[int, int]:
    return check_positive_int("width", width), check_positive_int("height", height)
