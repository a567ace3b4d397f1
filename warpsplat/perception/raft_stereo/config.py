"""RAFT-Stereo settings (names as the reference implementation's command-line ``args``)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

NORMS = ("group", "batch", "instance", "none")


@dataclass(frozen=True)
class RaftStereoConfig:
    """Architecture of a :class:`~.model.RAFTStereo`.

    ``hidden_dims`` are the GRU state widths, ordered as the reference orders them: ``[1/32, 1/16,
    1/8]`` of the first GRU level's resolution (all equal in every published model); the context
    features have the same widths. ``n_downsample`` sets the resolution of the disparity field (1 /
    2^n of the image), ``n_gru_layers`` how many GRU resolutions run (1-3), ``shared_backbone`` uses one
    encoder for context and matching features (the reference's realtime model). ``corr_levels`` x
    ``(2 corr_radius + 1)`` correlation values are looked up per pixel and iteration.
    """

    hidden_dims: tuple = (96, 96, 96)
    n_downsample: int = 3
    n_gru_layers: int = 2
    shared_backbone: bool = True
    context_norm: str = "batch"
    corr_levels: int = 4
    corr_radius: int = 4
    slow_fast_gru: bool = False
    train_iters: int = 12
    valid_iters: int = 7

    def __post_init__(self):
        dims = tuple(int(d) for d in self.hidden_dims)
        if len(dims) != 3 or min(dims) < 8:
            raise ValueError(f"hidden_dims must be three widths >= 8, got {self.hidden_dims!r}")
        object.__setattr__(self, "hidden_dims", dims)
        if self.n_downsample not in (1, 2, 3):
            raise ValueError(f"n_downsample must be 1, 2 or 3, got {self.n_downsample!r}")
        if self.n_gru_layers not in (1, 2, 3):
            raise ValueError(f"n_gru_layers must be 1, 2 or 3, got {self.n_gru_layers!r}")
        if self.context_norm not in NORMS:
            raise ValueError(f"context_norm must be one of {NORMS}, got {self.context_norm!r}")
        for name in ("corr_levels", "corr_radius", "train_iters", "valid_iters"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(f"{name} must be a positive int, got {getattr(self, name)!r}")

    @property
    def factor(self) -> int:
        """Image pixels per disparity-field pixel."""
        return 2 ** self.n_downsample

    @property
    def pad_multiple(self) -> int:
        """Image sides are padded to a multiple of this (every GRU level halves the field once more)."""
        return 2 ** (self.n_downsample + self.n_gru_layers - 1)

    def as_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> "RaftStereoConfig":
        if not isinstance(d, dict):
            raise TypeError(f"config must be a dict, got {type(d).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"config has unknown keys {sorted(unknown)}")
        return cls(**{k: tuple(v) if k == "hidden_dims" else v for k, v in d.items()})


# The reference's published settings (its README): default model and the realtime model.
REFERENCE = RaftStereoConfig(hidden_dims=(128, 128, 128), n_downsample=2, n_gru_layers=3, shared_backbone=False,
                             context_norm="batch", slow_fast_gru=False, train_iters=22, valid_iters=32)
REFERENCE_REALTIME = RaftStereoConfig(hidden_dims=(128, 128, 128), n_downsample=3, n_gru_layers=2,
                                      shared_backbone=True, slow_fast_gru=True, valid_iters=7)
# warpsplat's default (and the shipped model), the reference's realtime layout with narrower GRUs: 6.5 M
# parameters (13 MB in fp16), fields at 1/8 (the full-resolution encoder stage runs at 1/2), 2 GRU levels, 7 iterations
SMALL = RaftStereoConfig()
FAST = RaftStereoConfig(hidden_dims=(48, 48, 48), n_downsample=3, n_gru_layers=2, train_iters=8,
                        valid_iters=6)  # fields at 1/8: for CPU training
TINY = RaftStereoConfig(hidden_dims=(16, 16, 16), n_downsample=2, n_gru_layers=2, corr_levels=2, corr_radius=2,
                        train_iters=4, valid_iters=4)  # tests
PRESETS = {"reference": REFERENCE, "realtime": REFERENCE_REALTIME, "small": SMALL, "fast": FAST, "tiny": TINY}
