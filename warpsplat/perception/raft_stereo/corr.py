"""RAFT-Stereo's correlation pyramid along the epipolar line (image rows of a rectified pair).

The all-pairs volume ``C[b, v, u, u'] = <f1[:, v, u], f2[:, v, u']> / sqrt(D)`` is built once; level
``l`` averages ``2^l`` neighbouring ``u'``. A lookup at field position ``x`` reads, on every level,
the ``2r + 1`` values at ``x / 2^l + k`` (``k = -r..r``), linearly interpolated between integer
columns, 0 outside the row (the reference's bilinear sampler with zero padding). Channels are
level-major: ``level * (2r + 1) + (k + r)``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


class CorrBlock1D:
    """``CorrBlock1D(fmap1, fmap2, num_levels, radius)(coords) -> [B, L (2r + 1), h, w]``.
    # fmap1, fmap2 [B, D, h, w]; coords [B, 2, h, w] (x, y of the right-image match)"""

    def __init__(self, fmap1: torch.Tensor, fmap2: torch.Tensor, num_levels: int = 4, radius: int = 4):
        B, D, H, W1 = fmap1.shape
        self.num_levels, self.radius = num_levels, radius
        f1 = fmap1.float().permute(0, 2, 3, 1)  # [B, H, W1, D]
        f2 = fmap2.float().permute(0, 2, 1, 3)  # [B, H, D, W2]
        corr = torch.matmul(f1, f2) * (D ** -0.5)  # [B, H, W1, W2]
        corr = corr.reshape(B * H * W1, 1, -1)
        self.shape = (B, H, W1)
        self.pyramid = [corr]
        for _ in range(1, num_levels):
            corr = F.avg_pool1d(corr, 2, stride=2)
            self.pyramid.append(corr)
        self.taps = torch.arange(-radius, radius + 2, device=fmap1.device)  # 2r + 2 integer columns

    def __call__(self, coords: torch.Tensor) -> torch.Tensor:
        B, H, W1 = self.shape
        x = coords[:, 0].reshape(B * H * W1, 1).float()
        out = []
        for i, vol in enumerate(self.pyramid):
            vol = vol[:, 0]  # [N, W2 / 2^i]
            w2 = vol.shape[-1]
            xi = x / 2 ** i
            x0 = torch.floor(xi)
            a = xi - x0
            idx = x0.long() + self.taps  # [N, 2r + 2]
            inside = (idx >= 0) & (idx < w2)
            v = torch.gather(vol, 1, idx.clamp(0, w2 - 1)) * inside
            out.append(v[:, :-1] * (1 - a) + v[:, 1:] * a)  # [N, 2r + 1]
        out = torch.cat(out, dim=1).view(B, H, W1, -1)
        return out.permute(0, 3, 1, 2).contiguous()
