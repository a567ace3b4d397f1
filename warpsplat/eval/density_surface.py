"""A surface read from the map's density: the rendered depth ``depth / alpha`` at the mapped poses,
back-projected where the map is opaque and voxel-filtered into points (one a voxel, first seen kept).

Scored beside the raw Gaussian means (:func:`warpsplat.eval.evaluate.evaluate`): a mean is one sample
of a Gaussian, the rendered depth is what the map's density says about where the surface is.
"""

from __future__ import annotations

import torch

from ..camera import backproject
from ..constants import DENSITY_SURFACE_MIN_ALPHA, DENSITY_SURFACE_STRIDE
from ..mapping.gaussian_map import surface_class
from ..mapping.mapper import Mapper
from ..mapping.voxel_hash import VoxelHashSet


def density_surface(mapper: Mapper, frames, stride: int = DENSITY_SURFACE_STRIDE,
                    min_alpha: float = DENSITY_SURFACE_MIN_ALPHA) -> tuple[torch.Tensor, torch.Tensor]:
    """Points [N, 3] (world) and class ids [N] of the map's rendered surface at ``frames`` (poses with
    ``c2w``, ``K``, ``width``, ``height``), every ``stride``-th pixel where alpha > ``min_alpha`` and the
    depth lies within the mapping range, one point per voxel of the mapper's voxel size."""
    if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
        raise ValueError(f"stride must be an int >= 1, got {stride!r}")
    if not 0.0 <= min_alpha < 1.0:
        raise ValueError(f"min_alpha must lie in [0, 1), got {min_alpha!r}")
    voxels = VoxelHashSet(mapper.config.voxel_size, device=mapper.device)
    points, labels = [], []
    for f in frames:
        out = mapper.render(mapper.camera_for(f.c2w, f.K, f.width, f.height))
        depth = out.depth_normalized
        keep = (out.alpha > min_alpha) & (depth > 0) & (depth <= mapper.config.max_depth)
        sub = torch.zeros_like(keep)
        sub[::stride, ::stride] = True
        keep &= sub
        xyz = backproject(torch.where(keep, depth, torch.zeros_like(depth)), f.K.to(depth.device),
                          f.c2w.to(depth.device))[keep]
        lab = surface_class(out.semantics)[keep]
        new = voxels.insert(xyz)
        points.append(xyz[new])
        labels.append(lab[new])
    if not points:
        return torch.zeros(0, 3), torch.zeros(0, dtype=torch.long)
    return torch.cat(points).cpu(), torch.cat(labels).cpu()
