"""The simulator's first ground-truth sampling, in numpy: the oracle of ``warpsplat.sim.groundtruth``
(now torch, on the scene's device). Kept as it was written, so the port is tested against it."""

from __future__ import annotations

import numpy as np
import warp as wp
from scipy.spatial import cKDTree

from warpsplat.constants import NEAR_PLANE
from warpsplat.kernels import sim_groundtruth
from warpsplat.sim.geometry import face_normals
from warpsplat.sim.groundtruth import CLASS_KEY_BITS, SORT_CELL, VOXEL_KEY_BITS
from warpsplat.sim.render import SceneMesh, split_poses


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
