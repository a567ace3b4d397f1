"""Triangle meshes with per-triangle class and material, as the renderer consumes them.

A ``MeshPart`` is one piece of the world (a terrain tile, a batch of rocks, the lander); ``concat``
joins parts into the one mesh the BVH is built over. Material per triangle: an RGB albedo and the
weight of the Lunar-Lambert limb term (1 for regolith and rock, 0 for man-made Lambertian surfaces).
Group 0 holds the natural surface (terrain and rocks, what an elevation model describes), group 1 the
man-made objects.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NATURAL, ARTIFICIAL = 0, 1  # BVH groups


@dataclass
class MeshPart:
    vertices: np.ndarray  # [V, 3] float32, world metres
    faces: np.ndarray  # [F, 3] int32, counter-clockwise seen from outside
    normals: np.ndarray  # [V, 3] float32, unit shading normals
    face_class: np.ndarray  # [F] int32 class ids (warpsplat.constants)
    face_albedo: np.ndarray  # [F, 3] float32
    face_limb: np.ndarray  # [F] float32, Lunar-Lambert limb weight
    face_group: np.ndarray  # [F] int32, NATURAL or ARTIFICIAL

    @property
    def num_faces(self) -> int:
        return int(self.faces.shape[0])

    def check(self) -> "MeshPart":
        """Raise ``ValueError`` naming the field unless all arrays agree in shape and indices are valid."""
        V, F = self.vertices.shape[0], self.faces.shape[0]
        expected = {"vertices": (V, 3), "faces": (F, 3), "normals": (V, 3), "face_class": (F,),
                    "face_albedo": (F, 3), "face_limb": (F,), "face_group": (F,)}
        for name, shape in expected.items():
            got = getattr(self, name).shape
            if got != shape:
                raise ValueError(f"MeshPart.{name} must have shape {shape}, got {got}")
        if F and (self.faces.min() < 0 or self.faces.max() >= V):
            raise ValueError("MeshPart.faces index vertices out of range")
        return self


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normals of triangles (zero for degenerate ones).  # [V, 3], [F, 3] -> [F, 3]"""
    v = vertices.astype(np.float64)
    n = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return (n / np.maximum(length, 1e-30)).astype(np.float32)


def flat_part(vertices, faces, face_class, face_albedo, face_limb: float, group: int) -> MeshPart:
    """A flat-shaded part: every triangle gets its own three vertices carrying its face normal.

    ``face_class`` is an int or ``[F]``; ``face_albedo`` an RGB triple or ``[F, 3]``.
    """
    vertices = np.asarray(vertices, dtype=np.float32)
    faces = np.asarray(faces, dtype=np.int64)
    F = faces.shape[0]
    fn = face_normals(vertices, faces)
    return MeshPart(
        vertices=vertices[faces].reshape(-1, 3),
        faces=np.arange(3 * F, dtype=np.int32).reshape(F, 3),
        normals=np.repeat(fn, 3, axis=0),
        face_class=np.broadcast_to(np.asarray(face_class, dtype=np.int32), (F,)).copy(),
        face_albedo=np.broadcast_to(np.asarray(face_albedo, dtype=np.float32), (F, 3)).copy(),
        face_limb=np.full(F, face_limb, dtype=np.float32),
        face_group=np.full(F, group, dtype=np.int32),
    ).check()


def concat(parts: list[MeshPart]) -> MeshPart:
    """One part holding all triangles of ``parts`` (vertex indices offset)."""
    parts = [p for p in parts if p.num_faces > 0]
    if not parts:
        raise ValueError("parts must hold at least one triangle")
    offsets = np.cumsum([0] + [p.vertices.shape[0] for p in parts[:-1]])
    return MeshPart(
        vertices=np.concatenate([p.vertices for p in parts]).astype(np.float32),
        faces=np.concatenate([p.faces.astype(np.int64) + o for p, o in zip(parts, offsets)]).astype(np.int32),
        normals=np.concatenate([p.normals for p in parts]).astype(np.float32),
        face_class=np.concatenate([p.face_class for p in parts]).astype(np.int32),
        face_albedo=np.concatenate([p.face_albedo for p in parts]).astype(np.float32),
        face_limb=np.concatenate([p.face_limb for p in parts]).astype(np.float32),
        face_group=np.concatenate([p.face_group for p in parts]).astype(np.int32),
    ).check()


def rigid(vertices: np.ndarray, yaw: float, translation) -> np.ndarray:
    """Rotate points about z by ``yaw`` (radians) then translate.  # [V, 3] -> [V, 3]"""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return (np.asarray(vertices, dtype=np.float64) @ R.T + np.asarray(translation, dtype=np.float64)).astype(np.float32)
