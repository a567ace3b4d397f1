"""The depth-estimator interface and the input checks every estimator shares."""

from __future__ import annotations

import abc
import math

import torch

from ..constants import STEREO_DISPARITY_SIGMA
from ..frame import Frame


class DepthEstimator(abc.ABC):
    """Metric z-depth of a frame's left camera: ``__call__(frame) -> [H, W] float32 m, NaN where unsure``."""

    name: str = ""
    needs: tuple = ()  # the frame parts besides rgb it reads ("right", "depth"): data sets must hold them
    # the noise model the mapper's seed fusion gives this source's depth: a stereo match's disparity
    # error (px), its depth error sigma_d z^2 / (f b); 0: exact depth (ground truth)
    disparity_sigma: float = STEREO_DISPARITY_SIGMA

    @abc.abstractmethod
    def __call__(self, frame: Frame) -> torch.Tensor: ...

    def num_parameters(self) -> int:
        """Learned parameters of the estimator (0 for classical methods)."""
        return 0


def check_frame(frame) -> Frame:
    """``frame`` if it is a :class:`Frame` whose ``rgb`` is a colour image ``[H, W, 3]`` uint8."""
    if not isinstance(frame, Frame):
        raise TypeError(f"frame must be a warpsplat.frame.Frame, got {type(frame).__name__}")
    rgb = frame.rgb
    if not isinstance(rgb, torch.Tensor) or rgb.dim() != 3 or rgb.shape[2] != 3 or rgb.dtype != torch.uint8:
        got = f"{rgb.dtype} {tuple(rgb.shape)}" if isinstance(rgb, torch.Tensor) else type(rgb).__name__
        raise ValueError(f"frame {frame.index}: rgb must be a uint8 colour image [H, W, 3], got {got}")
    return frame


def check_stereo_frame(frame, what: str) -> Frame:
    """``frame`` if it also has a rectified right image of the left's size and a positive baseline."""
    check_frame(frame)
    H, W = frame.height, frame.width
    if frame.right is None:
        raise ValueError(f"frame {frame.index}: right is None ({what} needs the rectified right image)")
    r = frame.right
    if not isinstance(r, torch.Tensor) or tuple(r.shape) != (H, W, 3) or r.dtype != torch.uint8:
        got = f"{r.dtype} {tuple(r.shape)}" if isinstance(r, torch.Tensor) else type(r).__name__
        raise ValueError(f"frame {frame.index}: right must be uint8 of shape {(H, W, 3)}, got {got}")
    if frame.baseline is None or not (math.isfinite(frame.baseline) and frame.baseline > 0):
        raise ValueError(f"frame {frame.index}: baseline must be a positive number of metres, got {frame.baseline!r}")
    fx = float(frame.K[0, 0])
    if not (math.isfinite(fx) and fx > 0):
        raise ValueError(f"frame {frame.index}: K[0, 0] (fx) must be positive, got {fx}")
    return frame


def depth_from_disparity(disparity: torch.Tensor, fx: float, baseline: float) -> torch.Tensor:
    """z = fx B / d where d > 0, NaN elsewhere (NaN stays NaN).  # [H, W] px -> [H, W] float32 m"""
    d = disparity.to(torch.float32)
    return torch.where(d > 0, (fx * baseline) / d.clamp_min(1e-6), torch.full_like(d, float("nan")))
