"""Surface normals of a depth image and the flat Gaussians seeded along them.

:func:`depth_normals` takes the back-projected points of a depth image and, per pixel, the cross
product of its horizontal and vertical neighbour differences. Of the two one-sided differences along
each image axis (to the pixel ``offset`` before and after) it uses the one whose depth changes less,
so a pixel beside a depth edge takes its tangent from its own surface. :func:`flat_rotations` turns
normals into quaternions whose local z axis (the Gaussian's thin axis) is the normal.
"""

from __future__ import annotations

import torch


def _tangent(points: torch.Tensor, depth: torch.Tensor, valid: torch.Tensor, offset: int, dim: int):
    """One-sided neighbour difference along image axis ``dim`` (0: rows, 1: columns) with the smaller
    depth change, and whether it exists.  # points [H, W, 3], depth, valid [H, W] -> [H, W, 3], [H, W]"""
    size = points.shape[dim]
    o = offset
    fwd = torch.zeros_like(points)
    bwd = torch.zeros_like(points)
    fwd_ok = torch.zeros_like(valid)
    bwd_ok = torch.zeros_like(valid)
    jump_f = torch.full_like(depth, float("inf"))
    jump_b = torch.full_like(depth, float("inf"))
    if size > o:
        a, b = slice(0, size - o), slice(o, size)
        idx = (slice(None),) * dim
        fwd[idx + (a,)] = points[idx + (b,)] - points[idx + (a,)]
        fwd_ok[idx + (a,)] = valid[idx + (b,)] & valid[idx + (a,)]
        jump_f[idx + (a,)] = (depth[idx + (b,)] - depth[idx + (a,)]).abs()
        bwd[idx + (b,)] = points[idx + (b,)] - points[idx + (a,)]
        bwd_ok[idx + (b,)] = fwd_ok[idx + (a,)]
        jump_b[idx + (b,)] = jump_f[idx + (a,)]
    jump_f = torch.where(fwd_ok, jump_f, torch.full_like(jump_f, float("inf")))
    jump_b = torch.where(bwd_ok, jump_b, torch.full_like(jump_b, float("inf")))
    use_fwd = jump_f <= jump_b
    return torch.where(use_fwd[..., None], fwd, bwd), fwd_ok | bwd_ok


def depth_normals(points: torch.Tensor, depth: torch.Tensor, valid: torch.Tensor, camera_center: torch.Tensor,
                  offset: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    """Unit normals of a back-projected depth image, facing the camera, and where they exist.

    ``points [H, W, 3]`` (world or camera frame), ``depth [H, W]``, ``valid [H, W]`` bool, ``camera_center
    [3]`` in the points' frame, ``offset`` >= 1 px -> ``normals [H, W, 3]``, ``ok [H, W]`` bool."""
    if isinstance(offset, bool) or not isinstance(offset, int) or offset < 1:
        raise ValueError(f"offset must be an int >= 1, got {offset!r}")
    if points.dim() != 3 or points.shape[-1] != 3 or tuple(depth.shape) != tuple(points.shape[:2]):
        raise ValueError(f"points must be [H, W, 3] and depth [H, W], got {tuple(points.shape)}, {tuple(depth.shape)}")
    tu, ok_u = _tangent(points, depth, valid, offset, 1)
    tv, ok_v = _tangent(points, depth, valid, offset, 0)
    n = torch.linalg.cross(tu, tv, dim=-1)
    norm = n.norm(dim=-1, keepdim=True)
    ok = valid & ok_u & ok_v & (norm[..., 0] > 0)
    n = n / norm.clamp_min(torch.finfo(n.dtype).tiny)
    facing = ((camera_center.to(points) - points) * n).sum(-1, keepdim=True)
    n = torch.where(facing < 0, -n, n)
    return torch.where(ok[..., None], n, torch.zeros_like(n)), ok


def flat_rotations(normals: torch.Tensor) -> torch.Tensor:
    """Quaternions (w, x, y, z) that turn the local z axis onto each unit normal (shortest arc).

    ``normals [N, 3]`` -> ``[N, 4]``; a normal along -z gets the half turn about x."""
    nx, ny, nz = normals.unbind(-1)
    q = torch.stack([1.0 + nz, -ny, nx, torch.zeros_like(nz)], -1)
    flip = (1.0 + nz) < 1e-6
    q = torch.where(flip[:, None], torch.tensor([0.0, 1.0, 0.0, 0.0], dtype=q.dtype, device=q.device), q)
    return q / q.norm(dim=-1, keepdim=True)
