"""What every importer hands the writer: a :class:`Recording` (camera, poses, and a reader of its images)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Optional

import numpy as np


@dataclass
class FrameImages:
    """The images of one frame as the source gave them (after rectification), and where they came from."""

    left: np.ndarray  # [H, W, 3] uint8 RGB
    right: Optional[np.ndarray] = None  # [H, W, 3] uint8 RGB, the rectified right camera
    depth: Optional[np.ndarray] = None  # [H, W] float32 z-depth of the left camera (m), 0 = no value
    where: str = ""  # e.g. "image_2/000003.png" or "/left at 12.300000 s": named by size errors


@dataclass
class Recording:
    """A recording read into our conventions: ``K`` with pixel centres at +0.5, camera-to-world poses
    of the left camera (OpenCV axes) in a z-up world frame, stamps in seconds."""

    K: np.ndarray  # [3, 3] float64
    size: tuple[int, int]  # (W, H) of every image
    stamps: np.ndarray  # [N] float64 s, increasing
    c2w: np.ndarray  # [N, 4, 4] float64
    read: Callable[[list[int]], Iterator[FrameImages]]  # the images of the given frames, in that order
    baseline: Optional[float] = None  # m; None: no right camera
    has_depth: bool = False
    world: str = ""  # what the world frame is (for meta.json)
    where: list[str] = field(default_factory=list)  # [N] where each frame's pose came from (for errors)
    facts: dict = field(default_factory=dict)  # format-specific facts for meta.json (topics, skipped frames)

    def __len__(self) -> int:
        return len(self.stamps)

    def select(self, every: int = 1, max_frames: Optional[int] = None) -> list[int]:
        """Indices of the frames kept: every ``every``-th, then the first ``max_frames``."""
        return list(range(0, len(self), every))[:max_frames]
