"""Which Gaussians map management removes: faint ones, huge ones, and those the prior DEM rules out."""

from __future__ import annotations

from typing import Callable, Optional

import torch

from .config import PruneConfig


def keep_mask(means: torch.Tensor, log_scales: torch.Tensor, opacity_logits: torch.Tensor, config: PruneConfig,
              prior_height: Optional[Callable[[torch.Tensor], torch.Tensor]] = None) -> torch.Tensor:
    """[N] bool: True for the Gaussians to keep.

    means [N, 3], log_scales [N, 3], opacity_logits [N]; ``prior_height(xy [N, 2]) -> z [N]`` samples
    the prior elevation model (NaN outside it: no verdict there).
    """
    with torch.no_grad():
        keep = torch.sigmoid(opacity_logits) >= config.min_opacity
        keep &= log_scales.max(dim=1).values.exp() <= config.max_scale
        if prior_height is not None and means.shape[0]:
            ground = prior_height(means[:, :2].detach()).to(means.device, means.dtype)
            known = torch.isfinite(ground)
            z = means[:, 2]
            bad = known & ((z < ground - config.dem_below_margin) | (z > ground + config.dem_above_margin))
            keep &= ~bad
    return keep
