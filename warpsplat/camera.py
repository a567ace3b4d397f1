"""Camera conventions of warpsplat, written once.

- Pinhole intrinsics ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``; pixel ``(u, v)`` covers
  ``[u, u+1) x [v, v+1)`` and its centre is at ``(u + 0.5, v + 0.5)``.
- Extrinsics are **world-to-camera** 4x4 matrices (``viewmat``) with OpenCV axes: x right, y down,
  z forward. Data sets store camera-to-world poses (``c2w``); convert with :func:`viewmat_from_c2w`.
- Depth is metric z-depth (distance along the optical axis), not range along the ray.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from .constants import RIGID_TOLERANCE


def check_rigid(T: torch.Tensor, name: str = "pose", tol: float = RIGID_TOLERANCE) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``T`` is a finite 4x4 rigid transform.  # [4, 4]"""
    if not isinstance(T, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(T).__name__}")
    if T.shape != (4, 4):
        raise ValueError(f"{name} must have shape (4, 4), got {tuple(T.shape)}")
    if not T.dtype.is_floating_point:
        raise TypeError(f"{name} must be a floating-point tensor, got {T.dtype}")
    if not torch.isfinite(T).all():
        raise ValueError(f"{name} contains non-finite values")
    Td = T.detach().double()
    R = Td[:3, :3]
    eye = torch.eye(3, dtype=torch.float64, device=T.device)
    if (R @ R.T - eye).abs().max() > tol or abs(torch.linalg.det(R).item() - 1.0) > tol:
        raise ValueError(f"{name} is not a rigid transform: its rotation block is not orthonormal with det +1")
    bottom = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=torch.float64, device=T.device)
    if (Td[3] - bottom).abs().max() > tol:
        raise ValueError(f"{name} is not a rigid transform: its last row must be [0, 0, 0, 1]")


def invert_rigid(T: torch.Tensor) -> torch.Tensor:
    """Inverse of a rigid 4x4 transform (exact, no general matrix inverse).  # [4, 4] -> [4, 4]"""
    R, t = T[..., :3, :3], T[..., :3, 3:]
    out = torch.zeros_like(T)
    Rt = R.transpose(-1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3:] = -Rt @ t
    out[..., 3, 3] = 1.0
    return out


def viewmat_from_c2w(c2w: torch.Tensor) -> torch.Tensor:
    """World-to-camera matrix from a camera-to-world pose.  # [4, 4] -> [4, 4]"""
    return invert_rigid(c2w)


def c2w_from_viewmat(viewmat: torch.Tensor) -> torch.Tensor:
    """Camera-to-world pose from a world-to-camera matrix.  # [4, 4] -> [4, 4]"""
    return invert_rigid(viewmat)


def intrinsics(fx: float, fy: float, cx: float, cy: float, dtype=torch.float32) -> torch.Tensor:
    """Pinhole matrix K.  # [3, 3]"""
    return torch.tensor([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], dtype=dtype)


# World axes of a source whose world frame is an OpenCV camera frame (x right, y down, z forward; KITTI's
# poses) turned into ours (z up): x stays x (east), z forward becomes y (north), y down becomes -z.
Z_UP_FROM_OPENCV = ((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, -1.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))


def intrinsics_from_opencv(K) -> torch.Tensor:
    """Our K from one in the OpenCV / ROS / KITTI / TUM convention, whose pixel centres lie at integer
    coordinates (ours at ``+0.5``): the principal point moves by half a pixel.  # [3, 3] -> [3, 3] float64"""
    out = torch.as_tensor(K, dtype=torch.float64).clone()
    out[0, 2] += 0.5
    out[1, 2] += 0.5
    return out


def intrinsics_to_opencv(K) -> torch.Tensor:
    """The inverse of :func:`intrinsics_from_opencv`.  # [3, 3] -> [3, 3] float64"""
    out = torch.as_tensor(K, dtype=torch.float64).clone()
    out[0, 2] -= 0.5
    out[1, 2] -= 0.5
    return out


