"""Terrain layers of an elevation raster for a planner: slope, roughness, height above the local ground
and the hazard flags (numpy / scipy.ndimage; NaN cells are unknown and make their neighbours' layers NaN
where a layer needs them).

- ``slope`` [deg]: ``atan |grad z|`` from central differences (one-sided at the edges).
- ``roughness`` [m]: RMS residual of the least-squares plane through the ``w x w`` window of cells
  (``w`` odd, about ``ROUGHNESS_WINDOW``): 0 on any plane, NaN where the window leaves the grid or
  holds an unknown cell.
- ``obstacle`` [m]: height above the local ground, ``z - opening(z)`` with a disk of diameter
  ``GROUND_WINDOW`` (the morphological opening removes bumps narrower than the disk and keeps planes).
- ``hazard`` (uint8 bit flags): ``ROCK`` obstacle above ``rock_height``, ``STEEP`` slope above
  ``slope_limit``, ``KEEP_OUT`` within ``keep_out_radius`` of an object: a connected patch of lander /
  rover / astronaut cells that holds at least ``keep_out_min_gaussians`` map elements of its classes and
  covers ``keep_out_min_area`` (stray labelled Gaussians make no zone), ``UNKNOWN`` no height.
  ``traversable = hazard == 0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ..constants import (GROUND_WINDOW, HUMAN, KEEP_OUT_MIN_AREA, KEEP_OUT_MIN_GAUSSIANS, KEEP_OUT_RADIUS, LANDER,
                         ROCK_HAZARD_HEIGHT, ROUGHNESS_WINDOW, ROVER, SLOPE_HAZARD_DEG)
from .grid import check_positive

HAZARD_ROCK, HAZARD_STEEP, HAZARD_KEEP_OUT, HAZARD_UNKNOWN = 1, 2, 4, 8
HAZARD_NAMES = {HAZARD_ROCK: "rock", HAZARD_STEEP: "steep", HAZARD_KEEP_OUT: "keep-out", HAZARD_UNKNOWN: "unknown"}
KEEP_OUT_CLASSES = (ROVER, HUMAN, LANDER)


@dataclass(frozen=True)
class HazardConfig:
    """Limits of the hazard layer (defaults in ``warpsplat.constants``)."""

    rock_height: float = ROCK_HAZARD_HEIGHT  # m
    slope_limit: float = SLOPE_HAZARD_DEG  # degrees
    keep_out_radius: float = KEEP_OUT_RADIUS  # m
    ground_window: float = GROUND_WINDOW  # m
    roughness_window: float = ROUGHNESS_WINDOW  # m
    keep_out_min_gaussians: int = KEEP_OUT_MIN_GAUSSIANS  # map elements an object needs for a keep-out zone
    keep_out_min_area: float = KEEP_OUT_MIN_AREA  # m^2 an object needs for a keep-out zone

    def __post_init__(self):
        for name in ("rock_height", "slope_limit", "keep_out_radius", "ground_window", "roughness_window",
                     "keep_out_min_gaussians", "keep_out_min_area"):
            check_positive(name, getattr(self, name))


def _disk(radius_cells: float) -> np.ndarray:
    r = int(np.floor(radius_cells))
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    return x * x + y * y <= radius_cells * radius_cells + 1e-9


def slope_degrees(z: np.ndarray, cell_size: float) -> np.ndarray:
    """Slope angle of each cell [deg] (NaN next to unknown cells).  # [ny, nx] -> [ny, nx]"""
    if min(z.shape) < 2:
        return np.full(z.shape, np.nan)
    gy, gx = np.gradient(z, cell_size)
    return np.degrees(np.arctan(np.hypot(gx, gy)))


