"""Depth sources of the mapping front-end: ``estimator(frame) -> depth [H, W]`` float32 metres, NaN where unsure.

- :class:`GroundTruthDepth` (``"gt"``): the frame's own depth, with 0 / inf / NaN turned into NaN.
- :class:`~.block_matching.SGBMDepth` (``"sgbm"``) and :class:`~.block_matching.BMDepth` (``"bm"``):
  OpenCV semi-global / block matching on the rectified stereo pair, kept only where trustworthy
  (left-right consistency, uniqueness, speckle and texture filters, :mod:`.stereo_filters`).
- :class:`~.raft_stereo.estimator.RaftStereoDepth` (``"raft"``, or ``"raft:MODEL_DIR"``): a trained
  RAFT-Stereo network with a left-right check.
- :class:`~.mono.estimator.MonoDepth` (``"mono:NAME"``, ``NAME`` = ``small`` or a transformers model
  folder): a monocular network made metric by the sparse scale fit on triangulated keypoints.

:func:`make_depth_estimator` builds one by name (the CLI's ``--depth`` values, checked by
:func:`depth_source`). :data:`DEPTH_ESTIMATORS` holds the names that need no argument.
"""

from __future__ import annotations

import torch

from ..frame import Frame
from .base import DepthEstimator, check_frame
from .block_matching import BMDepth, SGBMDepth
from .source_names import depth_source, depth_source_names  # noqa: F401  (the names' checks, re-exported)
from .stereo_filters import left_right_consistent, textured  # noqa: F401  (re-exported)

_check_frame = check_frame  # older name


class GroundTruthDepth(DepthEstimator):
    """The frame's ground-truth depth (``frame.depth``); "no value" (0, inf, NaN, negative) becomes NaN."""

    name = "gt"
    needs = ("depth",)
    disparity_sigma = 0.0  # exact

    def __call__(self, frame: Frame) -> torch.Tensor:
        _check_frame(frame)
        if frame.depth is None:
            raise ValueError(f"frame {frame.index}: depth is None (the 'gt' depth source needs ground-truth depth)")
        if tuple(frame.depth.shape) != (frame.height, frame.width):
            raise ValueError(f"frame {frame.index}: depth must have shape {(frame.height, frame.width)}, got {tuple(frame.depth.shape)}")
        d = frame.depth.to(torch.float32)
        return torch.where(torch.isfinite(d) & (d > 0), d, torch.full_like(d, float("nan")))


def _raft(model_dir=None, **options):
    from .raft_stereo.estimator import RaftStereoDepth

    return RaftStereoDepth(model_dir=model_dir, **options)


def _mono(model="small", **options):
    from .mono.estimator import MonoDepth

    return MonoDepth(model=model, **options)


_raft.name, _mono.name = "raft", "mono"
_raft.disparity_sigma = _mono.disparity_sigma = DepthEstimator.disparity_sigma  # not measured yet: stereo's

DEPTH_ESTIMATORS: dict = {e.name: e for e in (GroundTruthDepth, SGBMDepth, BMDepth, _raft)}
# sources written "kind:argument": the argument is the model (folder, or a shipped model's short name)
PARAMETRIC_ESTIMATORS: dict = {"raft": _raft, "mono": _mono}


def source_disparity_sigma(name: str) -> float:
    """The disparity noise (px; 0: exact) of the depth source ``name``'s noise model, without building it."""
    depth_source(name)
    kind, sep, _ = name.partition(":")
    return float((PARAMETRIC_ESTIMATORS[kind] if sep else DEPTH_ESTIMATORS[name]).disparity_sigma)


def make_depth_estimator(name: str, **options) -> DepthEstimator:
    """The depth estimator called ``name`` (see :func:`depth_source`), built with ``options``."""
    depth_source(name)
    kind, sep, arg = name.partition(":")
    if sep:
        return PARAMETRIC_ESTIMATORS[kind](arg, **options)
    return DEPTH_ESTIMATORS[name](**options)
