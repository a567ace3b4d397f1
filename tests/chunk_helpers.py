"""A spy on the ground-truth reader: what figure or score code reads of a data set's samples."""

from __future__ import annotations

from warpsplat.dataset import TraverseDataset
from warpsplat.eval.surface_metrics import PointChunks


def record_chunk_reads(monkeypatch) -> list[int]:
    """Make ``TraverseDataset.gt_points`` (the whole cloud at once) raise, and list the size of each
    chunk a :class:`PointChunks` yields from now on (the returned list fills as they are read)."""
    sizes, read = [], PointChunks.__iter__

    def counted(self):
        for xyz, lab in read(self):
            sizes.append(len(xyz))
            yield xyz, lab

    def whole_cloud(*_):
        raise AssertionError("asked for the whole ground-truth cloud at once")

    monkeypatch.setattr(PointChunks, "__iter__", counted)
    monkeypatch.setattr(TraverseDataset, "gt_points", whole_cloud)
    return sizes
