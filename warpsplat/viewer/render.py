"""warpsplat's own rasterizer behind the viewer's "render this view" panel."""

from __future__ import annotations

import numpy as np
import torch

from ..camera import viewmat_from_c2w
from ..constants import NUM_CLASSES, SKY
from ..render import render
from .scene import Splats

LABEL_LOGIT = 10.0  # one-hot logit of a splat's class for the semantic render


def map_renderer(device="cpu"):
    """``f(splats, c2w [4, 4], K [3, 3], width, height) -> (rgb [H, W, 3] float, depth [H, W] m (inf: none),
    labels [H, W] uint8)`` rendering :class:`Splats` with :func:`warpsplat.render` on ``device``."""

    def draw(splats: Splats, c2w, K, width, height):
        raw = {k: torch.from_numpy(np.ascontiguousarray(v)).to(device) for k, v in splats.raw.items()}
        labels = torch.from_numpy(np.where(splats.labels >= 0, splats.labels, SKY)).clamp(0, NUM_CLASSES - 1)
        logits = torch.nn.functional.one_hot(labels, NUM_CLASSES).float().to(device) * LABEL_LOGIT
        viewmat = viewmat_from_c2w(torch.as_tensor(c2w, dtype=torch.float32)).to(device)
        with torch.no_grad():
            out = render(raw["means"], raw["quats"], raw["log_scales"], raw["opacity_logits"], raw["colors"], viewmat,
                         torch.as_tensor(K, dtype=torch.float32, device=device), int(width), int(height),
                         semantic_logits=logits, background=torch.zeros(3, device=device))
        alpha = out.alpha.cpu().numpy()
        depth = np.where(alpha > 0.5, out.depth.cpu().numpy() / np.maximum(alpha, 1e-9), np.inf)
        cls = np.where(alpha > 0.5, out.semantics.argmax(-1).cpu().numpy(), SKY).astype(np.uint8)
        return out.rgb.cpu().numpy(), depth, cls

    return draw
