"""Mean SSIM of two images with its gradient written out: one blur pass for all five local moments.

:func:`ssim` is what :func:`warpsplat.mapping.losses.ssim` computes (Wang et al. 2004: Gaussian
window, reflect padding, data range 1, c1 = 0.01^2, c2 = 0.03^2), as one autograd function:

- forward: the five moment maps (mu_a, mu_b, a^2, b^2, ab) are blurred in one batch of ``5C``
  channels by two depthwise 1-D convolutions (rows, then columns); the SSIM map is formed from them;
- backward: the derivatives of the SSIM map by the three moments that depend on the prediction
  (mu_a, a^2, ab) are written out per pixel, go through the blur's adjoint once (``3C`` channels: a
  transposed convolution and the reflect padding folded back, columns then rows) and are combined as
  ``d/da = B'(d mu_a) + 2 a B'(d a^2) + b B'(d ab)``.

Against autograd through the same operations, this saves the forward's second blur batch and every
intermediate autograd would keep (only the 5C moments are saved), and the backward's elementwise
graph. The target takes no gradient (a mapping target is data).
"""

from __future__ import annotations

import functools

import torch
import torch.nn.functional as F
from torch.autograd.function import once_differentiable

from ..constants import SSIM_C1, SSIM_C2, SSIM_SIGMA, SSIM_WINDOW


@functools.lru_cache(maxsize=16)
def gaussian_window(window: int, sigma: float, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """The sampled 1-D Gaussian of ``window`` taps, normalised to sum 1 (cached per device: made and
    uploaded once, not every call; do not write to it).  # [window]"""
    x = torch.arange(window, dtype=torch.float64) - window // 2
    g = torch.exp(-(x**2) / (2.0 * sigma**2))
    return (g / g.sum()).to(device=device, dtype=dtype)


def blur(x: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
    """Separable blur of every channel by the 1-D window ``g``, reflect padding.  # [C, H, W] -> [C, H, W]"""
    c, w, r = x.shape[0], g.shape[0], g.shape[0] // 2
    x = F.conv2d(F.pad(x[None], (r, r, 0, 0), mode="reflect"), g.view(1, 1, 1, w).expand(c, 1, 1, w), groups=c)
    return F.conv2d(F.pad(x, (0, 0, r, r), mode="reflect"), g.view(1, 1, w, 1).expand(c, 1, w, 1), groups=c)[0]


def blur_adjoint(y: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
    """The adjoint (transpose) of :func:`blur`: ``<blur(x), y> = <x, blur_adjoint(y)>``.  # [C, H, W] -> [C, H, W]

    Each 1-D pass is a transposed convolution (the "full" one, ``2r`` wider) whose border is folded
    back onto the pixels the reflect padding had copied; columns first, then rows (blur's reverse)."""
    c, h, wd = y.shape
    w, r = g.shape[0], g.shape[0] // 2
    z = F.conv_transpose2d(y[None], g.view(1, 1, w, 1).expand(c, 1, w, 1), groups=c)  # [1, C, H + 2r, W]
    z = torch.ops.aten.reflection_pad2d_backward(z, z.new_empty(1, c, h, wd), [0, 0, r, r])
    z = F.conv_transpose2d(z, g.view(1, 1, 1, w).expand(c, 1, 1, w), groups=c)  # [1, C, H, W + 2r]
    return torch.ops.aten.reflection_pad2d_backward(z, z.new_empty(1, c, h, wd), [r, r, 0, 0])[0]


def _ssim_parts(mu_a, mu_b, aa, bb, ab):
    """The numerator and denominator factors of the SSIM map from the blurred moments (all ``[C, H, W]``)."""
    mu_ab = mu_a * mu_b
    a1 = 2.0 * mu_ab + SSIM_C1
    a2 = 2.0 * (ab - mu_ab) + SSIM_C2
    mu_aa, mu_bb = mu_a * mu_a, mu_b * mu_b
    b1 = mu_aa + mu_bb + SSIM_C1
    b2 = (aa - mu_aa) + (bb - mu_bb) + SSIM_C2
    return a1, a2, b1, b2


class _MeanSSIM(torch.autograd.Function):
    """``(a [C, H, W], b [C, H, W], g [w]) -> []`` mean SSIM; gradient for ``a`` only."""

    @staticmethod
    def forward(ctx, a: torch.Tensor, b: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        moments = blur(torch.cat([a, b, a * a, b * b, a * b]), g)
        a1, a2, b1, b2 = _ssim_parts(*moments.chunk(5))
        ctx.save_for_backward(a, b, g, moments)
        return (a1 * a2 / (b1 * b2)).mean()

    @staticmethod
    @once_differentiable
    def backward(ctx, grad: torch.Tensor):
        a, b, g, moments = ctx.saved_tensors
        mu_a, mu_b, aa, bb, ab = moments.chunk(5)
        a1, a2, b1, b2 = _ssim_parts(mu_a, mu_b, aa, bb, ab)
        scale = grad / a.numel()  # d mean / d pixel
        inv_den = scale / (b1 * b2)
        s_over_b2 = a1 * a2 * inv_den / b2  # scale * S / b2
        d_mu = 2.0 * mu_b * (a2 - a1) * inv_den - 2.0 * mu_a * (a1 * a2 * inv_den / b1 - s_over_b2)
        d_aa = -s_over_b2
        d_ab = 2.0 * a1 * inv_den
        t_mu, t_aa, t_ab = blur_adjoint(torch.cat([d_mu, d_aa, d_ab]), g).chunk(3)
        return t_mu + 2.0 * a * t_aa + b * t_ab, None, None


def ssim(pred: torch.Tensor, target: torch.Tensor, window: int = SSIM_WINDOW) -> torch.Tensor:
    """Mean SSIM (Gaussian window of side ``window``, sigma ``SSIM_SIGMA``, reflect padding, data range 1).

    ``pred, target [H, W, C]`` in [0, 1] -> ``[]``; constants c1 = 0.01^2, c2 = 0.03^2 and no other
    epsilon, so identical images score exactly 1. Differentiable in ``pred`` (not ``target``); the
    images must be larger than ``window // 2`` on each side (reflect padding).
    """
    if not isinstance(pred, torch.Tensor) or not isinstance(target, torch.Tensor):
        raise TypeError(f"pred and target must be torch.Tensors, got {type(pred).__name__}, {type(target).__name__}")
    if target.shape != pred.shape:
        raise ValueError(f"pred must have the shape of target {tuple(target.shape)}, got {tuple(pred.shape)}")
    if pred.dim() != 3:
        raise ValueError(f"pred must be an [H, W, C] image, got {tuple(pred.shape)}")
    if min(pred.shape[0], pred.shape[1]) <= window // 2:
        raise ValueError(f"SSIM needs an image wider and taller than {window // 2} px, got {tuple(pred.shape)}")
    a = pred.permute(2, 0, 1)
    b = target.to(pred.dtype).permute(2, 0, 1).detach()
    return _MeanSSIM.apply(a, b, gaussian_window(window, SSIM_SIGMA, pred.dtype, pred.device))
