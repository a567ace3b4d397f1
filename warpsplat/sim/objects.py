"""Simple but recognisable man-made objects: a lander, a parked rover and an astronaut.

Each is built from primitives in its own frame (x forward, z up, origin on the ground under its
centre) and placed with a yaw on the terrain, its lowest contact point on the ground. Surfaces are
Lambertian (limb weight 0) and belong to the ARTIFICIAL group.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from trimesh.creation import box, cone, cylinder, icosphere

from ..constants import HUMAN, LANDER, ROVER
from .geometry import ARTIFICIAL, MeshPart, concat, flat_part, rigid

FOIL = (0.4, 0.3, 0.1)  # gold multilayer insulation
SILVER = (0.5, 0.5, 0.52)
WHITE = (0.5, 0.5, 0.48)
SOLAR = (0.04, 0.06, 0.14)
DARK = (0.08, 0.08, 0.08)
VISOR = (0.45, 0.33, 0.08)

# footprint radius (m) around each object that rocks and craters keep clear of
FOOTPRINTS = {"lander": 3.2, "rover": 1.1, "astronaut": 0.5}
CLASSES = {"lander": LANDER, "rover": ROVER, "astronaut": HUMAN}


def _T(t=(0.0, 0.0, 0.0)) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = t
    return m


def _strut(p0, p1, radius: float, albedo) -> tuple:
    return cylinder(radius=radius, segment=[p0, p1], sections=8), albedo


def lander_pieces() -> list[tuple[trimesh.Trimesh, tuple]]:
    """A four-legged lander: octagonal descent stage, ascent cabin, panels, antenna, engine bell."""
    pieces = [
        (cylinder(radius=1.6, height=1.4, sections=8, transform=_T((0, 0, 1.8))), FOIL),
        (box(extents=(1.6, 1.8, 1.3), transform=_T((0.1, 0, 3.15))), SILVER),
        (cylinder(radius=0.5, height=0.5, sections=12, transform=_T((0.9, 0, 3.2))), WHITE),
        (box(extents=(0.05, 2.6, 1.2), transform=_T((-0.95, 0, 3.3))), SOLAR),
        (cone(radius=0.55, height=0.7, sections=16, transform=_T((0, 0, 0.45))), DARK),
        (cylinder(radius=0.03, height=0.9, sections=6, transform=_T((0.3, 0.5, 4.2))), SILVER),
        (cone(radius=0.35, height=0.2, sections=12, transform=_T((0.3, 0.5, 4.65))), WHITE),
    ]
    for a in np.radians([45.0, 135.0, 225.0, 315.0]):
        d = np.array([np.cos(a), np.sin(a), 0.0])
        foot = 2.6 * d + np.array([0, 0, 0.08])
        pieces.append(_strut(1.45 * d + np.array([0, 0, 2.3]), foot, 0.07, SILVER))
        pieces.append(_strut(1.5 * d + np.array([0, 0, 1.2]), 0.7 * foot + 0.3 * d, 0.04, SILVER))
        pieces.append((cylinder(radius=0.32, height=0.1, sections=12, transform=_T(foot - [0, 0, 0.03])), SILVER))
    return pieces


def rover_pieces() -> list[tuple[trimesh.Trimesh, tuple]]:
    """A four-wheeled rover: chassis, wheels on rockers, tilted solar panel, mast with a camera head."""
    pieces = [
        (box(extents=(1.5, 0.9, 0.4), transform=_T((0, 0, 0.65))), WHITE),
        (box(extents=(1.2, 1.1, 0.04), transform=_T((-0.1, 0, 0.9)) @ _tilt_y(-10.0)), SOLAR),
        (box(extents=(0.06, 0.06, 0.9), transform=_T((0.55, 0, 1.3))), SILVER),
        (box(extents=(0.18, 0.45, 0.14), transform=_T((0.58, 0, 1.78))), DARK),
    ]
    for x in (-0.55, 0.55):
        for y in (-0.6, 0.6):
            pieces.append((cylinder(radius=0.25, height=0.2, sections=16,
                                    transform=_T((x, y, 0.25)) @ _rot_x(90.0)), DARK))
            pieces.append(_strut((x, 0.6 * np.sign(y), 0.25), (0.0, 0.45 * np.sign(y), 0.6), 0.03, SILVER))
    return pieces


def astronaut_pieces() -> list[tuple[trimesh.Trimesh, tuple]]:
    """A standing astronaut: legs, torso, backpack, arms, helmet with a gold visor."""
    pieces = [
        (box(extents=(0.32, 0.48, 0.6), transform=_T((0, 0, 1.2))), WHITE),
        (box(extents=(0.25, 0.45, 0.55), transform=_T((-0.28, 0, 1.25))), WHITE),
        (icosphere(subdivisions=2, radius=0.16).apply_translation((0.0, 0.0, 1.68)), WHITE),
        (box(extents=(0.06, 0.2, 0.12), transform=_T((0.15, 0, 1.69))), VISOR),
    ]
    for y in (-0.12, 0.12):
        pieces.append(_strut((0, y, 0.92), (0.02, 1.3 * y, 0.05), 0.085, WHITE))
        pieces.append((box(extents=(0.28, 0.14, 0.08), transform=_T((0.05, 1.3 * y, 0.04))), DARK))
    for y in (-0.3, 0.3):
        pieces.append(_strut((0, y, 1.45), (0.2, 1.1 * y, 0.95), 0.06, WHITE))
    return pieces


def _rot_x(deg: float) -> np.ndarray:
    return trimesh.transformations.rotation_matrix(np.radians(deg), [1, 0, 0])


def _tilt_y(deg: float) -> np.ndarray:
    return trimesh.transformations.rotation_matrix(np.radians(deg), [0, 1, 0])


PIECES = {"lander": lander_pieces, "rover": rover_pieces, "astronaut": astronaut_pieces}


@dataclass
class Placement:
    """Where an object stands: ``kind`` in FOOTPRINTS, ground position (x, y, z) and yaw (radians)."""

    kind: str
    position: tuple
    yaw: float = 0.0

    def __post_init__(self):
        if self.kind not in PIECES:
            raise ValueError(f"Placement.kind must be one of {sorted(PIECES)}, got {self.kind!r}")

    @property
    def footprint(self) -> float:
        return FOOTPRINTS[self.kind]


def object_part(placement: Placement) -> MeshPart:
    """The placed mesh of one object, one class for all its triangles."""
    parts = []
    for mesh, albedo in PIECES[placement.kind]():
        v = rigid(np.asarray(mesh.vertices), placement.yaw, placement.position)
        parts.append(flat_part(v, np.asarray(mesh.faces), CLASSES[placement.kind], albedo, 0.0, ARTIFICIAL))
    return concat(parts)


def contact_points(kind: str) -> np.ndarray:
    """Points in the object's frame that rest on the ground (feet, wheels).  # [P, 2]"""
    if kind == "lander":
        a = np.radians([45.0, 135.0, 225.0, 315.0])
        return 2.6 * np.stack([np.cos(a), np.sin(a)], -1)
    if kind == "rover":
        return np.array([[-0.55, -0.6], [-0.55, 0.6], [0.55, -0.6], [0.55, 0.6]])
    return np.array([[0.05, -0.16], [0.05, 0.16]])
