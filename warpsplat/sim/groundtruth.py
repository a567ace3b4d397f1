"""Scene-level ground truth of a traverse: the seen surface on a grid, and elevation models.

- Surface samples (torch on the scene's device, so on the GPU with it): every triangle near the cameras is covered by a barycentric lattice whose steps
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
import torch
import warp as wp

from .._warp import on_torch_stream, to_wp
from ..constants import NEAR_PLANE
from ..kernels import sim_groundtruth
from .geometry import NATURAL, MeshPart
from .render import SceneMesh, split_poses, to_host

SORT_CELL = 2.0  # m, cells that order the candidate triangles
PRIOR_SUBSAMPLES = 4  # per side of a prior cell, heights averaged into its value
VOXEL_KEY_BITS = 20  # per axis of the voxel key used to thin the samples
CLASS_KEY_BITS = 3  # low bits of that key: the class
NEAR_FACES_BLOCK = 1 << 18  # triangles whose distances to every camera are computed at once


def _tensor(x, dtype, device) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x) if not isinstance(x, torch.Tensor) else x).to(device, dtype)


def _norm(d: torch.Tensor) -> torch.Tensor:
    """Row lengths of ``d [N, 3]``.  # -> [N]"""
    return torch.sqrt((d * d).sum(dim=1))


