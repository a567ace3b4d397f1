"""The insertion log of a Gaussian map: the frame index at which each Gaussian was added, kept in step
with every add, prune and load through the map's change hook (amortised O(1) per appended row). The
viewer's time slider shows the partial map as it grew from it; runs save it as the ``frame`` column of
``map.ply``."""

from __future__ import annotations

import torch

from .gaussian_map import GaussianMap, MapChange, compact_rows, resize_rows

UNKNOWN_FRAME = -1  # Gaussians of a loaded map without a log


class InsertionLog:
    """``frames [N]`` int32 (CPU): the ``current`` frame index when each row of ``gmap`` was added."""

    def __init__(self, gmap: GaussianMap):
        self.frames = torch.empty(0, dtype=torch.int32)
        self.current = UNKNOWN_FRAME
        self._handle = gmap.add_change_hook(self._follow)

    def _follow(self, change: MapChange) -> None:
        n = int(change.new["means"].shape[0])
        if change.reset:
            self.frames = torch.full((n,), UNKNOWN_FRAME, dtype=torch.int32)
            return
        kept = self.frames if change.keep is None else compact_rows(self.frames, change.keep.cpu())
        grown = resize_rows(kept, n)
        grown[kept.shape[0]:] = self.current
        self.frames = grown

    def load(self, frames: torch.Tensor) -> None:
        """Set the log of a loaded map (its length must equal the map's)."""
        frames = torch.as_tensor(frames, dtype=torch.int32).cpu()
        if frames.shape != self.frames.shape:
            raise ValueError(f"frames must have shape {tuple(self.frames.shape)}, got {tuple(frames.shape)}")
        self.frames = compact_rows(frames)
