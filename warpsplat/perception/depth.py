"""Depth sources of the mapping front-end: ``estimator(frame) -> depth [H, W]`` float32 metres, NaN where unsure.

- :class:`GroundTruthDepth` (``"gt"``): the frame's own depth, with 0 / inf / NaN turned into NaN.
- :class:`SGBMDepth` (``"sgbm"``): OpenCV semi-global matching on the rectified stereo pair, kept only
  where it is trustworthy (left-right consistency, uniqueness, speckle and texture filters).

Learned and monocular estimators plug in behind the same interface; :func:`make_depth_estimator`
builds one by name (the CLI's ``--depth`` choices).
"""

from __future__ import annotations

import abc
import math

import cv2
import numpy as np
import torch

from ..constants import (
    SGBM_BLOCK_SIZE,
    SGBM_LR_MAX_DIFF,
    SGBM_MIN_DEPTH,
    SGBM_MIN_TEXTURE,
    SGBM_SPECKLE_RANGE,
    SGBM_SPECKLE_WINDOW,
    SGBM_UNIQUENESS_RATIO,
)
from ..frame import Frame


class DepthEstimator(abc.ABC):
    """Metric z-depth of a frame's left camera: ``__call__(frame) -> [H, W] float32 m, NaN where unsure``."""

    name: str = ""

    @abc.abstractmethod
    def __call__(self, frame: Frame) -> torch.Tensor: ...


def _check_frame(frame) -> Frame:
    if not isinstance(frame, Frame):
        raise TypeError(f"frame must be a warpsplat.frame.Frame, got {type(frame).__name__}")
    return frame


class GroundTruthDepth(DepthEstimator):
    """The frame's ground-truth depth (``frame.depth``); "no value" (0, inf, NaN, negative) becomes NaN."""

    name = "gt"

    def __call__(self, frame: Frame) -> torch.Tensor:
        _check_frame(frame)
        if frame.depth is None:
            raise ValueError(f"frame {frame.index}: depth is None (the 'gt' depth source needs ground-truth depth)")
        if tuple(frame.depth.shape) != (frame.height, frame.width):
            raise ValueError(f"frame {frame.index}: depth must have shape {(frame.height, frame.width)}, got {tuple(frame.depth.shape)}")
        d = frame.depth.to(torch.float32)
        return torch.where(torch.isfinite(d) & (d > 0), d, torch.full_like(d, float("nan")))


def left_right_consistent(d_left: np.ndarray, d_right: np.ndarray, max_diff: float) -> np.ndarray:
    """Pixels of the left view whose match in the right view points back to them.  # [H, W] x2 -> [H, W] bool

    ``d_left[v, u]`` maps left pixel ``u`` to right pixel ``u - d``; ``d_right[v, u']`` maps right pixel
    ``u'`` to left pixel ``u' + d'`` (NaN = no disparity). Consistent where both exist, the match lies
    in the image and ``|d_left - d_right[v, round(u - d_left)]| <= max_diff``.
    """
    H, W = d_left.shape
    u = np.arange(W, dtype=np.float32)[None, :]
    ur = np.rint(u - np.nan_to_num(d_left, nan=-1.0e6))  # a NaN disparity lands outside the image
    inside = np.isfinite(d_left) & (ur >= 0) & (ur < W)
    rows = np.broadcast_to(np.arange(H)[:, None], (H, W))
    d_back = d_right[rows, np.clip(ur, 0, W - 1).astype(np.int64)]
    with np.errstate(invalid="ignore"):
        return inside & (np.abs(d_left - d_back) <= max_diff)


def textured(gray: np.ndarray, window: int, min_std: float) -> np.ndarray:
    """Pixels whose ``window x window`` neighbourhood has an intensity std of at least ``min_std``.  # [H, W]"""
    g = gray.astype(np.float32)
    mean = cv2.boxFilter(g, -1, (window, window), borderType=cv2.BORDER_REFLECT)
    mean_sq = cv2.boxFilter(g * g, -1, (window, window), borderType=cv2.BORDER_REFLECT)
    return np.sqrt(np.maximum(mean_sq - mean * mean, 0.0)) >= min_std


