"""Multi-view depth fusion of the seeds: every new frame checks the Gaussians it sees against its depth.

A Gaussian is seeded from one pixel of one frame, at that frame's depth, whose stereo error grows as
``sigma_z = sigma_d z^2 / (f b)`` (``sigma_d`` the disparity noise in px, ``f`` the focal length in px,
``b`` the stereo baseline in m). The optimiser moves a mean by at most about one Adam step (``lr.means``,
0.3 mm) per iteration (times :func:`step_gain` of its variance: an exact seed not at all), so a seed 30 cm
off at 10 m is never brought back to the surface. Here each Gaussian keeps the variance of its depth
estimate, and each new frame in which it projects onto a pixel with
depth (and no depth edge) votes:

- **agrees** (``|z_m - z| <= gate * sqrt(var + sigma_m^2)``): the mean moves along the new camera's ray
  to the inverse-variance weighted depth, ``z' = z + k (z_m - z)`` with the gain ``k = var / (var +
  sigma_m^2)``, and ``var' = (1 - k) var``: as the rover comes nearer, the nearest views dominate; a
  seed of exact depth (``var`` 0, ground truth) stays where it was measured;
- **is seen through** (``z_m - z > gate * sqrt(...)``: the frame sees a surface behind it, so the
  Gaussian floats in free space): one violation;
- **is hidden** (the frame sees a surface in front of it): no verdict (it may be occluded).

Gaussians with ``cull_violations`` violations or more, and more violations than support (agreements,
the seeding one included), are removed. With ``semantics`` on, an agreeing frame's label at the
Gaussian's pixel (away from class edges) also joins its semantic logits as a running mean over the
views that labelled it (:func:`fuse_semantics`): a Gaussian seeded from the one frame that mislabelled
it takes the label most of its views give (multi-view label fusion, as classical semantic mapping
does). The point-cloud baseline does none of this (it stays the plain accumulated cloud of the seed
paper).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch

from ..constants import UNKNOWN_DEPTH_VARIANCE
from .gaussian_map import GaussianMap, MapChange, compact_rows, resize_rows


def step_gain(variance: torch.Tensor, anchor_sigma: float) -> torch.Tensor:
    """The part of an optimiser step a mean takes, by how uncertain its depth is: ``var / (var +
    anchor_sigma^2)``, 0 for an exact seed, towards 1 for an unknown one.  # [N] -> [N]"""
    return variance / (variance + anchor_sigma * anchor_sigma)


def depth_sigma(z: torch.Tensor, fx: float, baseline: Optional[float], disparity_sigma: float,
                min_sigma: float) -> torch.Tensor:
    """Stereo depth noise [m] at depths ``z [N]``: ``sigma_d z^2 / (f b)``, at least ``min_sigma``
    (only ``min_sigma`` when the baseline is unknown)."""
    if baseline is None or baseline <= 0:
        return torch.full_like(z, min_sigma)
    return (disparity_sigma * z * z / (fx * baseline)).clamp_min(min_sigma)


def sample_depth(depth: torch.Tensor, u: torch.Tensor, v: torch.Tensor, max_step: torch.Tensor):
    """Depth of ``depth [H, W]`` (0: none) at pixel coordinates ``u, v [N]`` (pixel centres at +0.5),
    interpolated bilinearly in inverse depth (exact on a plane, whose inverse z-depth is linear in the
    pixel coordinates), where all four neighbours have depth and differ by at most ``max_step [N]`` (no
    depth edge). Returns ``(z [N], valid [N] bool)``."""
    H, W = depth.shape
    x, y = u - 0.5, v - 0.5
    x0, y0 = torch.floor(x), torch.floor(y)
    inside = (x0 >= 0) & (y0 >= 0) & (x0 + 1 <= W - 1) & (y0 + 1 <= H - 1)
    xi = x0.clamp(0, W - 2).long()
    yi = y0.clamp(0, H - 2).long()
    d00, d01 = depth[yi, xi], depth[yi, xi + 1]
    d10, d11 = depth[yi + 1, xi], depth[yi + 1, xi + 1]
    corners = torch.stack([d00, d01, d10, d11], 1)  # [N, 4]
    valid = inside & (corners > 0).all(1) & (corners.max(1).values - corners.min(1).values <= max_step)
    ax, ay = (x - x0).clamp(0, 1), (y - y0).clamp(0, 1)
    inv = 1.0 / corners.clamp_min(1e-6)
    w = torch.stack([(1 - ax) * (1 - ay), ax * (1 - ay), (1 - ax) * ay, ax * ay], 1)
    z = 1.0 / (inv * w).sum(1)
    return torch.where(valid, z, torch.zeros_like(z)), valid


