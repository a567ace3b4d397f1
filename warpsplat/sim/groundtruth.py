"""Scene-level ground truth of a traverse: the seen surface on a grid, and elevation models.

- Surface samples: every triangle near the cameras is covered by a barycentric lattice whose steps
  are at most ``point_spacing``, thinned to one sample per ``point_spacing`` voxel and class; a
  sample is kept when some camera sees it (its triangle faces the camera, it is in the
  image within ``max_depth`` of z-depth, and nothing lies in between:
  ``warpsplat.kernels.sim_groundtruth.seen_by_cameras``); the seen samples are thinned to one per
  voxel.
- Elevation models: vertical rays down onto the natural surface (terrain and rocks; BVH group 0).
  The prior is the block mean of that surface over ``prior_spacing`` cells plus Gaussian noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp
from scipy.spatial import cKDTree

from ..constants import NEAR_PLANE
from ..kernels import sim_groundtruth
from .geometry import NATURAL, MeshPart, face_normals
from .render import SceneMesh, split_poses, to_host

SORT_CELL = 2.0  # m, cells that order the candidate triangles
PRIOR_SUBSAMPLES = 4  # per side of a prior cell, heights averaged into its value
VOXEL_KEY_BITS = 20  # per axis of the voxel key used to thin the samples
CLASS_KEY_BITS = 3  # low bits of that key: the class


def lattice_chunks(vertices: np.ndarray, faces: np.ndarray, spacing: float, chunk_points: int):
    """Barycentric lattice samples on triangles, every edge cut into steps <= ``spacing``.

    Yields ``(points [P, 3] float32, face_ids [P] int64)`` chunks of about ``chunk_points`` samples
    (at least one triangle each), in the order of ``faces``; ``face_ids`` index ``faces``.
    """
    v = vertices.astype(np.float64)
    a, b, c = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
    longest = np.maximum.reduce([np.linalg.norm(b - a, axis=1), np.linalg.norm(c - b, axis=1),
                                 np.linalg.norm(a - c, axis=1)])
    steps = np.maximum(np.ceil(longest / spacing - 1e-6).astype(np.int64), 1)
    for n in np.unique(steps):
        ids = np.nonzero(steps == n)[0]
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = (i + j) <= n
        wu, wv = i[keep] / n, j[keep] / n  # [m] weights of b - a and c - a
        per_face = wu.shape[0]
        step = max(1, chunk_points // per_face)
        for start in range(0, ids.shape[0], step):
            f = ids[start:start + step]
            p = a[f, None] + wu[None, :, None] * (b[f] - a[f])[:, None] + wv[None, :, None] * (c[f] - a[f])[:, None]
            yield p.reshape(-1, 3).astype(np.float32), np.repeat(f, per_face)


def near_faces(part: MeshPart, centres: np.ndarray, reach: float) -> np.ndarray:
    """Triangles whose centroid lies within ``reach`` (plus the triangle's size) of a camera, in
    spatial order (sorted by ``SORT_CELL`` cells) so that chunks of them are compact."""
    v = part.vertices.astype(np.float64)[part.faces]  # [F, 3, 3]
    centroid = v.mean(axis=1)
    size = np.linalg.norm(v - centroid[:, None], axis=-1).max(axis=1)
    dist, _ = cKDTree(centres).query(centroid)
    near = np.nonzero(dist <= reach + size)[0]
    cell = np.floor(centroid[near, :2] / SORT_CELL).astype(np.int64)
    return near[np.lexsort((cell[:, 1], cell[:, 0]))]


def thin_to_grid(points: np.ndarray, spacing: float, classes=None) -> np.ndarray:
    """Indices keeping one point per ``spacing`` voxel (per voxel and class if ``classes [P]`` is
    given): the first, ordered by voxel.  # [P, 3] -> [Q]"""
    if points.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    q = np.floor(points.astype(np.float64) / spacing).astype(np.int64)
    q -= q.min(axis=0)
    if q.max() >= 2 ** VOXEL_KEY_BITS:
        raise ValueError(f"point_spacing {spacing} is too fine for a scene this large")
    key = (q[:, 0] << (2 * VOXEL_KEY_BITS + CLASS_KEY_BITS)) | (q[:, 1] << (VOXEL_KEY_BITS + CLASS_KEY_BITS))
    key |= q[:, 2] << CLASS_KEY_BITS
    if classes is not None:
        key |= np.asarray(classes, dtype=np.int64)
    _, first = np.unique(key, return_index=True)
    return first


def seen_surface(scene: SceneMesh, c2w: np.ndarray, K: np.ndarray, width: int, height: int, spacing: float,
                 max_depth: float, chunk_points: int, progress=None) -> tuple[np.ndarray, np.ndarray]:
    """Surface samples on a ``spacing`` grid seen by the cameras ``c2w [C, 4, 4]`` within ``max_depth``.

    Returns ``points [P, 3] float32`` and ``classes [P] uint8``.
    """
    part = scene.part
    corners = np.array([[0.0, 0.0], [width, height], [0.0, height], [width, 0.0]])
    tan = (corners - K[:2, 2]) / np.diag(K)[:2]
    reach = max_depth * float(np.sqrt(1.0 + (tan ** 2).sum(1)).max())
    faces = near_faces(part, c2w[:, :3, 3], reach)
    R, o = split_poses(c2w, scene.device)
    fx, fy, cx, cy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])
    normals = face_normals(part.vertices, part.faces[faces])
    kept_points, kept_faces = [], []
    for pts, fid in lattice_chunks(part.vertices, part.faces[faces], spacing, chunk_points):
        if progress is not None:
            progress.update(pts.shape[0])
        first_in_voxel = thin_to_grid(pts, spacing, part.face_class[faces[fid]])
        pts, fid = pts[first_in_voxel], fid[first_in_voxel]
        dev = scene.device
        first = wp.empty(pts.shape[0], dtype=wp.int32, device=dev)
        wp.launch(sim_groundtruth.seen_by_cameras, dim=pts.shape[0], device=dev,
                  inputs=[scene.mesh.id, wp.array(pts, dtype=wp.vec3, device=dev),
                          wp.array(normals[fid], dtype=wp.vec3, device=dev), R, o, fx, fy, cx, cy,
                          int(width), int(height), float(NEAR_PLANE), float(max_depth)], outputs=[first])
        seen = first.numpy() >= 0
        kept_points.append(pts[seen])
        kept_faces.append(faces[fid[seen]])
    if not kept_points:
        return np.zeros((0, 3), np.float32), np.zeros(0, np.uint8)
    points = np.concatenate(kept_points)
    face_ids = np.concatenate(kept_faces)
    keep = thin_to_grid(points, spacing)
    return points[keep], part.face_class[face_ids[keep]].astype(np.uint8)


