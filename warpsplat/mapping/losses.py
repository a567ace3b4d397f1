"""The mapping losses of the seed paper, each its own function, and their weighted total.

Images are ``[H, W, C]`` (channels last, as the renderer returns them). Every masked term is a mean
over the mask and is exactly 0 (with zero, finite gradients) when the mask is empty.

Masks (:func:`dense_and_empty_masks`): a pixel is *dense* when it is not sky and its depth is finite
in ``(0, max_depth]``; *empty* when it is sky or its finite depth exceeds ``max_depth``. Pixels with
no depth value (0, negative, NaN, inf: the data sets' "none") that are not sky are neither.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch

from ..constants import DSSIM_LAMBDA, MAPPING_MAX_DEPTH, SEMANTIC_PROB_EPS, SKY
from .config import LossConfig
from .ssim import gaussian_window, ssim  # noqa: F401  (re-exported: the D-SSIM term's)


@dataclass
class LossTarget:
    """What one view is fitted to. ``rgb [H, W, 3]`` uint8 or float in [0, 1]; ``depth [H, W]`` metric
    z-depth (0/NaN/inf = none) or None; ``labels [H, W]`` class ids or ``[H, W, K]`` probabilities, or None.

    ``dense``/``empty [H, W]`` bool: the masks of :func:`dense_and_empty_masks`, set by
    :func:`prepare_target` (which also checks the class ids once); then :func:`loss_terms` neither
    recomputes them nor checks the labels again (no host sync in an optimiser's loop)."""

    rgb: torch.Tensor
    depth: Optional[torch.Tensor] = None
    labels: Optional[torch.Tensor] = None
    dense: Optional[torch.Tensor] = None
    empty: Optional[torch.Tensor] = None

    @property
    def prepared(self) -> bool:
        return self.dense is not None


_POW_FLOOR = 1.0e-12  # bases of x^a are clamped to [floor, 1]: the gradient stays finite for a < 1


def _masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of ``values`` where ``mask``; 0 (not NaN, finite gradient) for an empty mask."""
    values = torch.where(mask, values, torch.zeros_like(values))
    return values.sum() / mask.sum().clamp_min(1)


def _check_same_shape(name: str, x: torch.Tensor, ref_name: str, ref: torch.Tensor) -> None:
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if x.shape != ref.shape:
        raise ValueError(f"{name} must have the shape of {ref_name} {tuple(ref.shape)}, got {tuple(x.shape)}")


def _check_mask(name: str, mask: torch.Tensor, ref_name: str, ref: torch.Tensor) -> None:
    _check_same_shape(name, mask, ref_name, ref)
    if mask.dtype != torch.bool:
        raise TypeError(f"{name} must be a bool mask, got {mask.dtype}")


def hard_labels(labels: torch.Tensor) -> torch.Tensor:
    """Class ids from ``[H, W]`` ids (returned as int64) or ``[H, W, K]`` probabilities (argmax)."""
    if labels.dtype.is_floating_point:
        if labels.dim() != 3:
            raise ValueError(f"labels as probabilities must be [H, W, K], got {tuple(labels.shape)}")
        return labels.argmax(dim=-1)
    if labels.dim() != 2:
        raise ValueError(f"labels as class ids must be [H, W], got {tuple(labels.shape)}")
    return labels.long()


def dense_and_empty_masks(depth: torch.Tensor, labels: Optional[torch.Tensor],
                          max_depth: float = MAPPING_MAX_DEPTH) -> tuple[torch.Tensor, torch.Tensor]:
    """Dense and empty pixel masks (see the module docstring).

    ``depth [H, W]``, ``labels [H, W]`` ids or ``[H, W, K]`` probabilities or None (no sky known)
    -> ``dense [H, W]`` bool, ``empty [H, W]`` bool (disjoint).
    """
    if not isinstance(depth, torch.Tensor) or depth.dim() != 2:
        raise ValueError(f"depth must be an [H, W] tensor, got {getattr(depth, 'shape', type(depth).__name__)}")
    if not depth.dtype.is_floating_point:
        raise TypeError(f"depth must be floating point, got {depth.dtype}")
    if not max_depth > 0:
        raise ValueError(f"max_depth must be > 0, got {max_depth}")
    finite = torch.isfinite(depth)
    if labels is None:
        sky = torch.zeros_like(finite)
    else:
        sky = hard_labels(labels) == SKY
        if sky.shape != depth.shape:
            raise ValueError(f"labels must cover the depth image {tuple(depth.shape)}, got {tuple(labels.shape)}")
    dense = ~sky & finite & (depth > 0) & (depth <= max_depth)
    empty = sky | (finite & (depth > max_depth))
    return dense, empty


def l1_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean absolute difference.  # pred, target [H, W, C] -> []"""
    _check_same_shape("pred", pred, "target", target)
    return (pred - target).abs().mean()


def reconstruction_terms(pred_rgb: torch.Tensor, target_rgb: torch.Tensor,
                         dssim_lambda: float = DSSIM_LAMBDA) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(loss, L1, SSIM)`` with ``loss = (1 - lambda) * L1 + lambda * (1 - SSIM) / 2``.  # [H, W, 3] x2"""
    l1, s = l1_loss(pred_rgb, target_rgb), ssim(pred_rgb, target_rgb)
    return (1.0 - dssim_lambda) * l1 + dssim_lambda * (1.0 - s) / 2.0, l1, s


def reconstruction_loss(pred_rgb: torch.Tensor, target_rgb: torch.Tensor,
                        dssim_lambda: float = DSSIM_LAMBDA) -> torch.Tensor:
    """``(1 - lambda) * L1 + lambda * (1 - SSIM) / 2``.  # [H, W, 3], [H, W, 3] -> []"""
    return reconstruction_terms(pred_rgb, target_rgb, dssim_lambda)[0]


def scale_ratio_loss(log_scales: torch.Tensor, max_ratio: float) -> torch.Tensor:
    """``mean(relu(max_scale / min_scale - r))`` over Gaussians: penalises needles.  # [N, 3] -> []"""
    if not isinstance(log_scales, torch.Tensor) or log_scales.dim() != 2 or log_scales.shape[1] != 3:
        raise ValueError(f"log_scales must be an [N, 3] tensor, got {getattr(log_scales, 'shape', log_scales)}")
    if log_scales.shape[0] == 0:
        return log_scales.sum() * 0.0
    ratio = torch.exp(log_scales.max(dim=1).values - log_scales.min(dim=1).values)
    return torch.relu(ratio - max_ratio).mean()


def depth_l1_loss(pred_depth: torch.Tensor, target_depth: torch.Tensor, dense: torch.Tensor) -> torch.Tensor:
    """``mean(|pred - target|) / max(target)``, both over the dense mask.  # [H, W] x3 -> []"""
    _check_same_shape("pred_depth", pred_depth, "target_depth", target_depth)
    _check_mask("dense", dense, "target_depth", target_depth)
    target = torch.where(dense, target_depth, torch.zeros_like(target_depth))  # no NaN/inf outside the mask
    scale = target.max().clamp_min(torch.finfo(target.dtype).tiny)
    return _masked_mean((pred_depth - target).abs(), dense) / scale


def empty_space_loss(alpha: torch.Tensor, empty: torch.Tensor, exponent: float) -> torch.Tensor:
    """``mean(alpha^a)`` over the empty mask: nothing should be drawn there.  # [H, W], [H, W] -> []"""
    _check_mask("empty", empty, "alpha", alpha)
    return _masked_mean(alpha.clamp(_POW_FLOOR, 1.0) ** exponent, empty)


def dense_loss(alpha: torch.Tensor, dense: torch.Tensor, exponent: float) -> torch.Tensor:
    """``mean((1 - alpha)^a)`` over the dense mask: surfaces should be opaque.  # [H, W], [H, W] -> []"""
    _check_mask("dense", dense, "alpha", alpha)
    return _masked_mean((1.0 - alpha).clamp(_POW_FLOOR, 1.0) ** exponent, dense)


def check_class_ids(name: str, ids: torch.Tensor, num_classes: int) -> None:
    """Raise ``ValueError`` naming ``name`` unless every id lies in ``[0, num_classes)`` (one host sync)."""
    if bool(((ids < 0) | (ids >= num_classes)).any()):
        raise ValueError(f"{name} class ids must lie in [0, {num_classes})")


def semantic_nll_loss(pred_semantics: torch.Tensor, target: torch.Tensor, dense: torch.Tensor,
                      eps: float = SEMANTIC_PROB_EPS, check_ids: bool = True) -> torch.Tensor:
    """Negative log-likelihood of the target classes on the dense mask, probabilities clamped to [eps, 1].

    ``pred_semantics [H, W, K]`` (blended class probabilities), ``target [H, W]`` class ids -> mean of
    ``-log p[label]``, or ``[H, W, K]`` probabilities q -> mean of ``-sum_k q_k log p_k``; ``dense [H, W]``.
    ``check_ids`` False skips the id range check (a host sync) for ids checked before.
    """
    if not isinstance(pred_semantics, torch.Tensor) or pred_semantics.dim() != 3:
        raise ValueError(f"pred_semantics must be an [H, W, K] tensor, got {getattr(pred_semantics, 'shape', None)}")
    _check_mask("dense", dense, "pred_semantics[..., 0]", pred_semantics[..., 0])
    log_p = pred_semantics.clamp(eps, 1.0).log()
    if target.dtype.is_floating_point:
        _check_same_shape("target", target, "pred_semantics", pred_semantics)
        nll = -(target.to(log_p.dtype) * log_p).sum(dim=-1)
    else:
        _check_same_shape("target", target, "dense", dense)
        num_classes = pred_semantics.shape[-1]
        ids = target.long()
        if check_ids:
            check_class_ids("target", ids, num_classes)
        nll = -log_p.gather(-1, ids[..., None])[..., 0]
    return _masked_mean(nll, dense)


def target_rgb_float(rgb: torch.Tensor) -> torch.Tensor:
    """A target image as float in [0, 1] (uint8 is divided by 255).  # [H, W, 3]"""
    return rgb.float() / 255.0 if rgb.dtype == torch.uint8 else rgb


def prepare_target(target: LossTarget, max_depth: float = MAPPING_MAX_DEPTH,
                   num_classes: Optional[int] = None) -> LossTarget:
    """``target`` with its dense/empty masks computed (when it has depth) and its class ids checked
    against ``num_classes`` (when given): the once-per-keyframe work of :func:`loss_terms`."""
    labels = target.labels
    if num_classes is not None and labels is not None and not labels.dtype.is_floating_point:
        check_class_ids("labels", labels, num_classes)
    if target.depth is None:
        return target
    dense, empty = dense_and_empty_masks(target.depth, labels, max_depth)
    return LossTarget(target.rgb, target.depth, labels, dense, empty)


def loss_terms(render_out, target: LossTarget, config: Optional[LossConfig] = None,
               log_scales: Optional[torch.Tensor] = None) -> dict[str, torch.Tensor]:
    """The unweighted terms and their weighted ``"total"`` as 0-d tensors (no host sync).

    ``render_out`` has ``rgb [H, W, 3]``, ``depth``/``depth_normalized``/``alpha [H, W]``,
    ``semantics [H, W, K]``. Depth, empty and dense terms need ``target.depth``; the semantic term
    needs ``target.labels`` and ``target.depth`` (its dense mask); the scale-ratio term needs
    ``log_scales [N, 3]`` (the map's). ``config`` defaults to ``LossConfig()``. A prepared target
    (:func:`prepare_target`) brings its masks and checked labels.
    """
    config = LossConfig() if config is None else config
    terms: dict[str, torch.Tensor] = {}
    total = render_out.rgb.new_zeros(())
    if config.rgb_weight > 0:
        target_rgb = target_rgb_float(target.rgb).to(render_out.rgb)
        terms["rgb"], terms["l1"], terms["ssim"] = reconstruction_terms(render_out.rgb, target_rgb, config.dssim_lambda)
        total = total + config.rgb_weight * terms["rgb"]
    if target.depth is not None:
        target_depth = target.depth.to(render_out.depth)
        labels = None if target.labels is None else target.labels.to(render_out.depth.device)
        if target.prepared:
            dense, empty = target.dense, target.empty
        else:
            dense, empty = dense_and_empty_masks(target_depth, labels, config.max_depth)
        if config.depth_weight > 0:
            pred = render_out.depth_normalized if config.use_normalized_depth else render_out.depth
            terms["depth"] = depth_l1_loss(pred, target_depth, dense)
            total = total + config.depth_weight * terms["depth"]
        if config.empty_weight > 0:
            terms["empty"] = empty_space_loss(render_out.alpha, empty, config.alpha_exponent)
            total = total + config.empty_weight * terms["empty"]
        if config.dense_weight > 0:
            terms["dense"] = dense_loss(render_out.alpha, dense, config.alpha_exponent)
            total = total + config.dense_weight * terms["dense"]
        if config.semantic_weight > 0 and labels is not None:
            terms["semantic"] = semantic_nll_loss(render_out.semantics, labels, dense, config.semantic_eps,
                                                  check_ids=not target.prepared)
            total = total + config.semantic_weight * terms["semantic"]
    if config.scale_ratio_weight > 0 and log_scales is not None:
        terms["scale_ratio"] = scale_ratio_loss(log_scales, config.max_scale_ratio)
        total = total + config.scale_ratio_weight * terms["scale_ratio"]
    terms["total"] = total
    return terms


def total_loss(render_out, target: LossTarget, config: Optional[LossConfig] = None,
               log_scales: Optional[torch.Tensor] = None) -> tuple[torch.Tensor, dict]:
    """Weighted sum of the terms; returns ``(total, {name: float})`` with the unweighted terms and total
    (one host sync for all of them). See :func:`loss_terms` for the inputs."""
    terms = loss_terms(render_out, target, config, log_scales)
    values = torch.stack([v.detach().float() for v in terms.values()]).tolist()
    return terms["total"], dict(zip(terms, values))