def roughness(z: np.ndarray, cell_size: float, window: float = ROUGHNESS_WINDOW) -> np.ndarray:
    """RMS residual of the local plane fit over an odd window of about ``window`` metres.  # [ny, nx]"""
    r = max(1, int(round(window / cell_size / 2)))
    off = np.arange(-r, r + 1, dtype=np.float64)
    n = len(off) ** 2
    ones = np.ones((len(off), len(off)))
    kx, ky = ones * off[None, :], ones * off[:, None]  # x offsets along columns, y along rows
    sxx = (kx * kx).sum()

    def corr(a, k):
        return ndimage.correlate(a, k, mode="constant", cval=np.nan)

    mean = corr(z, ones / n)
    a, b = corr(z, kx) / sxx, corr(z, ky) / sxx  # plane coefficients (the window is symmetric)
    second = corr(z * z, ones / n)
    # 1, dx, dy are orthogonal over the window: residual^2 = E[z^2] - mean^2 - (a^2 + b^2) sum(dx^2) / n
    res2 = second - mean**2 - (a * a + b * b) * sxx / n
    return np.sqrt(np.clip(res2, 0.0, None))


def height_above_ground(z: np.ndarray, cell_size: float, window: float = GROUND_WINDOW) -> np.ndarray:
    """``z`` minus its morphological opening by a disk of diameter ``window`` (NaN where ``z`` is).  # [ny, nx]"""
    disk = _disk(window / cell_size / 2)
    low = ndimage.grey_erosion(np.where(np.isnan(z), np.inf, z), footprint=disk, mode="constant", cval=np.inf)
    ground = ndimage.grey_dilation(np.where(np.isinf(low), -np.inf, low), footprint=disk, mode="constant",
                                   cval=-np.inf)
    return np.where(np.isfinite(z) & np.isfinite(ground), z - ground, np.nan)


def supported_objects(classes: np.ndarray, support: np.ndarray, cell_size: float,
                      min_elements: int = KEEP_OUT_MIN_GAUSSIANS, min_area: float = KEEP_OUT_MIN_AREA) -> np.ndarray:
    """The lander / rover / astronaut cells whose object, a connected patch of such cells (8-neighbours),
    holds at least ``min_elements`` elements (the sum of ``support``: map elements of each cell's class
    centred in it) and covers at least ``min_area`` m^2.  # [ny, nx] uint8, [ny, nx] int -> [ny, nx] bool"""
    objects = np.isin(classes, KEEP_OUT_CLASSES)
    patches, n = ndimage.label(objects, structure=np.ones((3, 3), dtype=bool))  # [ny, nx] 0: none, 1..n
    elements = np.bincount(patches.reshape(-1), weights=np.where(objects, support, 0).reshape(-1), minlength=n + 1)
    area = np.bincount(patches.reshape(-1), minlength=n + 1) * cell_size * cell_size
    kept = (elements >= min_elements) & (area >= min_area - 1e-12)
    kept[0] = False
    return kept[patches]


def keep_out(classes: np.ndarray, support: np.ndarray, cell_size: float, radius: float = KEEP_OUT_RADIUS,
             min_elements: int = KEEP_OUT_MIN_GAUSSIANS, min_area: float = KEEP_OUT_MIN_AREA) -> np.ndarray:
    """Cells within ``radius`` of a :func:`supported_objects` cell.  # [ny, nx] uint8, [ny, nx] int -> bool"""
    objects = supported_objects(classes, support, cell_size, min_elements, min_area)
    if not objects.any():
        return objects
    return ndimage.binary_dilation(objects, structure=_disk(radius / cell_size))


def hazard_flags(slope, obstacle, keep, known, config: HazardConfig) -> np.ndarray:
    """The hazard bit flags of every cell (see the module docstring).  # [ny, nx] x4 -> [ny, nx] uint8"""
    with np.errstate(invalid="ignore"):
        flags = (np.where(obstacle > config.rock_height, HAZARD_ROCK, 0)
                 | np.where(slope > config.slope_limit, HAZARD_STEEP, 0)
                 | np.where(keep, HAZARD_KEEP_OUT, 0)
                 | np.where(known, 0, HAZARD_UNKNOWN))
    return flags.astype(np.uint8)