@dataclass
class GridSpec:
    """A regular grid: sample (i, j) at ``(x0 + j spacing, y0 + i spacing)``."""

    x0: float
    y0: float
    spacing: float
    shape: tuple  # (ny, nx)

    @classmethod
    def covering(cls, xmin: float, ymin: float, xmax: float, ymax: float, spacing: float) -> "GridSpec":
        """The grid of ``spacing``-aligned samples covering a rectangle."""
        x0, y0 = np.floor(xmin / spacing) * spacing, np.floor(ymin / spacing) * spacing
        nx = int(np.ceil((xmax - x0) / spacing - 1e-9)) + 1
        ny = int(np.ceil((ymax - y0) / spacing - 1e-9)) + 1
        return cls(float(x0), float(y0), float(spacing), (ny, nx))

    def as_meta(self, file: str, **extra) -> dict:
        return {"file": file, "x0": self.x0, "y0": self.y0, "spacing": self.spacing, "shape": list(self.shape),
                **extra}


def cast_from_above(scene: SceneMesh, grid: GridSpec, group: int = -1):
    """Top surface heights, classes and normals on a grid (group -1: every triangle).

    Returns ``height [ny, nx] float32`` (NaN where nothing), ``label [ny, nx] int32`` (-1 there) and
    ``normal [ny, nx, 3]``.
    """
    z_lo, z_hi = scene.z_range
    dev = scene.device
    height = wp.empty(grid.shape, dtype=wp.float32, device=dev)
    label = wp.empty(grid.shape, dtype=wp.int32, device=dev)
    normal = wp.empty(grid.shape, dtype=wp.vec3, device=dev)
    wp.launch(sim_groundtruth.heights_from_above, dim=grid.shape, device=dev,
              inputs=[scene.mesh.id, int(group), scene.arrays.face_class, grid.x0, grid.y0, grid.spacing,
                      float(z_hi + 1.0)], outputs=[height, label, normal])
    return to_host(height), to_host(label), to_host(normal)


def natural_dem(scene: SceneMesh, grid: GridSpec) -> np.ndarray:
    """Height of the natural surface (terrain and rocks) at each grid sample.  # [ny, nx] float32"""
    return cast_from_above(scene, grid, NATURAL)[0]


def prior_dem(scene: SceneMesh, grid: GridSpec, noise_std: float, rng: np.random.Generator) -> np.ndarray:
    """Block mean of the natural surface over each cell centred on a sample, plus N(0, noise_std).  # [ny, nx]"""
    s = PRIOR_SUBSAMPLES
    fine = GridSpec(grid.x0 - 0.5 * grid.spacing + 0.5 * grid.spacing / s,
                    grid.y0 - 0.5 * grid.spacing + 0.5 * grid.spacing / s,
                    grid.spacing / s, (grid.shape[0] * s, grid.shape[1] * s))
    h = natural_dem(scene, fine).reshape(grid.shape[0], s, grid.shape[1], s)
    valid = np.isfinite(h)
    count = valid.sum(axis=(1, 3))
    mean = np.where(valid, h, 0.0).sum(axis=(1, 3)) / np.maximum(count, 1)
    mean = np.where(count > 0, mean, np.nan)
    return (mean + rng.normal(0.0, noise_std, grid.shape)).astype(np.float32)
