"""OpenCV block-matching stereo: semi-global matching (``"sgbm"``) and plain block matching (``"bm"``),
both behind the same trust filters (:mod:`.stereo_filters`): uniqueness, speckle, left-right and
texture checks; pixels that fail any of them get no value (NaN)."""

from __future__ import annotations

import abc
import math
import threading

import cv2
import numpy as np
import torch

from ..constants import (
    BM_BLOCK_SIZE,
    SGBM_BLOCK_SIZE,
    SGBM_LR_MAX_DIFF,
    SGBM_MIN_DEPTH,
    SGBM_MIN_TEXTURE,
    SGBM_SPECKLE_RANGE,
    SGBM_SPECKLE_WINDOW,
    SGBM_UNIQUENESS_RATIO,
)
from ..frame import Frame
from .base import DepthEstimator, check_stereo_frame
from .stereo_filters import num_disparities_for, padded_disparity, trusted_disparity


class OpenCVStereoDepth(DepthEstimator):
    """An OpenCV matcher on the rectified pair ``(frame.rgb, frame.right)`` (grey); depth = fx B / disparity.

    A pixel gets no value (NaN) unless the matcher finds a unique match (``uniqueness_ratio``), it
    survives the speckle filter (blobs under ``speckle_window`` px whose disparity varies by more than
    ``speckle_range``), its left and right disparities agree within ``lr_max_diff`` px (the right
    disparity map is the matcher on the horizontally flipped, swapped pair), and its block has texture
    (left-image intensity std >= ``min_texture`` grey levels: in a flat patch any disparity matches).
    The disparity search covers depths from ``min_depth`` outward (``num_disparities = ceil16(fx B /
    min_depth)``) unless ``num_disparities`` is given; images are padded on the left by the search
    range so that no column is lost to the matcher's border. Subclasses build the matcher.
    """

    needs = ("right",)

    min_block_size = 1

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
    ):
        if not (math.isfinite(min_depth) and min_depth > 0):
            raise ValueError(f"min_depth must be a finite positive depth, got {min_depth}")
        if num_disparities is not None and (not isinstance(num_disparities, int) or num_disparities <= 0 or num_disparities % 16):
            raise ValueError(f"num_disparities must be a positive multiple of 16, got {num_disparities!r}")
        if not isinstance(block_size, int) or block_size < self.min_block_size or block_size % 2 == 0:
            raise ValueError(f"block_size must be an odd int >= {self.min_block_size}, got {block_size!r}")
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
        self._local = threading.local()  # each thread's matchers: an OpenCV matcher is not shared between threads

    def __getstate__(self) -> dict:  # a copy (pickle, deepcopy) makes its own matchers
        return {k: v for k, v in self.__dict__.items() if k != "_local"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._local = threading.local()

    @abc.abstractmethod
    def _create(self, num_disparities: int): ...

    def _matcher(self, num_disparities: int):
        """This thread's matcher for ``num_disparities`` (made on first use)."""
        matchers = self._local.__dict__.setdefault("matchers", {})
        if num_disparities not in matchers:
            matchers[num_disparities] = self._create(num_disparities)
        return matchers[num_disparities]

    def disparity(self, left: np.ndarray, right: np.ndarray, num_disparities: int) -> np.ndarray:
        """Raw matcher disparity of the left view (no left-right or texture check), NaN where none.
        # uint8 [H, W] x2 -> float32 [H, W]"""
        return padded_disparity(self._matcher(num_disparities).compute, left, right, num_disparities)

    def num_disparities_for(self, fx: float, baseline: float, width: int) -> int:
        """The disparity search range: ``fx B / min_depth`` rounded up to 16, at most the image width."""
        return num_disparities_for(fx, baseline, width, self.min_depth, self.num_disparities)

    def __call__(self, frame: Frame) -> torch.Tensor:
        check_stereo_frame(frame, f"{self.name.upper()} depth")
        fx = float(frame.K[0, 0])
        left = cv2.cvtColor(np.ascontiguousarray(frame.rgb.cpu().numpy()), cv2.COLOR_RGB2GRAY)
        right = cv2.cvtColor(np.ascontiguousarray(frame.right.cpu().numpy()), cv2.COLOR_RGB2GRAY)
        n = self.num_disparities_for(fx, frame.baseline, frame.width)
        d = trusted_disparity(self._matcher(n).compute, left, right, n, self.lr_max_diff, self.block_size,
                              self.min_texture)
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = (fx * frame.baseline / d).astype(np.float32)  # NaN stays NaN
        return torch.from_numpy(depth)


class SGBMDepth(OpenCVStereoDepth):
    """OpenCV StereoSGBM (3-way semi-global matching, P1 = 8 A, P2 = 32 A for a block of A pixels)
    with the trust filters of :class:`OpenCVStereoDepth`."""

    name = "sgbm"

    def __init__(self, *args, mode: int = cv2.STEREO_SGBM_MODE_SGBM_3WAY, **kwargs):
        super().__init__(*args, **kwargs)
        self.mode = mode

    def _create(self, num_disparities: int):
        area = self.block_size * self.block_size  # one grey channel
        return cv2.StereoSGBM_create(
            minDisparity=0, numDisparities=num_disparities, blockSize=self.block_size, P1=8 * area, P2=32 * area,
            disp12MaxDiff=-1,  # the left-right check is done on both full disparity maps
            uniquenessRatio=self.uniqueness_ratio, speckleWindowSize=self.speckle_window,
            speckleRange=self.speckle_range, mode=self.mode)


class BMDepth(OpenCVStereoDepth):
    """OpenCV StereoBM (local SAD block matching on x-Sobel prefiltered images, no smoothness term)
    with the trust filters of :class:`OpenCVStereoDepth`. Its own texture threshold is off: the shared
    texture filter does that job. BM needs blocks of at least 5 px; default ``BM_BLOCK_SIZE``."""

    name = "bm"
    min_block_size = 5

    def __init__(self, *args, block_size: int = BM_BLOCK_SIZE, **kwargs):
        super().__init__(*args, block_size=block_size, **kwargs)

    def _create(self, num_disparities: int):
        bm = cv2.StereoBM_create(numDisparities=num_disparities, blockSize=self.block_size)
        bm.setMinDisparity(0)
        bm.setTextureThreshold(0)
        bm.setUniquenessRatio(self.uniqueness_ratio)
        bm.setSpeckleWindowSize(self.speckle_window)
        bm.setSpeckleRange(self.speckle_range)
        bm.setDisp12MaxDiff(-1)
        return bm
