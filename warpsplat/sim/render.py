"""Render posed pinhole views of a scene mesh with the Warp ray caster (``warpsplat.kernels.raycast``).

``SceneMesh`` uploads a :class:`~warpsplat.sim.geometry.MeshPart` to a device and builds its BVH;
``Renderer`` renders batches of views into RGB (uint8), z-depth (float32 m, inf for sky) and class
labels (uint8), on the CPU or a CUDA device alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import warp as wp

from .._warp import init
from ..constants import LUNAR_LAMBERT_LIMB
from ..kernels import raycast
from .config import RenderConfig
from .geometry import MeshPart


def default_device() -> str:
    """``cuda:0`` when Warp sees a CUDA device, else ``cpu``."""
    init()
    return "cuda:0" if wp.is_cuda_available() else "cpu"


def sun_direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """Unit vector towards the sun; azimuth from north (+y) towards east (+x).  # [3]"""
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.array([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])


class SceneMesh:
    """A mesh with per-triangle class and material on one Warp device, with its BVH (grouped by
    ``face_group`` so natural-surface-only queries can skip the objects)."""

    def __init__(self, part: MeshPart, device: Optional[str] = None):
        init()
        part.check()
        if part.num_faces == 0:
            raise ValueError("part must hold at least one triangle")
        self.device = wp.get_device(device or default_device())
        self.part = part
        self.num_faces = part.num_faces
        kw = {"device": self.device}
        self.points = wp.array(np.ascontiguousarray(part.vertices, dtype=np.float32), dtype=wp.vec3, **kw)
        self.indices = wp.array(np.ascontiguousarray(part.faces, dtype=np.int32).ravel(), dtype=wp.int32, **kw)
        self.groups = wp.array(np.ascontiguousarray(part.face_group, dtype=np.int32), dtype=wp.int32, **kw)
        self.mesh = wp.Mesh(points=self.points, indices=self.indices, groups=self.groups)
        self.arrays = raycast.SceneArrays()
        self.arrays.mesh = self.mesh.id
        self.arrays.indices = self.indices
        self.arrays.normals = wp.array(np.ascontiguousarray(part.normals, dtype=np.float32), dtype=wp.vec3, **kw)
        self.arrays.face_class = wp.array(np.ascontiguousarray(part.face_class, dtype=np.int32), dtype=wp.int32,
                                          **kw)
        self.arrays.face_albedo = wp.array(np.ascontiguousarray(part.face_albedo, dtype=np.float32),
                                           dtype=wp.vec3, **kw)
        self.arrays.face_limb = wp.array(np.ascontiguousarray(part.face_limb, dtype=np.float32), dtype=wp.float32,
                                         **kw)

    @property
    def z_range(self) -> tuple[float, float]:
        return float(self.part.vertices[:, 2].min()), float(self.part.vertices[:, 2].max())


@dataclass
class RenderOutput:
    rgb: np.ndarray  # [N, H, W, 3] uint8
    depth: np.ndarray  # [N, H, W] float32 z-depth (m), inf where the ray hit nothing
    labels: np.ndarray  # [N, H, W] uint8 class ids
    radiance: Optional[np.ndarray] = None  # [N, H, W, 3] float32 linear radiance, when asked for


def split_poses(c2w: np.ndarray, device) -> tuple[wp.array, wp.array]:
    """Warp arrays of camera-to-world rotations and centres.  # [N, 4, 4] -> [N] mat33, [N] vec3"""
    c2w = np.asarray(c2w, dtype=np.float32)
    if c2w.ndim != 3 or c2w.shape[1:] != (4, 4):
        raise ValueError(f"c2w must have shape [N, 4, 4], got {c2w.shape}")
    R = wp.array(np.ascontiguousarray(c2w[:, :3, :3]), dtype=wp.mat33, device=device)
    o = wp.array(np.ascontiguousarray(c2w[:, :3, 3]), dtype=wp.vec3, device=device)
    return R, o


