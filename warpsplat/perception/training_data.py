"""Training pairs for the learned depth models, read from simulator data sets (spirals sets and
traverses): random crops of (left, right, depth) with the frame's fx and baseline."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from ..dataset import FORMAT, META_FILE, SPIRALS_FORMAT, SpiralsDataset, TraverseDataset


def _format(folder: Path):
    try:
        return json.loads((folder / META_FILE).read_text()).get("format")
    except (OSError, ValueError):
        return None


def open_sequences(roots, split: str) -> list[TraverseDataset]:
    """Every sequence of ``split`` under ``roots``: a spirals set gives its scenes of that split, a
    traverse counts as ``train`` data; a folder of such data sets (one level down) is searched too."""
    if isinstance(roots, (str, Path)):
        roots = [roots]
    seqs = []
    for root in map(Path, roots):
        if not root.is_dir():
            raise FileNotFoundError(f"data {root} is not a folder")
        found = [root] if (root / META_FILE).is_file() else sorted(p for p in root.iterdir() if (p / META_FILE).is_file())
        if not found:
            raise ValueError(f"data {root} holds no data set ({META_FILE} in it or in its sub-folders)")
        for folder in found:
            fmt = _format(folder)
            if fmt == SPIRALS_FORMAT:
                seqs += SpiralsDataset(folder, split).sequences
            elif fmt == FORMAT and split == "train":
                seqs.append(TraverseDataset(folder))
    return seqs


class CropPairs(torch.utils.data.Dataset):
    """Random ``crop = (h, w)`` crops (the whole frame if smaller) of every frame of ``sequences``.

    Item: ``left, right`` uint8 ``[3, h, w]``, ``depth`` float32 ``[h, w]`` (inf: sky), ``fx``, ``baseline``.
    ``seed`` and the item index fix the crop, so a resumed run sees the same crops."""

    def __init__(self, sequences: list, crop: tuple | None, seed: int = 0):
        if not sequences:
            raise ValueError("sequences is empty: no frames to train on")
        self.items = [(s, i) for s in sequences for i in range(len(s))]
        self.crop, self.seed = crop, seed

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, k: int) -> dict:
        seq, i = self.items[k % len(self.items)]
        left, right, depth = seq.rgb(i).numpy(), seq.rgb(i, "right").numpy(), seq.depth(i).numpy()
        H, W = depth.shape
        if self.crop is not None:
            h, w = min(self.crop[0], H), min(self.crop[1], W)
            rng = np.random.default_rng([self.seed, k])
            y, x = int(rng.integers(0, H - h + 1)), int(rng.integers(0, W - w + 1))
            left, right, depth = (a[y:y + h, x:x + w] for a in (left, right, depth))
        t = lambda a: torch.from_numpy(np.ascontiguousarray(a)).permute(2, 0, 1)  # noqa: E731
        return {"left": t(left), "right": t(right), "depth": torch.from_numpy(np.ascontiguousarray(depth)),
                "fx": torch.tensor(float(seq.K[0, 0])), "baseline": torch.tensor(float(seq.baseline))}


def photometric(images: torch.Tensor, generator: torch.Generator, strength: float = 0.2) -> torch.Tensor:
    """kornia colour jitter (brightness, contrast, saturation, gamma) and sensor noise, each image of
    the batch on its own (left and right differ, as the reference's asymmetric augmentation).
    # [B, 3, H, W] 0..255 float -> same"""
    import kornia.augmentation as K

    x = images / 255.0
    seed = int(torch.randint(0, 2**31 - 1, (1,), generator=generator))
    with torch.random.fork_rng(devices=[x.device] if x.is_cuda else []):
        torch.manual_seed(seed)
        x = K.ColorJiggle(brightness=strength, contrast=strength, saturation=strength, p=1.0)(x)
        x = K.RandomGamma(gamma=(1 - strength, 1 + strength), p=1.0)(x)
        x = x + torch.randn_like(x) * strength * 0.05
    return x.clamp(0, 1) * 255.0