def intrinsics_from_fov(width: int, height: int, hfov_deg: float, dtype=torch.float32) -> torch.Tensor:
    """K for square pixels, a horizontal field of view and the principal point at the image centre."""
    fx = 0.5 * width / math.tan(math.radians(hfov_deg) / 2.0)
    return intrinsics(fx, fx, width / 2.0, height / 2.0, dtype=dtype)


def look_at(eye, target, up=(0.0, 0.0, 1.0), dtype=torch.float32) -> torch.Tensor:
    """Camera-to-world pose (OpenCV axes) of a camera at ``eye`` looking at ``target``.  # [4, 4]"""
    eye = torch.as_tensor(eye, dtype=torch.float64)
    target = torch.as_tensor(target, dtype=torch.float64)
    up = torch.as_tensor(up, dtype=torch.float64)
    z = target - eye
    z = z / z.norm()
    x = torch.linalg.cross(z, up)
    if x.norm() < 1e-9:
        raise ValueError("look_at: the viewing direction is parallel to 'up'")
    x = x / x.norm()
    y = torch.linalg.cross(z, x)  # image y points down
    c2w = torch.eye(4, dtype=torch.float64)
    c2w[:3, 0], c2w[:3, 1], c2w[:3, 2], c2w[:3, 3] = x, y, z, eye
    return c2w.to(dtype)


def pixel_rays(K: torch.Tensor, width: int, height: int) -> torch.Tensor:
    """Camera-frame directions with z = 1 through every pixel centre.  # [H, W, 3]"""
    K = K.to(torch.float64)
    v, u = torch.meshgrid(
        torch.arange(height, dtype=torch.float64, device=K.device) + 0.5,
        torch.arange(width, dtype=torch.float64, device=K.device) + 0.5,
        indexing="ij",
    )
    x = (u - K[0, 2]) / K[0, 0]
    y = (v - K[1, 2]) / K[1, 1]
    return torch.stack([x, y, torch.ones_like(x)], dim=-1)


def backproject(depth: torch.Tensor, K: torch.Tensor, c2w: torch.Tensor) -> torch.Tensor:
    """World points of every pixel from metric z-depth.  # depth [H, W] -> [H, W, 3]"""
    H, W = depth.shape
    rays = pixel_rays(K.to(depth.device), W, H)
    pts_cam = rays * depth.to(torch.float64)[..., None]
    c2w = c2w.to(device=depth.device, dtype=torch.float64)
    pts = pts_cam @ c2w[:3, :3].T + c2w[:3, 3]
    return pts.to(depth.dtype)


def project(points: torch.Tensor, viewmat: torch.Tensor, K: torch.Tensor):
    """Pixel coordinates and z-depth of world points.  # [N, 3] -> uv [N, 2], z [N]"""
    pc = points @ viewmat[:3, :3].T + viewmat[:3, 3]
    z = pc[:, 2]
    u = K[0, 0] * pc[:, 0] / z + K[0, 2]
    v = K[1, 1] * pc[:, 1] / z + K[1, 2]
    return torch.stack([u, v], dim=-1), z


@dataclass
class Camera:
    """A posed pinhole camera: what the renderer needs to draw one view."""

    viewmat: torch.Tensor  # [4, 4] world-to-camera
    K: torch.Tensor  # [3, 3]
    width: int
    height: int

    @classmethod
    def from_c2w(cls, c2w: torch.Tensor, K: torch.Tensor, width: int, height: int) -> "Camera":
        check_rigid(c2w, "c2w")
        return cls(viewmat_from_c2w(c2w), K, int(width), int(height))

    @property
    def c2w(self) -> torch.Tensor:
        return c2w_from_viewmat(self.viewmat)

    def to(self, device) -> "Camera":
        return Camera(self.viewmat.to(device), self.K.to(device), self.width, self.height)
