"""Segmentation metrics against set-based brute force on random labels, and crafted confusion cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from warpsplat.constants import CLASS_NAMES, NUM_CLASSES
from warpsplat.eval.segmentation_metrics import SegmentationAccumulator, confusion_matrix, scores_from_confusion

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


def brute_force(pred, gt, K, ignore=None):
    """IoU from pixel sets per class, mean over classes with a non-empty union, pixel accuracy."""
    keep = np.ones(gt.shape, bool) if ignore is None else gt != ignore
    p, g = pred[keep], gt[keep]
    iou = []
    for c in range(K):
        inter = np.sum((p == c) & (g == c))
        union = np.sum((p == c) | (g == c))
        iou.append(inter / union if union else np.nan)
    iou = np.array(iou)
    return iou, np.nanmean(iou), np.mean(p == g)


@pytest.mark.parametrize("device", DEVICES)
def test_accumulator_matches_brute_force_with_ignore_index(device):
    rng = np.random.default_rng(0)
    K = 5
    preds, gts = [], []
    acc = SegmentationAccumulator(num_classes=K, ignore_index=255)
    for _ in range(3):
        gt = rng.integers(0, K - 1, (6, 7)).astype(np.uint8)  # class K-1 never in the ground truth
        gt[rng.random(gt.shape) < 0.2] = 255
        pred = np.where(rng.random(gt.shape) < 0.6, gt, rng.integers(0, K - 1, gt.shape)).astype(np.uint8)
        pred[gt == 255] = rng.integers(0, K, int((gt == 255).sum()))  # anything under ignored pixels
        pred[pred == 2] = 1  # class 2 never predicted: its IoU is 0
        preds.append(pred)
        gts.append(gt)
        acc.update(torch.from_numpy(pred).to(device), torch.from_numpy(gt).to(device))
    got = acc.compute()
    iou, miou, pa = brute_force(np.stack(preds), np.stack(gts), K, ignore=255)
    np.testing.assert_allclose(got.iou, iou, rtol=1e-12)
    assert got.mean_iou == pytest.approx(miou, rel=1e-12)
    assert got.pixel_accuracy == pytest.approx(pa, rel=1e-12)
    assert got.iou[2] == 0.0  # in the ground truth, never predicted
    assert math.isnan(got.iou[K - 1])  # absent from both (only predicted under ignored pixels)
    assert got.confusion.sum() == sum(int((g != 255).sum()) for g in gts)


def test_crafted_two_by_two():
    gt = np.array([[0, 0], [1, 1]])
    pred = np.array([[0, 1], [1, 1]])
    s = scores_from_confusion(confusion_matrix(pred, gt))
    # class 0: TP 1, FN 1 -> 1/2; class 1: TP 2, FP 1 -> 2/3; the other four classes are absent
    np.testing.assert_allclose(s.iou[:2], [0.5, 2 / 3])
    assert np.isnan(s.iou[2:]).all() and len(s.iou) == NUM_CLASSES
    assert s.mean_iou == pytest.approx((0.5 + 2 / 3) / 2)
    assert s.pixel_accuracy == pytest.approx(0.75)
    assert s.per_class()[CLASS_NAMES[1]] == pytest.approx(2 / 3)


def test_mean_iou_is_a_class_mean_not_pixel_accuracy():
    gt = np.zeros((10, 10), np.int64)
    gt[0, 0] = 1  # one pixel of a small class, missed
    pred = np.zeros_like(gt)
    s = scores_from_confusion(confusion_matrix(pred, gt, num_classes=2))
    assert s.pixel_accuracy == pytest.approx(0.99)
    np.testing.assert_allclose(s.iou, [0.99, 0.0])
    assert s.mean_iou == pytest.approx(0.495)


def test_class_predicted_but_absent_from_ground_truth_counts_as_zero():
    gt = np.zeros((4, 4), np.int64)
    pred = gt.copy()
    pred[0, 0] = 3
    s = scores_from_confusion(confusion_matrix(pred, gt))
    assert s.iou[3] == 0.0 and s.iou[0] == pytest.approx(15 / 16)
    assert s.mean_iou == pytest.approx((15 / 16 + 0.0) / 2)


def test_perfect_prediction_and_ignored_pixels():
    gt = np.array([[0, 1, 255], [1, 0, 255]])
    pred = np.array([[0, 1, 4], [1, 0, 2]])  # wrong only under ignored pixels
    acc = SegmentationAccumulator(ignore_index=255)
    acc.update(pred, gt)
    s = acc.compute()
    assert s.pixel_accuracy == 1.0 and s.mean_iou == 1.0
    assert s.iou[0] == 1.0 and s.iou[1] == 1.0 and np.isnan(s.iou[2:]).all()


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="gt"):
        confusion_matrix(np.zeros((2, 2), int), np.full((2, 2), 7))
    with pytest.raises(ValueError, match="pred"):
        confusion_matrix(np.full((2, 2), 6), np.zeros((2, 2), int))
    with pytest.raises(ValueError, match="pred"):
        confusion_matrix(np.zeros((2, 3), int), np.zeros((3, 2), int))
    with pytest.raises(TypeError, match="pred"):
        confusion_matrix(np.zeros((2, 2)), np.zeros((2, 2), int))
    with pytest.raises(ValueError, match="num_classes"):
        SegmentationAccumulator(num_classes=0)
    with pytest.raises(ValueError, match="confusion"):
        scores_from_confusion(np.zeros((2, 3)))
