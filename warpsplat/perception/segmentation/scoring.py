"""Scores of a segmentation model on a split in memory: loss, per-class IoU, mean IoU, pixel accuracy
(:mod:`warpsplat.eval.segmentation_metrics`) and, given the split's rocks, rock recall by size and range
(:mod:`.rock_recall`), batched on the model's device."""

from __future__ import annotations

from typing import Optional

import torch

from ...constants import CLASS_NAMES
from ...eval.segmentation_metrics import SegmentationAccumulator
from .data import SplitImages
from .losses import SegLossConfig, segmentation_loss
from .model import autocast
from .rock_recall import RockRecall
from .rocks import SplitRocks


def scores_dict(acc: SegmentationAccumulator) -> dict:
    """``{"mean_iou", "pixel_accuracy", "iou": {class: IoU}}`` of an accumulator (NaN IoU -> None)."""
    s = acc.compute()
    return {"mean_iou": s.mean_iou, "pixel_accuracy": s.pixel_accuracy,
            "iou": {k: (None if v != v else v) for k, v in s.per_class(CLASS_NAMES[:len(s.iou)]).items()}}


@torch.no_grad()
def score_split(model, split: SplitImages, batch_size: int = 16, loss_config: Optional[SegLossConfig] = None,
                native: bool = False, rocks: Optional[SplitRocks] = None) -> dict:
    """Mean loss (over frames) and segmentation scores of ``model`` on ``split``. ``native``: through
    :meth:`SegmentationModel.probabilities` (resized to the model's input size and back), else the
    logits at the split's own size (as in training). ``rocks`` (the split's): with ``rock_recall`` and
    ``rock_hazard`` (:meth:`RockRecall.compute`)."""
    was_training = model.training
    model.eval()
    device = next(model.parameters()).device
    acc = SegmentationAccumulator(model.num_classes)
    recall = None if rocks is None else RockRecall(rocks)
    loss_sum = 0.0
    for i in range(0, len(split), batch_size):
        images, labels = split.images[i:i + batch_size], split.labels[i:i + batch_size].to(device).long()
        if native:
            pred = model.probabilities(images).argmax(-1)
        else:
            x = images.to(device).permute(0, 3, 1, 2).float() / 255.0
            with autocast(device):
                logits = model(x)
            loss, _ = segmentation_loss(logits.float(), labels, loss_config or SegLossConfig())
            loss_sum += float(loss) * len(images)
            pred = logits.argmax(1)
        acc.update(pred, labels)
        if recall is not None:
            recall.update(i, pred)
    model.train(was_training)
    return {"loss": None if native else loss_sum / len(split), **scores_dict(acc),
            **({} if recall is None else recall.compute())}