def to_host(a: wp.array) -> np.ndarray:
    """A numpy copy of a Warp array (on the CPU ``.numpy()`` is a view of a buffer that gets reused)."""
    return a.numpy().copy() if a.device.is_cpu else a.numpy()


class Renderer:
    """Renders views of one scene with one set of intrinsics and one lighting."""

    def __init__(self, scene: SceneMesh, K: np.ndarray, width: int, height: int, config: RenderConfig,
                 sun: Optional[np.ndarray] = None):
        K = np.asarray(K, dtype=np.float64)
        if K.shape != (3, 3) or not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ValueError(f"K must be a finite [3, 3] pinhole matrix with positive focal lengths, got {K}")
        if int(width) <= 0 or int(height) <= 0:
            raise ValueError(f"width and height must be positive, got {width}x{height}")
        self.scene, self.config = scene, config
        self.K, self.width, self.height = K, int(width), int(height)
        sun = sun_direction(config.sun_azimuth_deg, config.sun_elevation_deg) if sun is None else np.asarray(sun)
        self.sun = sun / np.linalg.norm(sun)
        light = raycast.Lighting()
        light.sun = wp.vec3(*self.sun.astype(np.float32))
        light.sun_intensity = float(config.sun_intensity if self.sun[2] > 0 else 0.0)
        light.ambient = float(config.ambient)
        light.lamp = float(config.rover_light)
        light.limb = wp.vec3(*LUNAR_LAMBERT_LIMB)
        light.max_t = float(config.max_distance)
        self.light = light
        self._buffers: dict[int, tuple] = {}

    def _buffers_for(self, n: int):
        if n not in self._buffers:
            shape, dev = (n, self.height, self.width), self.scene.device
            self._buffers[n] = (wp.empty(shape, dtype=wp.vec3, device=dev),
                                wp.empty(shape, dtype=wp.float32, device=dev),
                                wp.empty(shape, dtype=wp.uint8, device=dev),
                                wp.empty(shape + (3,), dtype=wp.uint8, device=dev))
        return self._buffers[n]

    def launch(self, c2w: np.ndarray, seeds) -> tuple:
        """Launch both kernels; returns the device buffers (radiance, depth, labels, rgb)."""
        dev = self.scene.device
        R, o = split_poses(c2w, dev)
        n = R.shape[0]
        seeds = np.asarray(seeds, dtype=np.int64).reshape(-1)
        if seeds.shape[0] != n:
            raise ValueError(f"seeds must hold one seed per view ({n}), got {seeds.shape[0]}")
        radiance, depth, labels, rgb = self._buffers_for(n)
        fx, fy, cx, cy = (float(v) for v in (self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2]))
        cfg = self.config
        dims = (n, self.height, self.width)
        wp.launch(raycast.render_views, dim=dims, device=dev,
                  inputs=[self.scene.arrays, self.light, R, o, fx, fy, cx, cy, cfg.supersampling],
                  outputs=[radiance, depth, labels])
        seeds_wp = wp.array((seeds % (2**31 - 1)).astype(np.int32), dtype=wp.int32, device=dev)
        wp.launch(raycast.develop, dim=dims, device=dev,
                  inputs=[radiance, seeds_wp, fx, fy, cx, cy, float(cfg.exposure), 1.0 / float(cfg.gamma),
                          float(cfg.vignetting), float(cfg.read_noise), float(cfg.shot_noise)],
                  outputs=[rgb])
        return radiance, depth, labels, rgb

    def render(self, c2w: np.ndarray, seeds, radiance: bool = False) -> RenderOutput:
        """Render views ``c2w [N, 4, 4]`` (camera-to-world, OpenCV axes), one noise seed each."""
        rad, depth, labels, rgb = self.launch(c2w, seeds)
        return RenderOutput(to_host(rgb), to_host(depth), to_host(labels), to_host(rad) if radiance else None)
