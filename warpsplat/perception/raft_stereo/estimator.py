"""``"raft"``: depth from a trained RAFT-Stereo model folder, NaN where unsure."""

from __future__ import annotations

import math

import torch

from ...constants import RAFT_LR_MAX_DIFF, RAFT_MODEL
from ...frame import Frame
from ..base import DepthEstimator, check_stereo_frame, depth_from_disparity
from ..model_dir import packaged_model
from ..stereo_filters import left_right_consistent
from . import io


def _image(x: torch.Tensor, device) -> torch.Tensor:
    return x.to(device).permute(2, 0, 1).unsqueeze(0).float()  # [H, W, 3] uint8 -> [1, 3, H, W]


class RaftStereoDepth(DepthEstimator):
    """RAFT-Stereo disparity of the rectified pair, depth = fx B / d.

    ``model_dir`` (default: the shipped ``models/raft-stereo``), ``iters`` update iterations (default:
    the model's ``valid_iters``; fewer = faster, coarser), ``amp`` fp16 autocast on CUDA. Unsure pixels
    are NaN: disparity <= 0 or a match left of the right image (``u - d < 0``), and, with ``lr_check``,
    pixels whose left disparity and the right view's disparity (the network on the flipped, swapped
    pair, run in the same batch) differ by more than ``lr_max_diff`` px (occlusions, mismatches).
    ``keep_outside`` keeps the network's estimate where the match falls left of the right image (a
    strip ``fx B / z`` px wide that no stereo method can check; the network fills it from context).
    """

    name = "raft"
    needs = ("right",)

    def __init__(self, model_dir=None, device=None, iters: int | None = None, amp: bool = True,
                 lr_check: bool = True, lr_max_diff: float = RAFT_LR_MAX_DIFF, keep_outside: bool = False):
        if iters is not None and (not isinstance(iters, int) or iters < 1):
            raise ValueError(f"iters must be a positive int, got {iters!r}")
        if not (math.isfinite(lr_max_diff) and lr_max_diff >= 0):
            raise ValueError(f"lr_max_diff must be a finite number >= 0, got {lr_max_diff}")
        self.device = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
        self.model_dir = packaged_model(RAFT_MODEL) if model_dir is None else model_dir
        self.model, self.card = io.load(self.model_dir, self.device)
        if self.device.type == "cuda":
            torch.backends.cudnn.benchmark = True  # fixed image size: let cuDNN pick the fastest kernels
        self.iters = iters
        self.amp = bool(amp)
        self.lr_check = bool(lr_check)
        self.lr_max_diff = float(lr_max_diff)
        self.keep_outside = bool(keep_outside)

    def num_parameters(self) -> int:
        return int(sum(p.numel() for p in self.model.parameters()))

    @torch.no_grad()
    def disparity(self, frame: Frame) -> torch.Tensor:
        """Left-view disparity with unsure pixels NaN.  # -> [H, W] float32 px, on the estimator's device"""
        left, right = _image(frame.rgb, self.device), _image(frame.right, self.device)
        if self.lr_check:
            flip = lambda x: torch.flip(x, dims=[-1])  # noqa: E731
            d = self.model.disparity(torch.cat([left, flip(right)]), torch.cat([right, flip(left)]), self.iters, self.amp)
            d_left, d_right = d[0], flip(d[1])
        else:
            d_left = self.model.disparity(left, right, self.iters, self.amp)[0]
        u = torch.arange(frame.width, device=self.device, dtype=d_left.dtype)[None, :]
        outside = u + 0.5 - d_left < 0  # the match's centre lies left of the right image
        keep = d_left > 0
        if self.lr_check:
            keep &= left_right_consistent(d_left, d_right, self.lr_max_diff) | (outside & self.keep_outside)
        if not self.keep_outside:
            keep &= ~outside
        return torch.where(keep, d_left, torch.full_like(d_left, float("nan")))

    def __call__(self, frame: Frame) -> torch.Tensor:
        check_stereo_frame(frame, "RAFT-Stereo depth")
        d = self.disparity(frame)
        return depth_from_disparity(d, float(frame.K[0, 0]), frame.baseline).cpu()
