"""The seed paper's segmentation loss: ``0.2 CE + 0.4 Dice + 0.4 focal`` on logits ``[B, K, H, W]``
and class ids ``[B, H, W]``.

- cross-entropy: mean over pixels of ``-log p_t`` (``p = softmax(logits)``, ``t`` the target class);
- Dice (multi-class, soft): ``1 - 2 sum(p_k y_k) / max(sum p_k + sum y_k, eps)`` per class ``k``
  (sums over the batch's pixels, ``y`` one-hot), averaged over the classes present in the target
  (as smp's ``DiceLoss``: a class absent from the batch gives no signal);
- focal: mean over pixels of ``-alpha (1 - p_t)^gamma log p_t`` (softmax focal loss).

With ``class_weights`` ``w`` (one per class) CE and focal become weighted means over the pixels,
``sum(w_t term) / sum(w_t)`` (as ``F.cross_entropy(weight=w)``), so a rare class such as rock counts
more in them; Dice already gives each present class an equal share.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch
import torch.nn.functional as F

from ...constants import (NUM_CLASSES, SEG_CE_WEIGHT, SEG_DICE_EPS, SEG_DICE_WEIGHT, SEG_FOCAL_ALPHA, SEG_FOCAL_GAMMA,
                          SEG_FOCAL_WEIGHT)


def _check(logits: torch.Tensor, target: torch.Tensor) -> None:
    if not isinstance(logits, torch.Tensor) or logits.dim() != 4:
        raise ValueError(f"logits must be a [B, K, H, W] tensor, got {getattr(logits, 'shape', type(logits).__name__)}")
    if not isinstance(target, torch.Tensor) or target.shape != (logits.shape[0], *logits.shape[2:]):
        raise ValueError(f"target must be [B, H, W] = {(logits.shape[0], *logits.shape[2:])}, "
                         f"got {getattr(target, 'shape', type(target).__name__)}")
    if target.dtype.is_floating_point:
        raise TypeError(f"target must hold integer class ids, got {target.dtype}")


def _log_probs(logits: torch.Tensor, target: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Checked inputs -> ``log p`` and ``log p_t``, the one log-softmax every term derives from.
    # [B, K, H, W], [B, H, W] -> [B, K, H, W], [B, H, W]"""
    _check(logits, target)
    log_p = F.log_softmax(logits.float(), dim=1)
    return log_p, log_p.gather(1, target.long()[:, None])[:, 0]


def _dice_of(log_p: torch.Tensor, target: torch.Tensor, eps: float) -> torch.Tensor:
    """Soft Dice of ``p = exp(log_p)`` over the classes present.  # [B, K, H, W], [B, H, W] -> []"""
    K = log_p.shape[1]
    p = log_p.exp().transpose(0, 1).reshape(K, -1)  # [K, B*H*W]
    y = F.one_hot(target.long().reshape(-1), K).T.to(p.dtype)  # [K, B*H*W]
    inter = (p * y).sum(dim=1)
    denom = (p.sum(dim=1) + y.sum(dim=1)).clamp_min(eps)
    present = y.sum(dim=1) > 0
    per_class = 1.0 - 2.0 * inter / denom
    return (per_class * present).sum() / present.sum().clamp_min(1)


def _pixel_mean(values: torch.Tensor, weights: Optional[torch.Tensor]) -> torch.Tensor:
    """Mean of ``values``, or ``sum(weights values) / sum(weights)``.  # [B, H, W], [B, H, W] -> []"""
    return values.mean() if weights is None else (weights * values).sum() / weights.sum().clamp_min(SEG_DICE_EPS)


def _focal_of(log_pt: torch.Tensor, gamma: float, alpha: float, weights: Optional[torch.Tensor] = None) -> torch.Tensor:
    """(Weighted) mean ``-alpha (1 - p_t)^gamma log p_t``.  # [B, H, W] -> []"""
    return _pixel_mean(-alpha * (1.0 - log_pt.exp()).pow(gamma) * log_pt, weights)


def cross_entropy_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean ``-log p_t`` over pixels.  # [B, K, H, W], [B, H, W] -> []"""
    return -_log_probs(logits, target)[1].mean()


def dice_loss(logits: torch.Tensor, target: torch.Tensor, eps: float = SEG_DICE_EPS) -> torch.Tensor:
    """Soft multi-class Dice loss over the classes present in ``target``.  # [B, K, H, W], [B, H, W] -> []"""
    return _dice_of(_log_probs(logits, target)[0], target, eps)


def focal_loss(logits: torch.Tensor, target: torch.Tensor, gamma: float = SEG_FOCAL_GAMMA,
               alpha: float = SEG_FOCAL_ALPHA) -> torch.Tensor:
    """Mean ``-alpha (1 - p_t)^gamma log p_t`` over pixels.  # [B, K, H, W], [B, H, W] -> []"""
    return _focal_of(_log_probs(logits, target)[1], gamma, alpha)


@dataclass
class SegLossConfig:
    """Weights of the three terms and the focal parameters (defaults: the seed paper's)."""

    ce_weight: float = SEG_CE_WEIGHT
    dice_weight: float = SEG_DICE_WEIGHT
    focal_weight: float = SEG_FOCAL_WEIGHT
    focal_gamma: float = SEG_FOCAL_GAMMA
    focal_alpha: float = SEG_FOCAL_ALPHA
    class_weights: Optional[tuple] = None  # one weight > 0 per class for CE and focal; None: all 1

    def __post_init__(self):
        for name, value in vars(self).items():
            if name == "class_weights":
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < float("inf"):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if self.class_weights is not None:
            w = self.class_weights
            if (not isinstance(w, (tuple, list)) or len(w) != NUM_CLASSES
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v < float("inf")
                               for v in w)):
                raise ValueError(f"class_weights must be {NUM_CLASSES} finite numbers > 0, got {w!r}")
            self.class_weights = tuple(float(v) for v in w)

    def pixel_weights(self, target: torch.Tensor) -> Optional[torch.Tensor]:
        """Each pixel's class weight, or None without class weights.  # [B, H, W] -> [B, H, W]"""
        if self.class_weights is None:
            return None
        return torch.tensor(self.class_weights, device=target.device)[target.long()]


def segmentation_loss(logits: torch.Tensor, target: torch.Tensor, config: SegLossConfig = SegLossConfig()
                      ) -> tuple[torch.Tensor, dict]:
    """``ce_weight CE + dice_weight Dice + focal_weight focal``; returns (total, {term: tensor}). The
    three terms share one log-softmax of the logits."""
    log_p, log_pt = _log_probs(logits, target)
    if config.class_weights is not None and len(config.class_weights) != logits.shape[1]:
        raise ValueError(f"class_weights has {len(config.class_weights)} weights for {logits.shape[1]} classes")
    weights = config.pixel_weights(target)
    terms = {"ce": _pixel_mean(-log_pt, weights), "dice": _dice_of(log_p, target, SEG_DICE_EPS),
             "focal": _focal_of(log_pt, config.focal_gamma, config.focal_alpha, weights)}
    total = config.ce_weight * terms["ce"] + config.dice_weight * terms["dice"] + config.focal_weight * terms["focal"]
    return total, terms
