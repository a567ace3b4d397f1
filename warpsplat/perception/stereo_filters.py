"""Trust filters shared by the block-matching stereo estimators (BM and SGBM): which pixels of a
disparity map to keep.  All work on numpy images ``[H, W]``."""

from __future__ import annotations

import math

import cv2
import numpy as np
import torch


def left_right_consistent(d_left, d_right, max_diff: float):
    """Pixels of the left view whose match in the right view points back to them.  # [H, W] x2 -> [H, W] bool

    ``d_left[v, u]`` maps left pixel ``u`` to right pixel ``u - d``; ``d_right[v, u']`` maps right pixel
    ``u'`` to left pixel ``u' + d'`` (NaN = no disparity). Consistent where both exist, the match lies
    in the image and ``|d_left - d_right[v, round(u - d_left)]| <= max_diff``. numpy arrays in, numpy
    out; torch tensors in (any device), torch out.
    """
    if isinstance(d_left, np.ndarray):
        return left_right_consistent(torch.from_numpy(d_left), torch.from_numpy(np.ascontiguousarray(d_right)),
                                     max_diff).numpy()
    H, W = d_left.shape
    u = torch.arange(W, dtype=d_left.dtype, device=d_left.device)[None, :]
    ur = torch.round(u - torch.nan_to_num(d_left, nan=-1.0e6))  # a NaN disparity lands outside the image
    inside = torch.isfinite(d_left) & (ur >= 0) & (ur < W)
    d_back = torch.gather(d_right, 1, ur.clamp(0, W - 1).long())
    return inside & ((d_left - d_back).abs() <= max_diff)


def textured(gray: np.ndarray, window: int, min_std: float) -> np.ndarray:
    """Pixels whose ``window x window`` neighbourhood has an intensity std of at least ``min_std``.  # [H, W]"""
    g = gray.astype(np.float32)
    mean = cv2.boxFilter(g, -1, (window, window), borderType=cv2.BORDER_REFLECT)
    mean_sq = cv2.boxFilter(g * g, -1, (window, window), borderType=cv2.BORDER_REFLECT)
    return np.sqrt(np.maximum(mean_sq - mean * mean, 0.0)) >= min_std


def num_disparities_for(fx: float, baseline: float, width: int, min_depth: float, fixed: int | None = None) -> int:
    """The disparity search range: ``fx B / min_depth`` rounded up to 16, at most the image width
    (rounded up to 16); ``fixed`` when given."""
    if fixed is not None:
        return fixed
    needed = min(fx * baseline / min_depth, width)
    return max(16, 16 * math.ceil(needed / 16))


def padded_disparity(compute, left: np.ndarray, right: np.ndarray, num_disparities: int) -> np.ndarray:
    """OpenCV matcher disparity of the left view, NaN where it gives none.  # uint8 [H, W] x2 -> float32 [H, W]

    The images are padded on the left by the search range so that no column is lost to the matcher's
    border; ``compute(left, right)`` returns OpenCV's fixed-point disparity (1/16 px)."""
    pad = num_disparities
    left = cv2.copyMakeBorder(left, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    right = cv2.copyMakeBorder(right, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    d = compute(left, right)[:, pad:].astype(np.float32) / 16.0
    d[d <= 0] = np.nan  # OpenCV marks "none" with (minDisparity - 1); 0 would be infinitely far
    return d


def trusted_disparity(compute, left: np.ndarray, right: np.ndarray, num_disparities: int, lr_max_diff: float,
                      texture_window: int, min_texture: float) -> np.ndarray:
    """Left disparity kept only where the left-right check and the texture filter pass, NaN elsewhere.

    The right view's disparity is the matcher on the horizontally flipped, swapped pair.
    # uint8 [H, W] x2 -> float32 [H, W] px"""
    d_left = padded_disparity(compute, left, right, num_disparities)
    d_right = padded_disparity(compute, right[:, ::-1].copy(), left[:, ::-1].copy(), num_disparities)[:, ::-1]
    keep = left_right_consistent(d_left, d_right, lr_max_diff)
    if min_texture > 0:
        keep &= textured(left, texture_window, min_texture)
    return np.where(keep, d_left, np.float32(np.nan)).astype(np.float32)
