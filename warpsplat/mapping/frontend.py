"""The mapping front-end: one frame -> the points that fall in voxels never seen before (and, for the
3DGS mapper's ``reseed_empty``, in voxels seen before that no Gaussian holds any more).

Two steps, so that a mapper can do the first without holding its lock:

1. :func:`frame_samples` (no shared state): dense pixels (not sky, finite depth in ``(0, max_depth]``)
   are back-projected with the pose, with their colour and semantic logits.
2. :func:`new_voxel_points` (mutates the voxel set): the voxel hash set keeps the first point of every
   voxel it has not seen, so each new voxel yields one point; given the voxels the map's means occupy,
   each emptied voxel yields one too.

Both the 3DGS mapper and the point-cloud baseline use this, after :func:`prepare_inputs`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch

from ..camera import backproject
from ..frame import Frame
from .losses import dense_and_empty_masks
from .normals import depth_normals
from .voxel_hash import VoxelHashSet


@dataclass
class FrameInputs:
    """A validated frame with the depth and labels the mapper will use."""

    frame: Frame
    depth: torch.Tensor  # [H, W] float32, 0 where there is no value
    labels: Optional[torch.Tensor]  # [H, W] uint8 class ids, or [H, W, K] float probabilities, or None


@dataclass
class PointSamples:
    """Back-projected dense pixels of one frame (or the new-voxel subset of them)."""

    points: torch.Tensor  # [M, 3] world (m)
    colors: torch.Tensor  # [M, 3] linear RGB in [0, 1]
    semantic_logits: torch.Tensor  # [M, K]
    num_dense: int  # dense pixels of the frame (before the voxel filter)
    normals: Optional[torch.Tensor] = None  # [M, 3] world unit normals facing the camera, 0 = unknown

    def __len__(self) -> int:
        return int(self.points.shape[0])


def prepare_inputs(frame: Frame, depth: Optional[torch.Tensor], labels: Optional[torch.Tensor],
                   num_classes: int) -> FrameInputs:
    """Validate a frame and its depth/labels (defaults: the frame's own) before anything changes.

    Non-finite depths become 0 (no value); integer class ids become uint8. Raises ``TypeError`` or
    ``ValueError`` naming the field."""
    if not isinstance(frame, Frame):
        raise TypeError(f"frame must be a warpsplat Frame, got {type(frame).__name__}")
    frame.validate()
    depth = frame.depth if depth is None else depth
    labels = frame.labels if labels is None else labels
    H, W = frame.height, frame.width
    if depth is None:
        raise ValueError(f"frame {frame.index}: depth is required (give depth= or set frame.depth)")
    if not isinstance(depth, torch.Tensor) or not depth.dtype.is_floating_point:
        raise TypeError(f"frame {frame.index}: depth must be a floating-point tensor")
    if tuple(depth.shape) != (H, W):
        raise ValueError(f"frame {frame.index}: depth must have shape {(H, W)} (the frame's image), "
                         f"got {tuple(depth.shape)}")
    depth = torch.where(torch.isfinite(depth), depth, torch.zeros_like(depth)).float()
    if labels is not None:
        if not isinstance(labels, torch.Tensor):
            raise TypeError(f"frame {frame.index}: labels must be a tensor, got {type(labels).__name__}")
        if tuple(labels.shape[:2]) != (H, W):
            raise ValueError(f"frame {frame.index}: labels must cover the frame's image {(H, W)}, "
                             f"got {tuple(labels.shape)}")
        if labels.dtype.is_floating_point:
            if labels.dim() != 3 or labels.shape[-1] != num_classes:
                raise ValueError(f"frame {frame.index}: labels as probabilities must be [H, W, {num_classes}], "
                                 f"got {tuple(labels.shape)}")
        else:
            if labels.dim() != 2:
                raise ValueError(f"frame {frame.index}: labels as class ids must be [H, W], got {tuple(labels.shape)}")
            if labels.numel() and (int(labels.min()) < 0 or int(labels.max()) >= num_classes):
                raise ValueError(f"frame {frame.index}: labels must be class ids in [0, {num_classes})")
            labels = labels.to(torch.uint8)
    return FrameInputs(frame, depth, labels)


def semantic_logits_of(labels: Optional[torch.Tensor], num_classes: int, init_logit: float) -> Optional[torch.Tensor]:
    """Logits from class ids ``[...]`` (L at the class, 0 elsewhere) or probabilities ``[..., K]``
    (their log, clamped).  # -> [..., K] or None"""
    if labels is None:
        return None
    if labels.dtype.is_floating_point:
        return torch.log(labels.float().clamp_min(1e-4))
    return torch.nn.functional.one_hot(labels.long(), num_classes).float() * init_logit


def frame_samples(inputs: FrameInputs, device, max_depth: float, num_classes: int, init_logit: float,
                  stride: int = 1, normal_offset: int = 0) -> PointSamples:
    """Back-project the dense pixels of a prepared frame on ``device`` (touches no shared state);
    ``normal_offset`` >= 1 also estimates their normals (:func:`depth_normals` with that offset)."""
    frame = inputs.frame
    dev = torch.device(device)
    depth = inputs.depth.to(dev)
    labels = None if inputs.labels is None else inputs.labels.to(dev)
    dense, _ = dense_and_empty_masks(depth, labels, max_depth)
    all_dense = dense
    if stride > 1:
        sub = torch.zeros_like(dense)
        sub[::stride, ::stride] = True
        dense = dense & sub
    safe_depth = torch.where(all_dense, depth, torch.zeros_like(depth))
    c2w = frame.c2w.to(dev)
    image_points = backproject(safe_depth, frame.K.to(dev), c2w)  # [H, W, 3]
    points = image_points[dense]  # [P, 3]
    normals = None
    if normal_offset:
        normals = depth_normals(image_points, safe_depth, all_dense, c2w[:3, 3].to(image_points),
                                normal_offset)[0][dense]
    colors = frame.rgb.to(dev)[dense].float() / 255.0
    logits = semantic_logits_of(None if labels is None else labels[dense], num_classes, init_logit)
    if logits is None:
        logits = torch.zeros(points.shape[0], num_classes, device=dev)
    return PointSamples(points, colors, logits, int(points.shape[0]), normals)


def new_voxel_points(samples: PointSamples, voxels: VoxelHashSet,
                     occupied: Optional[VoxelHashSet] = None) -> PointSamples:
    """The samples that claimed a voxel never seen before (one per voxel); inserts them into ``voxels``.
    With ``occupied`` (the voxels the map's means lie in now), also one sample per voxel seen before
    that no Gaussian holds any more (fusion moved its Gaussian out, or pruning removed it)."""
    seen = voxels.contains(samples.points) if occupied is not None else None  # before this frame
    is_new = voxels.insert(samples.points)
    if occupied is not None:
        empty = seen & ~occupied.contains(samples.points)
        if bool(empty.any()):
            claims = VoxelHashSet(voxels.voxel_size, device=voxels.device)  # one sample per emptied voxel
            refill = torch.zeros_like(is_new)
            refill[empty] = claims.insert(samples.points[empty])
            is_new = is_new | refill
    normals = None if samples.normals is None else samples.normals[is_new]
    return PointSamples(samples.points[is_new], samples.colors[is_new], samples.semantic_logits[is_new],
                        samples.num_dense, normals)
