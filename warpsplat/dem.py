"""Digital elevation model: a node-registered height grid in the world frame (x east, y north, z up).

``heights[i, j]`` is the ground height z [m] at the world point ``(x0 + j * spacing, y0 + i * spacing)``:
rows run along +y (north), columns along +x (east), and ``(x0, y0)`` is the position of node ``[0, 0]``.
The grid covers ``[x0, x0 + (nx - 1) spacing] x [y0, y0 + (ny - 1) spacing]``; NaN nodes mean "unknown".
The data sets' ``gt_dem.npy`` / ``prior_dem.npy`` (docs/dataset.md) and the evaluation's masked ground
truth use this one class.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch


def _heights_tensor(heights) -> torch.Tensor:
    """The heights as a float32 (kept) or float64 (anything else numeric) tensor.  # [ny, nx]"""
    if isinstance(heights, torch.Tensor):
        h = heights.detach()
        if h.dtype == torch.bool or h.is_complex():
            raise TypeError(f"heights must be real numbers, got {h.dtype}")
    else:
        a = np.asarray(heights)
        if not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
            raise TypeError(f"heights must be real numbers, got {a.dtype}")
        h = torch.from_numpy(np.array(a))  # a copy: the grid does not alias the caller's array
    if h.dim() != 2 or h.shape[0] < 2 or h.shape[1] < 2:
        raise ValueError(f"heights must be a [ny, nx] grid with at least 2x2 nodes, got shape {tuple(h.shape)}")
    return h if h.dtype == torch.float32 else h.to(torch.float64)


@dataclass(frozen=True, eq=False)
class Dem:
    """An elevation grid (see the module docstring): ``heights [ny, nx]`` a tensor or numpy array (kept
    as a tensor: float32 stays float32, any other real dtype becomes float64), node ``[0, 0]`` at
    ``(x0, y0)``, ``spacing`` metres between neighbouring nodes."""

    heights: torch.Tensor  # [ny, nx] m, NaN where unknown
    x0: float  # m, world x of node [0, 0]
    y0: float  # m, world y of node [0, 0]
    spacing: float  # m between neighbouring nodes

    def __post_init__(self):
        object.__setattr__(self, "heights", _heights_tensor(self.heights))
        for name in ("x0", "y0", "spacing"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise TypeError(f"{name} must be a number, got {type(value).__name__}")
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.spacing <= 0:
            raise ValueError(f"spacing must be a finite positive number, got {self.spacing!r}")

    @property
    def shape(self) -> tuple[int, int]:
        """``(ny, nx)`` nodes."""
        return tuple(self.heights.shape)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the grid nodes [m]."""
        ny, nx = self.shape
        return self.x0, self.y0, self.x0 + (nx - 1) * self.spacing, self.y0 + (ny - 1) * self.spacing

    def xy(self) -> torch.Tensor:
        """World coordinates of every node, float64 on the CPU.  # [ny, nx, 2]"""
        ny, nx = self.shape
        y, x = torch.meshgrid(self.y0 + self.spacing * torch.arange(ny, dtype=torch.float64),
                              self.x0 + self.spacing * torch.arange(nx, dtype=torch.float64), indexing="ij")
        return torch.stack([x, y], -1)

    def sample(self, xy):
        """Bilinear heights under world points, NaN outside the grid (or for non-finite points) and
        wherever a corner of the cell is NaN. Computed in float64 and returned in the heights' dtype,
        as the same kind as ``xy``: a tensor on ``xy``'s device, or a numpy array.  # [N, 2] -> [N]"""
        if isinstance(xy, torch.Tensor):
            return self._sample(xy)
        a = np.asarray(xy)
        if not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
            raise TypeError(f"xy must be a torch.Tensor or a numeric numpy.ndarray, got {type(xy).__name__} "
                            f"of {a.dtype}")
        return self._sample(torch.from_numpy(a)).numpy()

    def _sample(self, xy: torch.Tensor) -> torch.Tensor:
        if xy.dim() != 2 or xy.shape[1] != 2:
            raise ValueError(f"xy must have shape [N, 2], got {tuple(xy.shape)}")
        xy = xy.detach().to(torch.float64)
        ny, nx = self.shape
        h = self.heights.to(device=xy.device, dtype=torch.float64)
        fx = (xy[:, 0] - self.x0) / self.spacing  # column coordinate
        fy = (xy[:, 1] - self.y0) / self.spacing  # row coordinate
        inside = (fx >= 0) & (fx <= nx - 1) & (fy >= 0) & (fy <= ny - 1)  # False for NaN points
        fx, fy = torch.where(inside, fx, 0.0), torch.where(inside, fy, 0.0)
        j0 = fx.floor().long().clamp(0, nx - 2)
        i0 = fy.floor().long().clamp(0, ny - 2)
        tx, ty = fx - j0, fy - i0
        z = ((1 - ty) * ((1 - tx) * h[i0, j0] + tx * h[i0, j0 + 1])
             + ty * ((1 - tx) * h[i0 + 1, j0] + tx * h[i0 + 1, j0 + 1]))
        return torch.where(inside, z, math.nan).to(self.heights.dtype)
