"""The paper's baseline map: an accumulated semantic point cloud (points, colour, label).

A container only: it takes points that the front-end has already voxel-filtered. Storage grows like
the Gaussian map's (amortised O(1) per appended row), on one device.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..constants import NUM_CLASSES
from ..ply import read_ply
from .gaussian_map import check_rows, check_unit_interval, colors_to_uint8, compact_rows, memory_report_of
from .gaussian_map import resize_rows, write_points_ply

_FORMAT = "warpsplat.SemanticPointCloud"
_VERSION = 1
_NAMES = ("points", "colors", "labels")


class SemanticPointCloud:
    """``points [N, 3]`` float32 (m, world), ``colors [N, 3]`` uint8 RGB, ``labels [N]`` uint8 class ids."""

    def __init__(self, num_classes: int = NUM_CLASSES, device="cpu"):
        if not isinstance(num_classes, int) or isinstance(num_classes, bool) or not 1 <= num_classes <= 256:
            raise ValueError(f"num_classes must be an int in [1, 256], got {num_classes!r}")
        self.num_classes = num_classes
        self.device = torch.device(device)
        empty = {"points": torch.empty((0, 3), dtype=torch.float32), "colors": torch.empty((0, 3), dtype=torch.uint8),
                 "labels": torch.empty((0,), dtype=torch.uint8)}
        self._data = {name: compact_rows(t.to(self.device)) for name, t in empty.items()}

    def __len__(self) -> int:
        return int(self._data["points"].shape[0])

    points = property(lambda self: self._data["points"])
    colors = property(lambda self: self._data["colors"])
    labels = property(lambda self: self._data["labels"])

    def add(self, points: torch.Tensor, colors: torch.Tensor, labels: torch.Tensor) -> range:
        """Append points; returns their index range.

        ``points [n, 3]`` float, ``colors [n, 3]`` uint8 or float in ``[0, 1]``, ``labels [n]`` integer
        class ids in ``[0, K)`` or ``[n, K]`` float probabilities (the argmax is kept).
        """
        points = check_rows("points", points, None, (3,))
        n = points.shape[0]
        values = {"points": points.to(torch.float32), "colors": self._color_rows(colors, n),
                  "labels": self._label_rows(labels, n)}
        start = len(self)
        for name in _NAMES:
            buf = resize_rows(self._data[name], start + n)
            buf[start:].copy_(values[name].to(self.device))
            self._data[name] = buf
        return range(start, start + n)

    @staticmethod
    def _color_rows(colors, n: int) -> torch.Tensor:
        if isinstance(colors, torch.Tensor) and colors.dtype == torch.uint8:
            return check_rows("colors", colors, n, (3,), floating=False)
        colors = check_rows("colors", colors, n, (3,))
        check_unit_interval("colors", colors)
        return colors_to_uint8(colors)

    def _label_rows(self, labels, n: int) -> torch.Tensor:
        if isinstance(labels, torch.Tensor) and labels.dtype.is_floating_point:
            return check_rows("labels", labels, n, (self.num_classes,)).argmax(dim=1).to(torch.uint8)
        labels = check_rows("labels", labels, n, (), floating=False)
        if n and (labels.min() < 0 or labels.max() >= self.num_classes):
            raise ValueError(f"labels must be class ids in [0, {self.num_classes}), got [{labels.min()}, {labels.max()}]")
        return labels.to(torch.uint8)

    def memory_report(self) -> dict:
        """Bytes and count per attribute, total and bytes per point (see ``memory_report_of``)."""
        return memory_report_of(dict(self._data), "point")

    def state_dict(self) -> dict:
        return {"format": _FORMAT, "version": _VERSION, "num_classes": self.num_classes,
                "data": {name: t.clone() for name, t in self._data.items()}}

    def load_state_dict(self, state: dict) -> None:
        if not isinstance(state, dict) or state.get("format") != _FORMAT:
            raise ValueError(f"state must be a {_FORMAT} state dict")
        if state.get("version") != _VERSION or state.get("num_classes") != self.num_classes:
            raise ValueError(f"state has version {state.get('version')!r} and num_classes "
                             f"{state.get('num_classes')!r}; expected {_VERSION} and {self.num_classes}")
        data = state.get("data")
        if not isinstance(data, dict) or set(data) != set(_NAMES):
            raise ValueError(f"state['data'] must hold exactly {_NAMES}")
        fresh = SemanticPointCloud(self.num_classes, self.device)
        fresh.add(data["points"], data["colors"], data["labels"])
        self._data = fresh._data

    def save(self, path) -> None:
        state = self.state_dict()
        state["data"] = {name: t.cpu() for name, t in state["data"].items()}
        torch.save(state, Path(path))

    @classmethod
    def load(cls, path, device="cpu") -> "SemanticPointCloud":
        state = torch.load(Path(path), map_location="cpu", weights_only=True)
        if not isinstance(state, dict) or "num_classes" not in state:
            raise ValueError(f"{path}: not a {_FORMAT} checkpoint")
        cloud = cls(state["num_classes"], device)
        cloud.load_state_dict(state)
        return cloud

    def export_points_ply(self, path) -> None:
        """x, y, z float; red, green, blue uchar; label uchar."""
        write_points_ply(path, self.points, self.colors, self.labels)

    @classmethod
    def load_points_ply(cls, path, num_classes: int = NUM_CLASSES, device="cpu") -> "SemanticPointCloud":
        cols = read_ply(path)
        missing = [name for name in ("x", "y", "z", "red", "green", "blue", "label") if name not in cols]
        if missing:
            raise ValueError(f"{path}: not a semantic point PLY, missing properties {missing}")
        cloud = cls(num_classes, device)
        cloud.add(torch.from_numpy(np.stack([cols["x"], cols["y"], cols["z"]], 1).astype(np.float32)),
                  torch.from_numpy(np.stack([cols["red"], cols["green"], cols["blue"]], 1).astype(np.uint8)),
                  torch.from_numpy(cols["label"].astype(np.int64)))
        return cloud
