"""Semantic segmentation metrics from a confusion matrix accumulated over the frames of a traverse.

Definitions, with ``C[i, j]`` the number of pixels of ground-truth class ``i`` predicted as ``j``
(pixels whose ground truth equals ``ignore_index`` are left out; pooled over all frames):

- ``TP_c = C[c, c]``, ``FP_c = sum_i C[i, c] - TP_c``, ``FN_c = sum_j C[c, j] - TP_c``.
- ``iou[c] = TP_c / (TP_c + FP_c + FN_c)``; NaN when the class is absent from both the ground truth
  and the prediction (``TP + FP + FN = 0``). A class predicted but never in the ground truth has
  IoU 0 and counts.
- ``mean_iou`` = the mean of ``iou`` over the classes that are not NaN (a true class mean: each class
  weighs the same whatever its pixel count).
- ``pixel_accuracy = trace(C) / sum(C)``.
- Classes named ``unscored`` get no IoU (NaN) and stay out of the mean; their pixels still count for
  pixel accuracy and as errors of the other classes (e.g. a surface pixel predicted as "sky").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..constants import CLASS_NAMES, NUM_CLASSES


@dataclass(frozen=True)
class SegmentationScores:
    """Segmentation metrics (see the module docstring)."""

    iou: np.ndarray  # [K] per-class IoU, NaN for classes absent in ground truth and prediction
    mean_iou: float
    pixel_accuracy: float
    confusion: np.ndarray  # [K, K] int64, rows = ground truth, columns = prediction

    def per_class(self, class_names=CLASS_NAMES) -> dict[str, float]:
        """``{class name: IoU}``."""
        if len(class_names) != len(self.iou):
            raise ValueError(f"class_names must have {len(self.iou)} names, got {len(class_names)}")
        return {name: float(v) for name, v in zip(class_names, self.iou)}


def _as_label_tensor(x, name: str) -> torch.Tensor:
    if isinstance(x, np.ndarray):
        x = torch.from_numpy(x)
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor or numpy.ndarray, got {type(x).__name__}")
    if x.dtype.is_floating_point or x.dtype.is_complex or x.dtype == torch.bool:
        raise TypeError(f"{name} must hold integer class ids, got {x.dtype}")
    return x.to(torch.int64)


def confusion_matrix(pred, gt, num_classes: int = NUM_CLASSES, ignore_index: int | None = None) -> torch.Tensor:
    """Confusion matrix of label images of any equal shape.  # pred, gt [...] -> [K, K] int64 (rows = gt)

    Ground-truth ids must lie in ``[0, num_classes)`` or equal ``ignore_index``; predicted ids at
    scored pixels must lie in ``[0, num_classes)``.
    """
    p = _as_label_tensor(pred, "pred")
    g = _as_label_tensor(gt, "gt")
    if p.shape != g.shape:
        raise ValueError(f"pred and gt must have the same shape, got pred {tuple(p.shape)} and gt {tuple(g.shape)}")
    p = p.to(g.device)
    if ignore_index is not None:
        keep = g != ignore_index
        p, g = p[keep], g[keep]
    else:
        p, g = p.reshape(-1), g.reshape(-1)
    if g.numel() and (g.min() < 0 or g.max() >= num_classes):
        raise ValueError(f"gt holds class ids outside [0, {num_classes}) (and not ignore_index={ignore_index})")
    if p.numel() and (p.min() < 0 or p.max() >= num_classes):
        raise ValueError(f"pred holds class ids outside [0, {num_classes})")
    return torch.bincount(g * num_classes + p, minlength=num_classes * num_classes).reshape(num_classes, num_classes)


def scores_from_confusion(confusion, unscored=()) -> SegmentationScores:
    """IoU per class, mean IoU and pixel accuracy of a confusion matrix (``unscored`` class ids: no
    IoU, not in the mean).  # [K, K] (rows = gt)"""
    C = np.asarray(confusion.cpu() if isinstance(confusion, torch.Tensor) else confusion, dtype=np.int64)
    if C.ndim != 2 or C.shape[0] != C.shape[1]:
        raise ValueError(f"confusion must be a square [K, K] matrix, got shape {C.shape}")
    tp = np.diag(C).astype(np.float64)
    union = C.sum(axis=0) + C.sum(axis=1) - tp
    present = union > 0
    present[list(unscored)] = False
    iou = np.full(len(tp), np.nan)
    iou[present] = tp[present] / union[present]
    total = C.sum()
    return SegmentationScores(
        iou=iou,
        mean_iou=float(iou[present].mean()) if present.any() else float("nan"),
        pixel_accuracy=float(tp.sum() / total) if total else float("nan"),
        confusion=C,
    )


class SegmentationAccumulator:
    """Sums the confusion matrices of many frames; :meth:`compute` gives :class:`SegmentationScores`.

    ``update(pred, gt)`` takes label tensors or arrays of the same shape (``[H, W]`` or ``[B, H, W]``),
    e.g. the argmax of the rendered semantics and the ground-truth label image.
    """

    def __init__(self, num_classes: int = NUM_CLASSES, ignore_index: int | None = None, unscored=()):
        if not isinstance(num_classes, int) or num_classes < 1:
            raise ValueError(f"num_classes must be a positive int, got {num_classes!r}")
        if ignore_index is not None and not isinstance(ignore_index, int):
            raise TypeError(f"ignore_index must be an int or None, got {type(ignore_index).__name__}")
        if not all(isinstance(c, int) and 0 <= c < num_classes for c in unscored):
            raise ValueError(f"unscored must hold class ids in [0, {num_classes}), got {unscored!r}")
        self.num_classes = num_classes
        self.ignore_index = ignore_index
        self.unscored = tuple(unscored)
        self.reset()

    def reset(self) -> None:
        self.confusion = np.zeros((self.num_classes, self.num_classes), dtype=np.int64)

    def update(self, pred, gt) -> None:
        """Add one label image (or a batch).  # pred, gt: [...] integer class ids"""
        self.confusion += confusion_matrix(pred, gt, self.num_classes, self.ignore_index).cpu().numpy()

    def compute(self) -> SegmentationScores:
        return scores_from_confusion(self.confusion, self.unscored)
