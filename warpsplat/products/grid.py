"""The raster grid of the map products: square cells in the world frame (x east, y north, z up).

Cell-registered (unlike the node-registered :class:`~warpsplat.dem.Dem`): cell ``[i, j]`` covers
``x in [x0 + j c, x0 + (j + 1) c)``, ``y in [y0 + i c, y0 + (i + 1) c)``; rows run along +y (north),
columns along +x (east). Its centre is ``(x0 + (j + 1/2) c, y0 + (i + 1/2) c)``, so a raster of values at
the cell centres is the :class:`Dem` :meth:`Grid.dem` returns (same numbers, node convention).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..dem import Dem


def check_positive(name: str, value) -> float:
    """``value`` as a float; ``TypeError``/``ValueError`` naming ``name`` unless a finite number > 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number, got {type(value).__name__}")
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite positive number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Grid:
    """``ny x nx`` square cells of side ``cell_size`` [m], cell ``[0, 0]``'s corner at ``(x0, y0)``."""

    x0: float  # m, west edge
    y0: float  # m, south edge
    cell_size: float  # m
    nx: int
    ny: int

    def __post_init__(self):
        check_positive("cell_size", self.cell_size)
        for name in ("x0", "y0"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
        for name in ("nx", "ny"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be an int >= 1, got {v!r}")

    @classmethod
    def covering(cls, extent, cell_size: float) -> "Grid":
        """The grid from ``extent = (xmin, ymin, xmax, ymax)`` [m], whole cells, at least one each way."""
        cell_size = check_positive("cell_size", cell_size)
        xmin, ymin, xmax, ymax = (float(v) for v in extent)
        if not all(math.isfinite(v) for v in (xmin, ymin, xmax, ymax)) or xmax < xmin or ymax < ymin:
            raise ValueError(f"extent must be finite (xmin, ymin, xmax, ymax) with max >= min, got {extent}")
        nx = max(1, math.ceil((xmax - xmin) / cell_size - 1e-9))
        ny = max(1, math.ceil((ymax - ymin) / cell_size - 1e-9))
        return cls(xmin, ymin, cell_size, nx, ny)

    @property
    def shape(self) -> tuple[int, int]:
        return self.ny, self.nx

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the cells' edges [m]."""
        return self.x0, self.y0, self.x0 + self.nx * self.cell_size, self.y0 + self.ny * self.cell_size

    def centres(self) -> np.ndarray:
        """World (x, y) of every cell centre, float64.  # [ny, nx, 2]"""
        c = self.cell_size
        y, x = np.meshgrid(self.y0 + c * (np.arange(self.ny) + 0.5), self.x0 + c * (np.arange(self.nx) + 0.5),
                           indexing="ij")
        return np.stack([x, y], -1)

    def cell_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Flat cell index (``i * nx + j``) of each point and whether it lies in the grid.  # [N, 2] -> [N], [N]"""
        j = np.floor((xy[:, 0] - self.x0) / self.cell_size)
        i = np.floor((xy[:, 1] - self.y0) / self.cell_size)
        inside = (j >= 0) & (j < self.nx) & (i >= 0) & (i < self.ny)
        flat = np.where(inside, i * self.nx + j, 0).astype(np.int64)
        return flat, inside

    def dem(self, heights: np.ndarray) -> Dem:
        """A cell-centre raster ``[ny, nx]`` as a node-registered :class:`Dem` (needs 2x2 cells or more)."""
        return Dem(heights, self.x0 + self.cell_size / 2, self.y0 + self.cell_size / 2, self.cell_size)

    def to_dict(self) -> dict:
        return {"x0": self.x0, "y0": self.y0, "cell_size": self.cell_size, "nx": self.nx, "ny": self.ny}

    @classmethod
    def from_dict(cls, d: dict) -> "Grid":
        return cls(float(d["x0"]), float(d["y0"]), float(d["cell_size"]), int(d["nx"]), int(d["ny"]))