@dataclass
class FusionVotes:
    """What one frame did to the map's Gaussians."""

    means: torch.Tensor  # [N, 3] the means after fusion
    variance: torch.Tensor  # [N] m^2
    agreed: torch.Tensor  # [N] bool
    violated: torch.Tensor  # [N] bool
    u: torch.Tensor  # [N] the means' pixel coordinates in the frame (pixel centres at +0.5)
    v: torch.Tensor  # [N]


def fuse_depth(means: torch.Tensor, variance: torch.Tensor, depth: torch.Tensor, K: torch.Tensor,
               viewmat: torch.Tensor, baseline: Optional[float], disparity_sigma: float, min_sigma: float,
               gate: float, max_depth: float) -> FusionVotes:
    """One frame's votes and the fused means (see the module docstring). ``means [N, 3]`` world,
    ``variance [N]``, ``depth [H, W]`` (0: none), ``K [3, 3]``, ``viewmat [4, 4]`` world-to-camera."""
    R, t = viewmat[:3, :3].to(means), viewmat[:3, 3].to(means)
    pc = means @ R.T + t  # [N, 3] camera
    z = pc[:, 2]
    zs = z.clamp_min(1e-6)
    fx, fy, cx, cy = (float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]))
    u, v = fx * pc[:, 0] / zs + cx, fy * pc[:, 1] / zs + cy
    sigma_z = depth_sigma(zs, fx, baseline, disparity_sigma, min_sigma)
    total_sigma = torch.sqrt(variance + sigma_z * sigma_z)
    in_front = (z > 0.1) & (z <= max_depth)
    z_m, valid = sample_depth(depth.to(means), u, v, gate * total_sigma)
    valid &= in_front
    sigma_m = depth_sigma(z_m.clamp_min(1e-6), fx, baseline, disparity_sigma, min_sigma)
    var_m = sigma_m * sigma_m
    bound = gate * torch.sqrt(variance + var_m)
    agreed = valid & ((z_m - z).abs() <= bound)
    violated = valid & (z_m - z > bound)
    gain = variance / (variance + var_m)  # var_m >= min_sigma^2 > 0; 0 for an exact seed
    z_fused = z + gain * (z_m - z)
    scale = torch.where(agreed, z_fused / zs, torch.ones_like(z))
    pc_new = pc * scale[:, None]
    new_means = (pc_new - t) @ R  # back to world (R orthonormal)
    new_var = torch.where(agreed, variance * var_m / (variance + var_m), variance)  # (1 - gain) var, without the
    # cancellation of 1 - gain in float32 (an unknown variance of 1e4 m^2 and a 1 cm measurement: gain 1.0)
    return FusionVotes(torch.where(agreed[:, None], new_means, means), new_var, agreed, violated, u, v)


