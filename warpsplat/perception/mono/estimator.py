"""``"mono:<name>"``: a monocular depth network scaled to metres by the sparse scale fit."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import cv2
import numpy as np
import torch

from ...constants import DEPTH_EVAL_MAX_RANGE, MONO_MIN_DEPTH, MONO_SHIPPED
from ...frame import Frame
from ..base import DepthEstimator, check_frame
from ..model_dir import packaged_model
from .adapter import TransformersDepthModel
from .scale_fit import ScaleFit, fit_scale_offset, match_keypoints, min_samples, triangulate

SHIPPED = MONO_SHIPPED  # short names of the shipped monocular models


def resolve_model(model) -> Path:
    """A shipped model's short name (``"small"``) or a folder path -> the model folder."""
    if isinstance(model, str) and model in SHIPPED:
        return packaged_model(SHIPPED[model])
    if not isinstance(model, (str, Path)) or not str(model):
        raise ValueError(f"model must be one of {sorted(SHIPPED)} or a model folder, got {model!r}")
    return Path(model)


class MonoDepth(DepthEstimator):
    """Monocular network output ``D`` turned metric by ``theta D + gamma`` fitted per frame.

    The fit's samples are ORB keypoints matched between the previous frame of the same sequence (the
    frame with index one less, seen just before) and this one, triangulated with both known poses,
    kept where the depth in this frame lies in ``[min_depth, max_depth]``; RANSAC
    (:func:`.scale_fit.fit_scale_offset`) in the network's output space (inverse depth ``1 / D_s`` for
    Depth Anything and DPT, depth for GLPN). The frame's depth is ``theta D + gamma`` (inverted for
    inverse models), NaN where that is not positive. The first frame of a sequence has no previous
    frame, and a fit with too few inliers fails: then the whole depth is NaN and a warning says why
    (:attr:`last_fit` keeps the fit). The network runs only on frames with enough triangulated
    keypoints for a fit (the fit needs this frame's output only, at its keypoints). ``model``: ``"small"`` (the shipped model, trained from scratch
    on warpsplat's synthetic spirals data) or a folder with a transformers depth model.
    """

    name = "mono"

    def __init__(self, model="small", device=None, min_depth: float = MONO_MIN_DEPTH,
                 max_depth: float = DEPTH_EVAL_MAX_RANGE, input_height: int | None = None):
        if not (math.isfinite(min_depth) and math.isfinite(max_depth) and 0 < min_depth < max_depth):
            raise ValueError(f"min_depth and max_depth must satisfy 0 < min_depth < max_depth, got {min_depth}, {max_depth}")
        self.device = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
        self.model_dir = resolve_model(model)
        self.net = TransformersDepthModel(self.model_dir, self.device, input_height)
        self.min_depth, self.max_depth = float(min_depth), float(max_depth)
        self.name = f"mono:{model}"
        self._previous = None  # (index, grey image, c2w, K) of the last frame seen
        self.last_fit: ScaleFit | None = None

    def num_parameters(self) -> int:
        return self.net.num_parameters()

    def reset(self) -> None:
        """Forget the previous frame (a new sequence starts)."""
        self._previous = None

    def sparse_depth(self, frame: Frame, gray: np.ndarray):
        """Triangulated keypoints of this frame: pixel (u, v) integer positions and z-depths.  # [M, 2], [M]"""
        prev = self._previous
        if prev is None or prev[0] != frame.index - 1 or prev[1].shape != gray.shape:
            return np.zeros((0, 2), np.int64), np.zeros(0)
        p0, p1 = match_keypoints(prev[1], gray)
        z, ok = triangulate(p0, p1, frame.K, prev[2], frame.c2w)
        with np.errstate(invalid="ignore"):
            ok &= (z >= self.min_depth) & (z <= self.max_depth)
        uv = np.floor(p1[ok]).astype(np.int64)
        uv[:, 0] = uv[:, 0].clip(0, frame.width - 1)
        uv[:, 1] = uv[:, 1].clip(0, frame.height - 1)
        return uv, z[ok]

    def __call__(self, frame: Frame) -> torch.Tensor:
        check_frame(frame)
        gray = cv2.cvtColor(np.ascontiguousarray(frame.rgb.cpu().numpy()), cv2.COLOR_RGB2GRAY)
        first = self._previous is None or self._previous[0] != frame.index - 1
        uv, z = self.sparse_depth(frame, gray)
        self._previous = (frame.index, gray, frame.c2w.detach().cpu(), frame.K.detach().cpu())
        nan = torch.full((frame.height, frame.width), float("nan"))
        if first:
            fit = ScaleFit(math.nan, math.nan, 0, 0, "no previous frame of this sequence to triangulate with")
        elif len(z) < min_samples():  # no fit possible: the network's output would be thrown away
            fit = ScaleFit(math.nan, math.nan, 0, len(z), f"only {len(z)} triangulated keypoints (need {min_samples()})")
        else:
            rel = self.net(frame.rgb).cpu()  # [H, W]
            d = rel[uv[:, 1], uv[:, 0]].double().numpy()
            fit = fit_scale_offset(d, 1.0 / z if self.net.inverse else z)
        self.last_fit = fit
        if not fit.ok:
            warnings.warn(f"frame {frame.index}: monocular scale fit failed ({fit.reason}); depth is NaN",
                          RuntimeWarning, stacklevel=2)
            return nan
        y = fit.theta * rel.double() + fit.gamma
        depth = (1.0 / y) if self.net.inverse else y
        return torch.where(y > 0, depth, torch.nan).to(torch.float32)
