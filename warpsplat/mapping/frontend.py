"""The mapping front-end: one frame -> the points that fall in voxels never seen before.

Dense pixels (not sky, finite depth in ``(0, max_depth]``) are back-projected with the pose; the voxel
hash set keeps the first point of every voxel it has not seen, so each new voxel yields one point with
its colour and semantic logits. Both the 3DGS mapper and the point-cloud baseline use this.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch

from ..camera import backproject
from ..frame import Frame
from .losses import dense_and_empty_masks
from .voxel_hash import VoxelHashSet


@dataclass
class NewPoints:
    """Points of one frame that claimed a new voxel."""

    points: torch.Tensor  # [M, 3] world (m)
    colors: torch.Tensor  # [M, 3] linear RGB in [0, 1]
    semantic_logits: torch.Tensor  # [M, K]
    num_dense: int  # dense pixels of the frame (before the voxel filter)

    def __len__(self) -> int:
        return int(self.points.shape[0])


def semantic_logits_of(labels: Optional[torch.Tensor], num_classes: int, init_logit: float) -> Optional[torch.Tensor]:
    """Per-pixel logits from class ids ``[H, W]`` (L at the class, 0 elsewhere) or probabilities
    ``[H, W, K]`` (their log, clamped).  # -> [H, W, K] or None"""
    if labels is None:
        return None
    if labels.dtype.is_floating_point:
        if labels.dim() != 3 or labels.shape[-1] != num_classes:
            raise ValueError(f"labels as probabilities must be [H, W, {num_classes}], got {tuple(labels.shape)}")
        return torch.log(labels.float().clamp_min(1e-4))
    if labels.dim() != 2:
        raise ValueError(f"labels as class ids must be [H, W], got {tuple(labels.shape)}")
    if labels.numel() and int(labels.max()) >= num_classes:
        raise ValueError(f"labels hold class {int(labels.max())}, but there are {num_classes} classes")
    return torch.nn.functional.one_hot(labels.long(), num_classes).float() * init_logit


def frame_points(frame: Frame, depth: torch.Tensor, labels: Optional[torch.Tensor], voxels: VoxelHashSet,
                 max_depth: float, num_classes: int, init_logit: float, stride: int = 1) -> NewPoints:
    """The new-voxel points of a frame. ``depth [H, W]`` (non-finite = none), ``labels`` ids ``[H, W]``
    or probabilities ``[H, W, K]`` or None. Inserts the frame's voxels into ``voxels``."""
    H, W = frame.height, frame.width
    if tuple(depth.shape) != (H, W):
        raise ValueError(f"depth must have shape {(H, W)} (the frame's image), got {tuple(depth.shape)}")
    if labels is not None and tuple(labels.shape[:2]) != (H, W):
        raise ValueError(f"labels must cover the frame's image {(H, W)}, got {tuple(labels.shape)}")
    dev = voxels.device
    depth = depth.to(dev, torch.float32)
    labels = None if labels is None else labels.to(dev)
    dense, _ = dense_and_empty_masks(depth, labels, max_depth)
    if stride > 1:
        sub = torch.zeros_like(dense)
        sub[::stride, ::stride] = True
        dense &= sub
    logits = semantic_logits_of(labels, num_classes, init_logit)
    if logits is None:
        logits = torch.zeros(H, W, num_classes, device=dev)
    safe_depth = torch.where(dense, depth, torch.zeros_like(depth))
    points = backproject(safe_depth, frame.K.to(dev), frame.c2w.to(dev))[dense]  # [P, 3]
    is_new = voxels.insert(points)
    colors = frame.rgb.to(dev)[dense][is_new].float() / 255.0
    return NewPoints(points[is_new], colors, logits[dense][is_new], int(dense.sum()))