def lattice_chunks(vertices, faces, spacing: float, chunk_points: int, device=None):
    """Barycentric lattice samples on triangles, every edge cut into steps <= ``spacing``.

    Yields ``(points [P, 3] float32, face_ids [P] int64)`` chunks of about ``chunk_points`` samples
    (at least one triangle each), in the order of ``faces``; ``face_ids`` index ``faces``. Computed in
    float64 torch on ``device`` (default: that of ``vertices`` if a tensor, else the CPU); numpy
    inputs give numpy chunks, tensors give tensors on ``device``.
    """
    as_numpy = not isinstance(vertices, torch.Tensor)
    device = torch.device(device) if device is not None else (
        torch.device("cpu") if as_numpy else vertices.device)
    v = _tensor(vertices, torch.float64, device)
    f_all = _tensor(faces, torch.int64, device)
    a, b, c = v[f_all[:, 0]], v[f_all[:, 1]], v[f_all[:, 2]]
    longest = torch.maximum(torch.maximum(_norm(b - a), _norm(c - b)), _norm(a - c))
    steps = torch.clamp(torch.ceil(longest / spacing - 1e-6).to(torch.int64), min=1)
    for n in torch.unique(steps).tolist():
        ids = torch.nonzero(steps == n).squeeze(1)
        i, j = torch.meshgrid(torch.arange(n + 1, device=device), torch.arange(n + 1, device=device), indexing="ij")
        keep = (i + j) <= n
        wu, wv = i[keep].double() / n, j[keep].double() / n  # [m] weights of b - a and c - a
        per_face = wu.shape[0]
        step = max(1, chunk_points // per_face)
        for start in range(0, ids.shape[0], step):
            f = ids[start:start + step]
            p = a[f, None] + wu[None, :, None] * (b[f] - a[f])[:, None] + wv[None, :, None] * (c[f] - a[f])[:, None]
            pts, fid = p.reshape(-1, 3).to(torch.float32), torch.repeat_interleave(f, per_face)
            yield (pts.cpu().numpy(), fid.cpu().numpy()) if as_numpy else (pts, fid)


def near_faces(part: MeshPart, centres: np.ndarray, reach: float, device="cpu") -> torch.Tensor:
    """Triangles whose centroid lies within ``reach`` (plus the triangle's size) of a camera, in
    spatial order (sorted by ``SORT_CELL`` cells) so that chunks of them are compact.  # -> [F'] int64 on device"""
    device = torch.device(device)
    verts = _tensor(part.vertices, torch.float64, device)
    faces = _tensor(part.faces, torch.int64, device)
    cams = _tensor(centres, torch.float64, device).reshape(-1, 3)
    near = []
    for start in range(0, faces.shape[0], NEAR_FACES_BLOCK):
        v = verts[faces[start:start + NEAR_FACES_BLOCK]]  # [B, 3, 3]
        centroid = v.mean(dim=1)
        size = torch.sqrt(((v - centroid[:, None]) ** 2).sum(-1)).amax(dim=1)
        dist = torch.cdist(centroid, cams, compute_mode="donot_use_mm_for_euclid_dist").amin(dim=1)
        near.append(torch.nonzero(dist <= reach + size).squeeze(1) + start)
    near = torch.cat(near)
    centroid = verts[faces[near]].mean(dim=1)
    cell = torch.floor(centroid[:, :2] / SORT_CELL).to(torch.int64)
    cell -= cell.amin(dim=0) if len(near) else 0
    key = cell[:, 0] * (int(cell[:, 1].max()) + 1 if len(near) else 1) + cell[:, 1]
    return near[torch.sort(key, stable=True).indices]


def thin_to_grid(points, spacing: float, classes=None):
    """Indices keeping one point per ``spacing`` voxel (per voxel and class if ``classes [P]`` is
    given): the first, ordered by voxel.  # [P, 3] -> [Q] (numpy for numpy points, else a tensor)"""
    as_numpy = not isinstance(points, torch.Tensor)
    pts = torch.as_tensor(points) if as_numpy else points
    dev = pts.device
    if pts.shape[0] == 0:
        first = torch.zeros(0, dtype=torch.int64, device=dev)
        return first.numpy() if as_numpy else first
    q = torch.floor(pts.to(torch.float64) / spacing).to(torch.int64)
    q -= q.amin(dim=0)
    if int(q.max()) >= 2 ** VOXEL_KEY_BITS:
        raise ValueError(f"point_spacing {spacing} is too fine for a scene this large")
    key = (q[:, 0] << (2 * VOXEL_KEY_BITS + CLASS_KEY_BITS)) | (q[:, 1] << (VOXEL_KEY_BITS + CLASS_KEY_BITS))
    key |= q[:, 2] << CLASS_KEY_BITS
    if classes is not None:
        key |= _tensor(classes, torch.int64, dev)
    unique, inverse = torch.unique(key, return_inverse=True)
    order = torch.arange(key.shape[0], device=dev)
    first = torch.full((unique.shape[0],), key.shape[0], dtype=torch.int64, device=dev)
    first = first.scatter_reduce(0, inverse, order, "amin")
    return first.numpy() if as_numpy else first


def _face_normals(verts: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """Unit normals of triangles (zero for degenerate ones), float64 in, float32 out.  # [F, 3]"""
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    n = torch.linalg.cross(b - a, c - a)
    return (n / torch.clamp(_norm(n)[:, None], min=1e-30)).to(torch.float32)


def seen_surface(scene: SceneMesh, c2w: np.ndarray, K: np.ndarray, width: int, height: int, spacing: float,
                 max_depth: float, chunk_points: int, progress=None) -> tuple[np.ndarray, np.ndarray]:
    """Surface samples on a ``spacing`` grid seen by the cameras ``c2w [C, 4, 4]`` within ``max_depth``,
    computed on the scene's device (torch for the lattice and thinning, Warp for the visibility).

    Returns ``points [P, 3] float32`` and ``classes [P] uint8``.
    """
    part = scene.part
    dev = torch.device(str(scene.device))
    corners = np.array([[0.0, 0.0], [width, height], [0.0, height], [width, 0.0]])
    tan = (corners - K[:2, 2]) / np.diag(K)[:2]
    reach = max_depth * float(np.sqrt(1.0 + (tan ** 2).sum(1)).max())
    faces = near_faces(part, c2w[:, :3, 3], reach, dev)
    R, o = split_poses(c2w, scene.device)
    fx, fy, cx, cy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])
    verts = _tensor(part.vertices, torch.float64, dev)
    tri = _tensor(part.faces, torch.int64, dev)[faces]
    normals = _face_normals(verts, tri)
    face_class = _tensor(part.face_class, torch.int64, dev)
    kept_points, kept_faces = [], []
    with on_torch_stream(dev):
        for pts, fid in lattice_chunks(verts, tri, spacing, chunk_points, dev):
            if progress is not None:
                progress.update(pts.shape[0])
            first_in_voxel = thin_to_grid(pts, spacing, face_class[faces[fid]])
            pts, fid = pts[first_in_voxel].contiguous(), fid[first_in_voxel]
            first = torch.empty(pts.shape[0], dtype=torch.int32, device=dev)
            wp.launch(sim_groundtruth.seen_by_cameras, dim=pts.shape[0], device=scene.device,
                      inputs=[scene.mesh.id, to_wp(pts, wp.vec3), to_wp(normals[fid].contiguous(), wp.vec3), R, o,
                              fx, fy, cx, cy, int(width), int(height), float(NEAR_PLANE), float(max_depth)],
                      outputs=[to_wp(first)])
            seen = first >= 0
            kept_points.append(pts[seen])
            kept_faces.append(faces[fid[seen]])
    if not kept_points:
        return np.zeros((0, 3), np.float32), np.zeros(0, np.uint8)
    points = torch.cat(kept_points)
    face_ids = torch.cat(kept_faces)
    keep = thin_to_grid(points, spacing)
    return points[keep].cpu().numpy(), face_class[face_ids[keep]].to(torch.uint8).cpu().numpy()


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
