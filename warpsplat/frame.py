"""One frame of a traverse: what a reader or the simulator hands to the mapper."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch

from .camera import check_rigid


@dataclass
class Frame:
    """A posed (stereo) frame with optional ground truth. Tensors live on the CPU unless moved.

    ``depth`` and ``labels`` are what the mapper consumes (ground truth or estimates); a depth of 0,
    inf or NaN means "no value".
    """

    index: int
    rgb: torch.Tensor  # [H, W, 3] uint8, left camera
    c2w: torch.Tensor  # [4, 4] camera-to-world (OpenCV axes), float32 or float64
    K: torch.Tensor  # [3, 3] pinhole intrinsics
    timestamp: float = 0.0  # s
    right: Optional[torch.Tensor] = None  # [H, W, 3] uint8, rectified right camera
    baseline: Optional[float] = None  # m, right camera sits at +baseline along the left camera's x
    depth: Optional[torch.Tensor] = None  # [H, W] float32 metric z-depth (m)
    labels: Optional[torch.Tensor] = None  # [H, W] uint8 class ids (warpsplat.constants.CLASS_NAMES)
    probs: Optional[torch.Tensor] = None  # [H, W, K] class probabilities: float, or uint8 quantised (p = q / 255)

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])

    def validate(self) -> "Frame":
        """Check shapes, dtypes and the pose; raise ``ValueError``/``TypeError`` naming the field."""
        if not isinstance(self.rgb, torch.Tensor) or self.rgb.dim() != 3 or self.rgb.shape[2] != 3:
            raise ValueError(f"frame {self.index}: rgb must be a [H, W, 3] tensor, got {_shape(self.rgb)}")
        if self.rgb.dtype != torch.uint8:
            raise TypeError(f"frame {self.index}: rgb must be uint8, got {self.rgb.dtype}")
        H, W = self.height, self.width
        if H == 0 or W == 0:
            raise ValueError(f"frame {self.index}: rgb is empty ({H}x{W})")
        check_rigid(self.c2w, f"frame {self.index}: c2w")
        if not isinstance(self.K, torch.Tensor) or self.K.shape != (3, 3) or not torch.isfinite(self.K).all():
            raise ValueError(f"frame {self.index}: K must be a finite [3, 3] tensor, got {_shape(self.K)}")
        if self.right is not None and tuple(self.right.shape) != (H, W, 3):
            raise ValueError(f"frame {self.index}: right must have shape {(H, W, 3)}, got {_shape(self.right)}")
        if self.depth is not None:
            if tuple(self.depth.shape) != (H, W):
                raise ValueError(f"frame {self.index}: depth must have shape {(H, W)}, got {_shape(self.depth)}")
            if not self.depth.dtype.is_floating_point:
                raise TypeError(f"frame {self.index}: depth must be floating point, got {self.depth.dtype}")
        if self.labels is not None:
            if tuple(self.labels.shape) != (H, W):
                raise ValueError(f"frame {self.index}: labels must have shape {(H, W)}, got {_shape(self.labels)}")
            if self.labels.dtype != torch.uint8:
                raise TypeError(f"frame {self.index}: labels must be uint8, got {self.labels.dtype}")
        if self.probs is not None:
            if self.probs.dim() != 3 or tuple(self.probs.shape[:2]) != (H, W):
                raise ValueError(f"frame {self.index}: probs must have shape {(H, W)} + (K,), got {_shape(self.probs)}")
            if self.probs.dtype != torch.uint8 and not self.probs.dtype.is_floating_point:
                raise TypeError(f"frame {self.index}: probs must be uint8 (quantised) or floating point, got {self.probs.dtype}")
        return self


def _shape(x) -> str:
    return str(tuple(x.shape)) if hasattr(x, "shape") else type(x).__name__