class SGBMDepth(DepthEstimator):
    """OpenCV StereoSGBM on the rectified pair ``(frame.rgb, frame.right)``; depth = fx * baseline / disparity.

    A pixel gets no value (NaN) unless SGBM finds a unique match (``uniqueness_ratio``), it survives
    the speckle filter (blobs under ``speckle_window`` px whose disparity varies by more than
    ``speckle_range``), its left and right disparities agree within ``lr_max_diff`` px (the right
    disparity map is SGBM on the horizontally flipped, swapped pair), and its block has texture
    (left-image intensity std >= ``min_texture`` grey levels: in a flat patch any disparity matches and
    SGBM's value is only smoothness propagated from elsewhere). The disparity search covers depths from
    ``min_depth`` outward (``num_disparities = ceil16(fx B / min_depth)``) unless ``num_disparities``
    is given; images are padded on the left by the search range so no column is lost to SGBM's border.
    """

    name = "sgbm"

    def __init__(
        self,
        min_depth: float = SGBM_MIN_DEPTH,
        num_disparities: int | None = None,
        block_size: int = SGBM_BLOCK_SIZE,
        uniqueness_ratio: int = SGBM_UNIQUENESS_RATIO,
        speckle_window: int = SGBM_SPECKLE_WINDOW,
        speckle_range: int = SGBM_SPECKLE_RANGE,
        lr_max_diff: float = SGBM_LR_MAX_DIFF,
        min_texture: float = SGBM_MIN_TEXTURE,
        mode: int = cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    ):
        if not (math.isfinite(min_depth) and min_depth > 0):
            raise ValueError(f"min_depth must be a finite positive depth, got {min_depth}")
        if num_disparities is not None and (not isinstance(num_disparities, int) or num_disparities <= 0 or num_disparities % 16):
            raise ValueError(f"num_disparities must be a positive multiple of 16, got {num_disparities!r}")
        if not isinstance(block_size, int) or block_size < 1 or block_size % 2 == 0:
            raise ValueError(f"block_size must be an odd positive int, got {block_size!r}")
        if not (lr_max_diff >= 0):
            raise ValueError(f"lr_max_diff must be >= 0, got {lr_max_diff}")
        self.min_depth = float(min_depth)
        self.num_disparities = num_disparities
        self.block_size = block_size
        self.uniqueness_ratio = int(uniqueness_ratio)
        self.speckle_window = int(speckle_window)
        self.speckle_range = int(speckle_range)
        self.lr_max_diff = float(lr_max_diff)
        self.min_texture = float(min_texture)
        self.mode = mode
        self._matchers: dict[int, cv2.StereoSGBM] = {}

    def _matcher(self, num_disparities: int) -> cv2.StereoSGBM:
        if num_disparities not in self._matchers:
            area = self.block_size * self.block_size  # one grey channel
            self._matchers[num_disparities] = cv2.StereoSGBM_create(
                minDisparity=0,
                numDisparities=num_disparities,
                blockSize=self.block_size,
                P1=8 * area,
                P2=32 * area,
                disp12MaxDiff=-1,  # the left-right check is done here, on both full disparity maps
                uniquenessRatio=self.uniqueness_ratio,
                speckleWindowSize=self.speckle_window,
                speckleRange=self.speckle_range,
                mode=self.mode,
            )
        return self._matchers[num_disparities]

    def disparity(self, left: np.ndarray, right: np.ndarray, num_disparities: int) -> np.ndarray:
        """SGBM disparity of the left view, NaN where SGBM gives none.  # uint8 [H, W] x2 -> float32 [H, W]"""
        pad = num_disparities
        left = cv2.copyMakeBorder(left, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
        right = cv2.copyMakeBorder(right, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
        d = self._matcher(num_disparities).compute(left, right)[:, pad:].astype(np.float32) / 16.0
        d[d <= 0] = np.nan  # SGBM marks "none" with (minDisparity - 1); 0 would be infinitely far
        return d

    def num_disparities_for(self, fx: float, baseline: float, width: int) -> int:
        """The disparity search range: ``fx B / min_depth`` rounded up to 16, at most the image width."""
        if self.num_disparities is not None:
            return self.num_disparities
        needed = min(fx * baseline / self.min_depth, width)
        return max(16, 16 * math.ceil(needed / 16))

    def __call__(self, frame: Frame) -> torch.Tensor:
        _check_frame(frame)
        H, W = frame.height, frame.width
        if frame.right is None:
            raise ValueError(f"frame {frame.index}: right is None (SGBM depth needs the rectified right image)")
        if tuple(frame.right.shape) != (H, W, 3) or frame.right.dtype != torch.uint8:
            raise ValueError(f"frame {frame.index}: right must be uint8 of shape {(H, W, 3)}, got {frame.right.dtype} {tuple(frame.right.shape)}")
        if frame.baseline is None or not (math.isfinite(frame.baseline) and frame.baseline > 0):
            raise ValueError(f"frame {frame.index}: baseline must be a positive number of metres, got {frame.baseline!r}")
        fx = float(frame.K[0, 0])
        left = cv2.cvtColor(np.ascontiguousarray(frame.rgb.cpu().numpy()), cv2.COLOR_RGB2GRAY)
        right = cv2.cvtColor(np.ascontiguousarray(frame.right.cpu().numpy()), cv2.COLOR_RGB2GRAY)
        n = self.num_disparities_for(fx, frame.baseline, W)
        d_left = self.disparity(left, right, n)
        d_right = self.disparity(right[:, ::-1].copy(), left[:, ::-1].copy(), n)[:, ::-1]
        keep = left_right_consistent(d_left, d_right, self.lr_max_diff)
        if self.min_texture > 0:
            keep &= textured(left, self.block_size, self.min_texture)
        depth = np.full((H, W), np.nan, dtype=np.float32)
        depth[keep] = fx * frame.baseline / d_left[keep]
        return torch.from_numpy(depth)


DEPTH_ESTIMATORS: dict[str, type[DepthEstimator]] = {cls.name: cls for cls in (GroundTruthDepth, SGBMDepth)}


def make_depth_estimator(name: str, **options) -> DepthEstimator:
    """The depth estimator called ``name`` (one of :data:`DEPTH_ESTIMATORS`), built with ``options``."""
    if name not in DEPTH_ESTIMATORS:
        raise ValueError(f"name must be one of {sorted(DEPTH_ESTIMATORS)}, got {name!r}")
    return DEPTH_ESTIMATORS[name](**options)
