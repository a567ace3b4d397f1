"""Which Gaussians no view draws: each Gaussian's blend weight summed over a view's pixels,
``sum_p T_i(p) alpha_i(p)`` (px), and the map-management rule built on it.

A Gaussian behind the surface in every keyframe (a stereo seed smeared past a rock's edge, a seed left
under the ground when fusion or the optimiser moved the surface's others onto it) gets no gradient: the
photometric and depth losses cannot move or fade it, yet it is part of the map and of its elevation
model. Its weight is read from the rasterizer's own backward: render a constant feature of ones, and
the gradient of the image's sum with respect to a Gaussian's feature is exactly its summed weight.
"""

from __future__ import annotations

from typing import Iterable, Optional

import torch

from ..camera import Camera
from ..render import render
from .insertions import UNKNOWN_FRAME


def blend_weights(params: dict, camera: Camera, depth_mode: str = "plane", tile_size=None) -> tuple:
    """Each Gaussian's blend weight summed over ``camera``'s pixels and whether the view touched it.

    ``params``: ``{name: tensor [N, ...]}`` (``gaussian_map.PARAM_NAMES``; detached here). Returns
    ``(weights [N] float32 px, touched [N] bool)``; ``touched`` is False for the Gaussians the view
    culls (behind it, off its image, beyond its far plane). The camera may live on another device.
    """
    means = params["means"].detach()
    camera = camera.to(means.device)  # as render_map: a camera of host tensors renders on the map's device
    ones = torch.ones(means.shape[0], 1, device=means.device, requires_grad=True)
    with torch.enable_grad():
        out = render(means, params["quats"].detach(), params["log_scales"].detach(),
                     params["opacity_logits"].detach(), params["colors"].detach(), camera.viewmat, camera.K,
                     camera.width, camera.height, extra_features=ones, validate=False, depth_mode=depth_mode,
                     tile_size=tile_size)
        if means.shape[0]:
            out.extra.sum().backward()
    weights = ones.grad[:, 0] if ones.grad is not None else torch.zeros(means.shape[0], device=means.device)
    return weights.detach(), out.visible


def max_blend_weights(params: dict, cameras: Iterable[Camera], depth_mode: str = "plane",
                      tile_size=None) -> tuple:
    """:func:`blend_weights` over ``cameras``: ``(largest weight [N] px, touched by any [N] bool)``."""
    n, device = params["means"].shape[0], params["means"].device
    best = torch.zeros(n, device=device)
    touched = torch.zeros(n, dtype=torch.bool, device=device)
    for camera in cameras:
        w, t = blend_weights(params, camera, depth_mode, tile_size)
        best = torch.maximum(best, w)
        touched |= t
    return best, touched


def unseen_mask(best_weight: torch.Tensor, insertion_frames: torch.Tensor, held_frames: Iterable[int],
                min_weight: float, support: Optional[torch.Tensor] = None,
                variance: Optional[torch.Tensor] = None) -> torch.Tensor:
    """[N] bool: True for the Gaussians to remove because no held keyframe draws them.

    best_weight [N] px (:func:`max_blend_weights` over the held keyframes), insertion_frames [N] int
    (the frame each was seeded from). A Gaussian is judged only when the frame that seeded it is still
    held (that view saw its surface when it was seeded, so it lies in that view's frustum); the seeds
    of evicted keyframes, or of unknown frames, keep their place (a view no longer held may draw them).
    ``support`` [N] int (``fusion.SeedFusionState.support``, the seed's view counted), if given, spares
    the Gaussians whose depth a second view confirmed (``benchmarks/bench_unseen_prune.py`` measures
    both rules; the mapper removes every hidden one). ``variance`` [N] (m^2, the fusion state), if given,
    spares the seeds of exact depth (variance 0): such a seed lies on the surface it was measured on, never
    behind it, even where the optimiser faded it under its neighbours (the whole ``paper`` traverse with
    ground-truth depth: 40,277 of 1.07M exact seeds hidden, median opacity 0.024, and recall 1.3 points
    below the point cloud's once they went).
    """
    held = torch.as_tensor(sorted(set(int(i) for i in held_frames)), dtype=torch.int64)
    frames = insertion_frames.to(torch.int64).cpu()
    judged = (torch.isin(frames, held) & (frames != UNKNOWN_FRAME)).to(best_weight.device)
    if support is not None:
        judged &= support.to(best_weight.device) <= 1
    if variance is not None:
        judged &= variance.to(best_weight.device) > 0
    return judged & (best_weight < min_weight)
