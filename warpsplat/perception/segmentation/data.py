"""A spirals split in memory, once, as uint8 tensors (optionally downscaled), for training and scoring."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import cv2
import numpy as np
import torch
from tqdm import tqdm


@dataclass
class SplitImages:
    """All frames of one split: ``images [N, H, W, 3]`` uint8 RGB, ``labels [N, H, W]`` uint8 class ids."""

    images: torch.Tensor
    labels: torch.Tensor

    def __len__(self) -> int:
        return int(self.images.shape[0])


def resize_pair(rgb: np.ndarray, labels: np.ndarray, size: Optional[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """An RGB image (area-averaged) and its labels (nearest) at ``size`` (width, height), or unchanged."""
    if size is None or (rgb.shape[1], rgb.shape[0]) == tuple(size):
        return rgb, labels
    return (cv2.resize(rgb, tuple(size), interpolation=cv2.INTER_AREA),
            cv2.resize(labels, tuple(size), interpolation=cv2.INTER_NEAREST))


def load_split(root, split: str, size: Optional[tuple[int, int]] = None, progress: bool = False) -> SplitImages:
    """Every left image and label image of ``split`` of the spirals set at ``root``, at ``size`` (W, H)."""
    from ...dataset import SpiralsDataset

    ds = SpiralsDataset(root, split)
    if len(ds) == 0:
        raise ValueError(f"split {split!r} of {root} holds no frames")
    images, labels = [], []
    with tqdm(total=len(ds), desc=f"load {split}", unit="frame", disable=not progress, leave=False) as bar:
        for seq in ds.sequences:
            for j in range(len(seq)):
                rgb, lab = resize_pair(seq.rgb(j).numpy(), seq.labels(j).numpy(), size)
                images.append(torch.from_numpy(np.ascontiguousarray(rgb)))
                labels.append(torch.from_numpy(np.ascontiguousarray(lab)))
                bar.update()
    shapes = {tuple(i.shape) for i in images}
    if len(shapes) != 1:
        raise ValueError(f"split {split!r} of {root} mixes image sizes {sorted(shapes)}; pass a size")
    return SplitImages(torch.stack(images), torch.stack(labels))
