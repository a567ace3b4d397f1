"""A spirals split in memory, once, as uint8 tensors (optionally downscaled), for training and scoring;
with the ground-truth depth and focal lengths on request (the bench's rocks), never for training."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import cv2
import numpy as np
import torch
from tqdm import tqdm

LOAD_THREADS = min(8, os.cpu_count() or 1)  # threads decoding the PNGs of a split


@dataclass
class SplitImages:
    """All frames of one split: ``images [N, H, W, 3]`` uint8 RGB, ``labels [N, H, W]`` uint8 class ids;
    if loaded, ``depth [N, H, W]`` float32 z-depth (m, inf: sky) and ``focal [N, 2]`` float64 (fx, fy) px."""

    images: torch.Tensor
    labels: torch.Tensor
    depth: Optional[torch.Tensor] = None
    focal: Optional[torch.Tensor] = None

    def __len__(self) -> int:
        return int(self.images.shape[0])


def resize_pair(rgb: np.ndarray, labels: np.ndarray, size: Optional[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """An RGB image (area-averaged) and its labels (nearest) at ``size`` (width, height), or unchanged."""
    if size is None or (rgb.shape[1], rgb.shape[0]) == tuple(size):
        return rgb, labels
    return (cv2.resize(rgb, tuple(size), interpolation=cv2.INTER_AREA),
            cv2.resize(labels, tuple(size), interpolation=cv2.INTER_NEAREST))


def _read(seq, j: int, size, depth: bool) -> tuple:
    """(rgb, labels) of frame j of a sequence at ``size``, with (depth, focal) if ``depth``: depth resized
    nearest (no depth mixed across an edge), the focal lengths scaled with the image."""
    rgb, lab = resize_pair(seq.rgb(j).numpy(), seq.labels(j).numpy(), size)
    out = (torch.from_numpy(np.ascontiguousarray(rgb)), torch.from_numpy(np.ascontiguousarray(lab)))
    if not depth:
        return out
    z = seq.depth(j).numpy()
    scale = (lab.shape[1] / z.shape[1], lab.shape[0] / z.shape[0])
    if scale != (1.0, 1.0):
        z = cv2.resize(z, (lab.shape[1], lab.shape[0]), interpolation=cv2.INTER_NEAREST)
    K = seq.K.double()
    return out + (torch.from_numpy(np.ascontiguousarray(z)), torch.stack([K[0, 0] * scale[0], K[1, 1] * scale[1]]))


def is_traverse(root) -> bool:
    """Whether ``root`` holds a sequence folder (a traverse) rather than a spirals set."""
    from ...dataset import META_FILE, SPIRALS_FORMAT, read_json

    meta = Path(root) / META_FILE
    return meta.is_file() and read_json(meta).get("format") != SPIRALS_FORMAT


def split_sequences(root, split: str) -> list:
    """The sequence folders of ``split``: a spirals set's scenes of that split, or a traverse's own frames as
    its ``test`` split (a model is scored on the frames a rover sees; a traverse has no train or val split)."""
    from ...dataset import SpiralsDataset, TraverseDataset

    if is_traverse(root):
        if split != "test":
            raise ValueError(f"{root}: a traverse is a test split only (all its frames); train on a spirals set "
                             "('warpsplat simulate --dataset spirals')")
        return [TraverseDataset(root)]
    return SpiralsDataset(root, split).sequences


def load_split(root, split: str, size: Optional[tuple[int, int]] = None, progress: bool = False,
               threads: int = LOAD_THREADS, depth: bool = False) -> SplitImages:
    """Every left image and label image of ``split`` (:func:`split_sequences`: of a spirals set, or a
    traverse as its test split) at ``root``, at ``size`` (W, H), decoded by ``threads`` threads (OpenCV
    releases the GIL); ``depth``: the depth and focal lengths too."""
    sequences = split_sequences(root, split)
    jobs = [(seq, j) for seq in sequences for j in range(len(seq))]
    if not jobs:
        raise ValueError(f"split {split!r} of {root} holds no frames")
    with ThreadPoolExecutor(max(1, threads)) as pool:
        pairs = list(tqdm(pool.map(lambda job: _read(*job, size, depth), jobs), total=len(jobs), desc=f"load {split}",
                          unit="frame", disable=not progress, leave=False))
    shapes = {tuple(p[0].shape) for p in pairs}
    if len(shapes) != 1:
        raise ValueError(f"split {split!r} of {root} mixes image sizes {sorted(shapes)}; pass a size")
    stacked = [torch.stack(column) for column in zip(*pairs)]
    return SplitImages(*stacked)