def pixel_values(image: torch.Tensor, u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """The values of ``image [H, W, ...]`` at the pixels holding coordinates ``u, v [N]`` (nearest; clamped
    to the image).  # -> [N, ...]"""
    H, W = image.shape[:2]
    xi = torch.floor(u).long().clamp(0, W - 1)
    yi = torch.floor(v).long().clamp(0, H - 1)
    return image[yi, xi]


def uniform_cell(image: torch.Tensor, u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Whether the four pixels around coordinates ``u, v [N]`` (the cell :func:`sample_depth` interpolates
    in) hold one value of ``image [H, W]``, inside the image: no class edge where a projection a pixel
    off would read another class.  # -> [N] bool"""
    H, W = image.shape
    x0, y0 = torch.floor(u - 0.5), torch.floor(v - 0.5)
    inside = (x0 >= 0) & (y0 >= 0) & (x0 + 1 <= W - 1) & (y0 + 1 <= H - 1)
    xi, yi = x0.clamp(0, W - 2).long(), y0.clamp(0, H - 2).long()
    c = image[yi, xi]
    return inside & (image[yi, xi + 1] == c) & (image[yi + 1, xi] == c) & (image[yi + 1, xi + 1] == c)


def fuse_semantics(logits: torch.Tensor, views: torch.Tensor, observed: torch.Tensor) -> torch.Tensor:
    """Semantic logits ``[M, K]`` after one more view: the running mean ``L + (obs - L) / (n + 1)`` with
    ``n = views [M]`` the views already in it (the seed counts as one) and ``observed [M, K]`` the new
    view's logits (``frontend.semantic_logits_of``), so the label most views give wins and the logits stay
    as large as one view's.  # -> [M, K]"""
    weight = 1.0 / (views.to(logits.dtype) + 1.0)
    return logits + (observed.to(logits) - logits) * weight[:, None]


_STATE_FIELDS = ("variance", "support", "violations", "label_views")


class SeedFusionState:
    """Per Gaussian of ``gmap``: ``variance [N]`` (m^2) of its depth estimate, ``support [N]`` and
    ``violations [N]`` (int32 depth vote counts), ``label_views [N]`` (int32: the views in its semantic
    logits, :func:`fuse_semantics`; the seed's counts), kept in step with every add, prune and load of the
    map through its change hook. Rows added without :meth:`set_new` get the ``default_variance`` (unknown)."""

    def __init__(self, gmap: GaussianMap, default_variance: float = UNKNOWN_DEPTH_VARIANCE):
        self.default_variance = float(default_variance)
        dev = gmap.device
        self.variance = torch.empty(0, device=dev)
        self.support = torch.empty(0, dtype=torch.int32, device=dev)
        self.violations = torch.empty(0, dtype=torch.int32, device=dev)
        self.label_views = torch.empty(0, dtype=torch.int32, device=dev)
        self._handle = gmap.add_change_hook(self._follow)

    def _follow(self, change: MapChange) -> None:
        n = int(change.new["means"].shape[0])
        fills = {"variance": self.default_variance, "support": 1, "violations": 0, "label_views": 1}
        for name, fill in fills.items():
            t = getattr(self, name)
            if change.reset:
                t = t[:0]
            elif change.keep is not None:
                t = compact_rows(t, change.keep.to(t.device))
            grown = resize_rows(t, n)
            grown[t.shape[0]:] = fill
            setattr(self, name, grown)

    def set_new(self, start: int, variance: torch.Tensor) -> None:
        """The depth variance of the rows from ``start`` on (just added)."""
        self.variance[start:] = variance.to(self.variance)

    def state_dict(self) -> dict:
        return {name: getattr(self, name).cpu().clone() for name in _STATE_FIELDS}

    def load_state_dict(self, state: dict) -> None:
        """The state :meth:`state_dict` saved; one saved before ``label_views`` existed counts its depth
        agreements (``support``) as the views in the logits."""
        n = self.variance.shape[0]
        state = {"label_views": state.get("support"), **state}
        for name in _STATE_FIELDS:
            t = torch.as_tensor(state[name])
            if t.shape != (n,):
                raise ValueError(f"fusion state {name} must have shape ({n},), got {tuple(t.shape)}")
            setattr(self, name, compact_rows(t.to(self.variance.device, getattr(self, name).dtype)))
