"""Where a Gaussian map lives on disk: a run folder (its ``map.ply``) or any standard 3DGS PLY file
(``x, y, z, f_dc_*, opacity, scale_*, rot_*``; warpsplat's own adds ``sem_*`` and ``label``)."""

from __future__ import annotations

from pathlib import Path

MAP_FILE = "map.ply"
# the per-Gaussian depth variance (m^2, the mapper's fusion state) that warpsplat's map PLYs carry: the
# elevation model's means are weighted by it (products.surface.depth_weights)
VARIANCE_COLUMN = "depth_variance"
# what eval, export and view say of a map without Gaussians (a run whose frames gave no depth in range)
EMPTY_MAP = "the map holds no Gaussians (its frames gave no depth within the mapping range, --max-depth)"


def not_a_run(folder) -> str:
    """What to say of a ``folder`` that lacks a run's files: a data set is mapped first."""
    from .dataset import META_FILE

    if (Path(folder) / META_FILE).is_file():
        return f"{folder} is a data set, not a run: map it first ('warpsplat map {folder} --out RUN')"
    return f"is {folder} a finished 'warpsplat map' run folder?"


def resolve_map(path) -> Path:
    """The PLY of ``path`` (a run folder or a .ply file); ``FileNotFoundError`` naming what is missing."""
    p = Path(path)
    if p.is_dir():
        p = p / MAP_FILE
        if not p.is_file():
            raise FileNotFoundError(f"{p}: missing ({not_a_run(path)})")
        return p
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such run folder or PLY file")
    return p


def load_map(path, device="cpu"):
    """The :class:`~warpsplat.mapping.gaussian_map.GaussianMap` of ``path`` (see :func:`resolve_map`);
    ``ValueError`` naming the file if it is no 3DGS PLY."""
    from .mapping.gaussian_map import GaussianMap

    return GaussianMap.load_ply(resolve_map(path), device=device)


def load_map_and_variance(path, device="cpu"):
    """:func:`load_map` and the map's per-Gaussian depth variance ``[N]`` float64 (m^2; None in a PLY
    without ``VARIANCE_COLUMN``: another tool's, or one written before it), from one read of the file."""
    from .mapping.gaussian_map import GaussianMap, read_map_ply

    rows = read_map_ply(resolve_map(path))
    variance = rows["columns"].get(VARIANCE_COLUMN)
    return GaussianMap.from_map_rows(rows, device=device), None if variance is None else variance.astype("float64")
