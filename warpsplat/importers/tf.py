"""A tree of ROS transforms (``/tf`` and ``/tf_static``): every frame has one parent, and the transform
``T_parent_child`` (child coordinates to parent ones) is a :class:`~.poses.PoseTrack` (static: one pose).
:meth:`TfTree.lookup` chains them, interpolated at one time, into ``T_target_source``."""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from ..camera import invert_rigid
from .poses import PoseTrack


def _inverse(T: np.ndarray) -> np.ndarray:
    import torch

    return invert_rigid(torch.from_numpy(T)).numpy()


class TfTree:
    """Collect samples with :meth:`add`, then :meth:`lookup` (tracks are built on first use)."""

    def __init__(self):
        self.parent: dict[str, str] = {}
        self.topic: dict[str, str] = {}  # child -> the topic its transform came on
        self._samples: dict[str, list] = defaultdict(list)
        self._tracks: dict[str, PoseTrack] = {}

    def add(self, parent: str, child: str, stamp: float, T: np.ndarray, topic: str) -> None:
        parent, child = parent.strip("/"), child.strip("/")
        if self.parent.setdefault(child, parent) != parent:
            raise ValueError(f"{topic}: frame '{child}' has two parents, '{self.parent[child]}' and '{parent}'")
        self.topic.setdefault(child, topic)
        self._samples[child].append((stamp, T))
        self._tracks.pop(child, None)

    @property
    def frames(self) -> list[str]:
        return sorted(set(self.parent) | set(self.parent.values()))

    def _track(self, child: str) -> PoseTrack:
        if child not in self._tracks:
            name = f"frame '{child}' (parent '{self.parent[child]}', {self.topic[child]})"
            self._tracks[child] = PoseTrack.from_samples(self._samples[child], name)
        return self._tracks[child]

    def _up(self, frame: str) -> list[str]:
        """``frame`` and its ancestors, up to the root."""
        out = [frame]
        while out[-1] in self.parent:
            out.append(self.parent[out[-1]])
            if len(out) > len(self.parent) + 1:
                raise ValueError(f"transforms: the parents of '{frame}' form a loop")
        return out

    def _path(self, target: str, source: str) -> tuple[list[str], list[str]]:
        target, source = target.strip("/"), source.strip("/")
        up_t, up_s = self._up(target), self._up(source)
        common = next((f for f in up_s if f in up_t), None)
        if common is None:
            raise ValueError(f"transforms: no chain from '{source}' to '{target}' (frames: {', '.join(self.frames)})")
        return up_t[:up_t.index(common)], up_s[:up_s.index(common)]

    def connected(self, a: str, b: str) -> bool:
        """Whether a chain of transforms joins the two frames."""
        up_a, up_b = self._up(a.strip("/")), self._up(b.strip("/"))
        return any(f in up_a for f in up_b)

    def covers(self, target: str, source: str, t: float) -> bool:
        """Whether every transform between the two frames has poses around ``t``."""
        up_t, up_s = self._path(target, source)
        return all(self._track(c).covers(t) for c in up_t + up_s)

    def lookup(self, target: str, source: str, t: float, max_gap: float) -> np.ndarray:
        """``T_target_source`` at ``t`` (s): source coordinates to target ones.  # [4, 4]"""
        up_t, up_s = self._path(target, source)

        def to_common(chain):  # T_common_frame for chain = [frame, parent, ..., child of common]
            T = np.eye(4)
            for child in chain:
                T = self._track(child).at(t, max_gap) @ T
            return T

        return _inverse(to_common(up_t)) @ to_common(up_s)
