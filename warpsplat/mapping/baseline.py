"""The seed paper's baseline: the same front-end and voxel filter, accumulating a semantic point cloud."""

from __future__ import annotations

import threading
from typing import Optional

import torch

from ..constants import NUM_CLASSES
from ..frame import Frame
from .config import MapperConfig
from .frontend import frame_samples, new_voxel_points, prepare_inputs
from .pointcloud import SemanticPointCloud
from .voxel_hash import VoxelHashSet

_FORMAT = "warpsplat.PointCloudMapper"


class PointCloudMapper:
    """One point (colour, label) per voxel never seen before; nothing is optimised afterwards."""

    def __init__(self, config: Optional[MapperConfig] = None, device="cpu", num_classes: int = NUM_CLASSES):
        self.config = config or MapperConfig()
        self.device = torch.device(device)
        self.num_classes = num_classes
        self.lock = threading.RLock()
        self.cloud = SemanticPointCloud(num_classes, device=self.device)
        self.voxels = VoxelHashSet(self.config.voxel_size, device=self.device)
        self.last_frame_index = -1

    def add_frame(self, frame: Frame, depth: Optional[torch.Tensor] = None,
                  labels: Optional[torch.Tensor] = None) -> int:
        """Insert a frame's new-voxel points; returns how many were added."""
        inputs = prepare_inputs(frame, depth, labels, self.num_classes)
        samples = frame_samples(inputs, self.device, self.config.max_depth, self.num_classes,
                                self.config.semantic_init_logit, self.config.pixel_stride)
        with self.lock:
            new = new_voxel_points(samples, self.voxels)
            self.cloud.add(new.points, new.colors, new.semantic_logits.argmax(dim=1))
            self.last_frame_index = frame.index
        return len(new)

    def memory_report(self) -> dict:
        report = self.cloud.memory_report()
        report["voxel_hash_bytes"] = self.voxels.nbytes()
        return report

    def state_dict(self) -> dict:
        with self.lock:
            return {"format": _FORMAT, "cloud": self.cloud.state_dict(), "voxels": self.voxels.state_dict(),
                    "last_frame_index": self.last_frame_index}

    def load_state_dict(self, state: dict) -> None:
        if not isinstance(state, dict) or state.get("format") != _FORMAT:
            raise ValueError(f"not a {_FORMAT} state")
        with self.lock:
            self.cloud.load_state_dict(state["cloud"])
            self.voxels.load_state_dict(state["voxels"])
            self.last_frame_index = int(state["last_frame_index"])
