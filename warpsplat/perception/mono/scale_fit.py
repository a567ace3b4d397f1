"""The seed paper's sparse scale fit of monocular depth: keypoints matched between two consecutive
posed frames (OpenCV ORB), triangulated with the known poses, kept inside the depth range, then a
RANSAC fit of scale ``theta`` and offset ``gamma`` minimising ``sum (theta D(p) + gamma - D_s(p))^2``
over the inliers (``D`` the network's output at keypoint ``p``, ``D_s`` the triangulated target)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from ...camera import viewmat_from_c2w
from ...constants import (
    MONO_MAX_REPROJECTION,
    MONO_MIN_INLIER_FRACTION,
    MONO_MIN_INLIERS,
    MONO_ORB_FEATURES,
    MONO_RANSAC_ITERATIONS,
    MONO_RANSAC_THRESHOLD,
)


@dataclass(frozen=True)
class ScaleFit:
    """``theta``, ``gamma`` (NaN when the fit failed), inlier count and why it failed ("" if not)."""

    theta: float
    gamma: float
    inliers: int
    samples: int
    reason: str = ""

    @property
    def ok(self) -> bool:
        return not self.reason


def _lstsq(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    A = np.stack([x, np.ones_like(x)], axis=1)
    (theta, gamma), *_ = np.linalg.lstsq(A, y, rcond=None)
    return float(theta), float(gamma)


def min_samples(min_inliers: int = MONO_MIN_INLIERS) -> int:
    """The fewest valid samples :func:`fit_scale_offset` can succeed with."""
    return max(2, min_inliers)


def fit_scale_offset(pred, target, threshold: float = MONO_RANSAC_THRESHOLD, iterations: int = MONO_RANSAC_ITERATIONS,
                     min_inliers: int = MONO_MIN_INLIERS, min_fraction: float = MONO_MIN_INLIER_FRACTION,
                     seed: int = 0) -> ScaleFit:
    """RANSAC over point pairs for ``theta pred + gamma ~ target``; a sample is an inlier when
    ``|theta pred + gamma - target| <= threshold |target|``; the best model (most inliers, positive
    theta) is refitted by least squares on its inliers, and once more on the refit's inliers. The fit
    fails (NaN, with the reason) below ``max(min_inliers, min_fraction N)`` inliers.
    # pred, target [N] -> ScaleFit"""
    x = np.asarray(pred, dtype=np.float64).ravel()
    y = np.asarray(target, dtype=np.float64).ravel()
    if x.shape != y.shape:
        raise ValueError(f"pred and target must have the same size, got {x.size} and {y.size}")
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    n = x.size
    if n < min_samples(min_inliers):
        return ScaleFit(math.nan, math.nan, 0, n, f"only {n} valid samples (need {min_samples(min_inliers)})")
    min_inliers = max(min_inliers, int(np.ceil(min_fraction * n)))
    rng = np.random.default_rng(seed)
    best, best_count = None, -1
    tol = threshold * np.abs(y)
    for _ in range(iterations):
        i, j = rng.choice(n, 2, replace=False)
        if x[i] == x[j]:
            continue
        theta = (y[i] - y[j]) / (x[i] - x[j])
        if not theta > 0:
            continue
        gamma = y[i] - theta * x[i]
        count = int((np.abs(theta * x + gamma - y) <= tol).sum())
        if count > best_count:
            best, best_count = (theta, gamma), count
    if best is None or best_count < min_inliers:
        return ScaleFit(math.nan, math.nan, max(best_count, 0), n,
                        f"{max(best_count, 0)} inliers of {n} samples (need {min_inliers})")
    theta, gamma = best
    for _ in range(2):
        inl = np.abs(theta * x + gamma - y) <= tol
        if inl.sum() < min_inliers:
            break
        theta, gamma = _lstsq(x[inl], y[inl])
    inliers = int((np.abs(theta * x + gamma - y) <= tol).sum())
    if not theta > 0 or inliers < min_inliers:
        return ScaleFit(math.nan, math.nan, inliers, n, f"refit left {inliers} inliers of {n} (need {min_inliers})")
    return ScaleFit(theta, gamma, inliers, n)


def match_keypoints(gray0: np.ndarray, gray1: np.ndarray, features: int = MONO_ORB_FEATURES):
    """ORB keypoints matched both ways (Hamming distance, cross-check); continuous pixel coordinates
    (pixel centres at +0.5).  # uint8 [H, W] x2 -> [M, 2], [M, 2] float64"""
    orb = cv2.ORB_create(nfeatures=features)
    k0, d0 = orb.detectAndCompute(gray0, None)
    k1, d1 = orb.detectAndCompute(gray1, None)
    if d0 is None or d1 is None or len(k0) == 0 or len(k1) == 0:
        return np.zeros((0, 2)), np.zeros((0, 2))
    matches = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(d0, d1)
    p0 = np.array([k0[m.queryIdx].pt for m in matches], dtype=np.float64).reshape(-1, 2) + 0.5
    p1 = np.array([k1[m.trainIdx].pt for m in matches], dtype=np.float64).reshape(-1, 2) + 0.5
    return p0, p1


def _projection(K: torch.Tensor, c2w: torch.Tensor) -> np.ndarray:
    return K.double().numpy() @ viewmat_from_c2w(c2w.double())[:3].numpy()  # [3, 4]


def triangulate(p0: np.ndarray, p1: np.ndarray, K: torch.Tensor, c2w0: torch.Tensor, c2w1: torch.Tensor,
                max_reprojection: float = MONO_MAX_REPROJECTION):
    """Linear triangulation (DLT) of matches; returns the z-depth in camera 1 of each match and a mask
    of those in front of both cameras that reproject within ``max_reprojection`` px in both views.
    # [M, 2] x2 -> [M], [M] bool"""
    if len(p0) == 0:
        return np.zeros(0), np.zeros(0, bool)
    P0, P1 = _projection(K, c2w0), _projection(K, c2w1)
    X = cv2.triangulatePoints(P0, P1, p0.T, p1.T)  # [4, M]
    X = X[:3] / np.where(np.abs(X[3]) > 1e-12, X[3], np.nan)
    Xh = np.vstack([X, np.ones((1, X.shape[1]))])
    ok = np.isfinite(X).all(axis=0)
    z = np.full(X.shape[1], np.nan)
    for P, p, is_last in ((P0, p0, False), (P1, p1, True)):
        x = P @ Xh
        with np.errstate(invalid="ignore", divide="ignore"):
            err = np.linalg.norm(x[:2] / x[2] - p.T, axis=0)
        ok &= (x[2] > 0) & (err <= max_reprojection)
        if is_last:
            z = x[2]  # K's last row is (0, 0, 1): the third coordinate is the z-depth
    return z, ok
