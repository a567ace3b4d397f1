"""Depth metrics up to a maximum range, accumulated over the frames of a traverse, and an FPS timer.

Definitions (``p`` the predicted depth, ``g`` the ground truth, both metric z-depth in metres):

- A ground-truth pixel is *valid* when ``g`` is finite, ``g > 0`` and ``g <= max_range``.
- A prediction *has a value* when ``p`` is finite and ``p > 0`` (NaN, inf and 0 mean "no value").
- A pixel is *scored* when its ground truth is valid and the prediction has a value. Over the S
  scored pixels (pooled over all frames given to the accumulator, each pixel weighing the same):

  * ``mae``      = (1/S) sum |p - g|                          [m]
  * ``abs_rel``  = (1/S) sum |p - g| / g
  * ``delta1``   = (1/S) #{ max(p/g, g/p) < 1.25 }             (fraction in [0, 1])
  * ``coverage`` = S / #{valid ground-truth pixels}           (fraction in [0, 1])

  Coverage keeps sparse methods honest: a method that only answers where it is sure looks good on
  MAE. A prediction beyond ``max_range`` is still scored (only the ground truth is range-gated).
  With no scored pixel the error metrics are NaN; with no valid ground truth coverage is NaN too.
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch

from ..constants import DEPTH_DELTA_THRESHOLD, DEPTH_EVAL_MAX_RANGE


@dataclass(frozen=True)
class DepthScores:
    """Depth metrics of one frame or a whole traverse (see the module docstring)."""

    mae: float  # m
    abs_rel: float
    delta1: float  # fraction of scored pixels with max(p/g, g/p) < 1.25
    coverage: float  # fraction of valid ground-truth pixels that the prediction gives a value
    n_scored: int
    n_valid_gt: int

    def as_dict(self) -> dict:
        return asdict(self)


def _as_depth_tensor(x, name: str) -> torch.Tensor:
    if isinstance(x, np.ndarray):
        x = torch.from_numpy(x)
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor or numpy.ndarray, got {type(x).__name__}")
    if not (x.dtype.is_floating_point or x.dtype in (torch.int32, torch.int64, torch.int16, torch.uint8)):
        raise TypeError(f"{name} must hold real numbers, got {x.dtype}")
    return x.to(torch.float64)


class DepthAccumulator:
    """Sums the depth errors of many frames; :meth:`compute` gives the pooled :class:`DepthScores`.

    ``update(pred, gt)`` takes tensors or arrays of the same shape (``[H, W]`` or a batch
    ``[B, H, W]``), on any device.
    """

    def __init__(self, max_range: float = DEPTH_EVAL_MAX_RANGE, delta_threshold: float = DEPTH_DELTA_THRESHOLD):
        if not (math.isfinite(max_range) and max_range > 0):
            raise ValueError(f"max_range must be a finite positive number, got {max_range}")
        if not (math.isfinite(delta_threshold) and delta_threshold > 1):
            raise ValueError(f"delta_threshold must be a finite number above 1, got {delta_threshold}")
        self.max_range = float(max_range)
        self.delta_threshold = float(delta_threshold)
        self.reset()

    def reset(self) -> None:
        self._sum_abs = 0.0
        self._sum_rel = 0.0
        self._n_delta = 0
        self._n_scored = 0
        self._n_valid_gt = 0

    def update(self, pred, gt) -> None:
        """Add one frame (or a batch of frames).  # pred, gt: [..., H, W] metres"""
        p = _as_depth_tensor(pred, "pred")
        g = _as_depth_tensor(gt, "gt")
        if p.shape != g.shape:
            raise ValueError(f"pred and gt must have the same shape, got pred {tuple(p.shape)} and gt {tuple(g.shape)}")
        if p.dim() < 2:
            raise ValueError(f"pred must be an image [H, W] or a batch [B, H, W], got shape {tuple(p.shape)}")
        p = p.to(g.device)
        valid_gt = torch.isfinite(g) & (g > 0) & (g <= self.max_range)
        scored = valid_gt & torch.isfinite(p) & (p > 0)
        ps, gs = p[scored], g[scored]
        abs_err = (ps - gs).abs()
        ratio = torch.maximum(ps / gs, gs / ps)
        self._sum_abs += float(abs_err.sum())
        self._sum_rel += float((abs_err / gs).sum())
        self._n_delta += int((ratio < self.delta_threshold).sum())
        self._n_scored += int(scored.sum())
        self._n_valid_gt += int(valid_gt.sum())

    def compute(self) -> DepthScores:
        n = self._n_scored
        nan = float("nan")
        return DepthScores(
            mae=self._sum_abs / n if n else nan,
            abs_rel=self._sum_rel / n if n else nan,
            delta1=self._n_delta / n if n else nan,
            coverage=n / self._n_valid_gt if self._n_valid_gt else nan,
            n_scored=n,
            n_valid_gt=self._n_valid_gt,
        )


def depth_scores(pred, gt, max_range: float = DEPTH_EVAL_MAX_RANGE) -> DepthScores:
    """Depth metrics of a single frame (or batch).  # pred, gt: [..., H, W] metres"""
    acc = DepthAccumulator(max_range)
    acc.update(pred, gt)
    return acc.compute()


class FpsTimer:
    """Frames per second of a repeated job, from the wall time spent inside :meth:`measure`.

    ``with timer.measure(n_frames=1): ...`` times one step; on CUDA pass ``device`` so that queued
    kernels are finished (``torch.cuda.synchronize``) before the clock is read on both sides.
    """

    def __init__(self, device: torch.device | str | None = None):
        self.device = torch.device(device) if device is not None else None
        self.seconds = 0.0
        self.frames = 0

    def _sync(self) -> None:
        if self.device is not None and self.device.type == "cuda":
            torch.cuda.synchronize(self.device)

    @contextlib.contextmanager
    def measure(self, n_frames: int = 1):
        if not isinstance(n_frames, int) or n_frames < 0:
            raise ValueError(f"n_frames must be a non-negative int, got {n_frames!r}")
        self._sync()
        start = time.perf_counter()
        try:
            yield self
        finally:
            self._sync()
            self.seconds += time.perf_counter() - start
            self.frames += n_frames

    @property
    def fps(self) -> float:
        """Frames per second so far (NaN before any time was measured)."""
        return self.frames / self.seconds if self.seconds > 0 else float("nan")
