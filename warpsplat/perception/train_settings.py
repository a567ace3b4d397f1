"""The settings of the learned depth models' training loop (:mod:`.depth_training`), apart from the loop, so
that the command line shows their defaults without torch."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass


@dataclass(frozen=True)
class TrainSettings:
    steps: int = 20000
    batch_size: int = 8
    lr: float = 2e-4  # peak of the one-cycle schedule
    weight_decay: float = 1e-5
    crop: tuple = (256, 512)  # (h, w) of the random training crops
    max_minutes: float = 7.0  # stop (resumably) after this much wall time in one call
    checkpoint_every: int = 500
    seed: int = 0
    num_workers: int = 4
    amp: bool = True  # fp16 autocast on CUDA

    def __post_init__(self):
        for name in ("steps", "batch_size", "checkpoint_every"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(f"{name} must be a positive int, got {getattr(self, name)!r}")
        if not (self.lr > 0 and self.max_minutes > 0 and self.weight_decay >= 0):
            raise ValueError("lr and max_minutes must be positive, weight_decay >= 0")
        if self.crop is not None and (len(self.crop) != 2 or min(self.crop) < 8):
            raise ValueError(f"crop must be (h, w) of at least 8 px, got {self.crop!r}")

    def as_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}
