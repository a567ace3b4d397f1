"""The recipe's loss terms against hand computations, and its learning-rate schedule against the formula."""

import math

import pytest
import torch

from warpsplat.perception.segmentation.losses import (SegLossConfig, cross_entropy_loss, dice_loss, focal_loss,
                                                      segmentation_loss)
from warpsplat.perception.segmentation.schedule import learning_rate, make_scheduler

# one image, 3 classes, 1 x 2 pixels: logits per pixel and the targets
LOGITS = [[2.0, 0.0, -1.0], [0.5, 1.5, 0.0]]
TARGET = [0, 2]


def _case():
    logits = torch.tensor(LOGITS).T.reshape(1, 3, 1, 2)  # [B, K, H, W]
    return logits, torch.tensor(TARGET).reshape(1, 1, 2)


def _softmax(row):
    e = [math.exp(v) for v in row]
    return [v / sum(e) for v in e]


P = [_softmax(r) for r in LOGITS]


def test_cross_entropy_by_hand():
    expected = -(math.log(P[0][0]) + math.log(P[1][2])) / 2
    assert cross_entropy_loss(*_case()).item() == pytest.approx(expected, rel=1e-6)


def test_dice_by_hand_over_the_classes_present():
    # class 0: target pixel 0; class 2: target pixel 1; class 1 absent from the target: left out
    d0 = 1 - 2 * P[0][0] / (P[0][0] + P[1][0] + 1)
    d2 = 1 - 2 * P[1][2] / (P[0][2] + P[1][2] + 1)
    assert dice_loss(*_case()).item() == pytest.approx((d0 + d2) / 2, rel=1e-6)


def test_focal_by_hand():
    gamma, alpha = 3.0, 0.25
    terms = [-alpha * (1 - p) ** gamma * math.log(p) for p in (P[0][0], P[1][2])]
    assert focal_loss(*_case(), gamma=gamma, alpha=alpha).item() == pytest.approx(sum(terms) / 2, rel=1e-6)


def test_total_is_the_weighted_sum_and_checks_its_inputs():
    logits, target = _case()
    total, terms = segmentation_loss(logits, target)
    expected = 0.2 * terms["ce"] + 0.4 * terms["dice"] + 0.4 * terms["focal"]
    assert total.item() == pytest.approx(expected.item(), rel=1e-6)
    cfg = SegLossConfig(ce_weight=1.0, dice_weight=0.0, focal_weight=0.0)
    assert segmentation_loss(logits, target, cfg)[0].item() == pytest.approx(terms["ce"].item(), rel=1e-6)
    with pytest.raises(ValueError, match="target"):
        cross_entropy_loss(logits, target[..., :1])
    with pytest.raises(TypeError, match="target"):
        dice_loss(logits, target.float())
    with pytest.raises(ValueError, match="logits"):
        focal_loss(logits[0], target)
    with pytest.raises(ValueError, match="dice_weight"):
        SegLossConfig(dice_weight=-1.0)


def test_total_normalises_the_logits_once_and_its_terms_equal_the_functions(monkeypatch):
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(2, 4, 5, 6, generator=g, dtype=torch.float64, requires_grad=True)
    target = torch.randint(0, 4, (2, 5, 6), generator=g)
    cfg = SegLossConfig(focal_gamma=1.5, focal_alpha=0.5)
    alone = {"ce": cross_entropy_loss(logits, target), "dice": dice_loss(logits, target),
             "focal": focal_loss(logits, target, cfg.focal_gamma, cfg.focal_alpha)}
    calls = []
    F, T = torch.nn.functional, torch.Tensor
    # F.log_softmax and F.softmax call the tensor methods; F.cross_entropy normalises in C++
    for owner, name in ((F, "cross_entropy"), (T, "log_softmax"), (T, "softmax")):
        original = getattr(owner, name)
        monkeypatch.setattr(owner, name, lambda *a, _f=original, _n=name, **k: calls.append(_n) or _f(*a, **k))
    total, terms = segmentation_loss(logits, target, cfg)
    assert calls == ["log_softmax"]  # one normalisation shared by CE, Dice and focal
    monkeypatch.undo()
    for k, v in alone.items():
        assert terms[k].item() == pytest.approx(v.item(), rel=1e-12), k
    total.backward()  # the gradient still reaches the logits
    assert torch.isfinite(logits.grad).all() and logits.grad.abs().sum() > 0


def test_a_perfect_prediction_costs_almost_nothing():
    target = torch.randint(0, 4, (2, 5, 7))
    logits = 50.0 * torch.nn.functional.one_hot(target, 4).permute(0, 3, 1, 2).float()
    total, _ = segmentation_loss(logits, target)
    assert total.item() < 1e-6


def _formula(step, base, low, warm, total):
    if step < warm:
        return base * (step + 1) / warm
    return low + (base - low) * 0.5 * (1 + math.cos(math.pi * (step - warm) / (total - warm)))


def test_learning_rate_at_chosen_steps_equals_the_formula():
    base, low, warm, total = 3e-4, 1e-7, 10, 50
    for step in (0, 4, 9, 10, 11, 30, 49):
        assert learning_rate(step, base, low, warm, total) == pytest.approx(_formula(step, base, low, warm, total))
    assert learning_rate(9, base, low, warm, total) == pytest.approx(base)  # warm-up ends at the peak
    assert learning_rate(total, base, low, warm, total) == pytest.approx(low)  # cosine ends at the floor
    p = torch.nn.Parameter(torch.zeros(1))
    opt = torch.optim.AdamW([p], lr=base)
    sched = make_scheduler(opt, base, low, warm, total)
    seen = []
    for _ in range(total):
        seen.append(opt.param_groups[0]["lr"])
        opt.step()
        sched.step()
    assert seen == pytest.approx([_formula(s, base, low, warm, total) for s in range(total)], rel=1e-9)
    with pytest.raises(ValueError, match="total_steps"):
        learning_rate(0, base, low, 1, 0)


def test_class_weights_weight_ce_and_focal_as_torch_does_and_leave_dice():
    g = torch.Generator().manual_seed(1)
    logits = torch.randn(2, 6, 5, 7, generator=g, dtype=torch.float64)
    target = torch.randint(0, 6, (2, 5, 7), generator=g)
    w = (1.0, 3.0, 0.5, 1.0, 2.0, 1.0)
    cfg = SegLossConfig(focal_gamma=2.0, focal_alpha=0.5, class_weights=w)
    _, terms = segmentation_loss(logits, target, cfg)
    _, plain = segmentation_loss(logits, target, SegLossConfig(focal_gamma=2.0, focal_alpha=0.5))
    weight = torch.tensor(w, dtype=torch.float64)
    ce = torch.nn.functional.cross_entropy(logits, target, weight=weight)  # independent reference
    assert terms["ce"].item() == pytest.approx(ce.item(), rel=1e-6)  # the loss computes in float32
    p_t = logits.softmax(1).gather(1, target[:, None])[:, 0]
    w_t = weight[target]
    focal = (w_t * -0.5 * (1 - p_t) ** 2 * p_t.log()).sum() / w_t.sum()
    assert terms["focal"].item() == pytest.approx(focal.item(), rel=1e-6)
    assert terms["dice"].item() == pytest.approx(plain["dice"].item(), rel=1e-7)
    assert terms["ce"].item() != pytest.approx(plain["ce"].item(), rel=1e-3)  # the weights do change it
    ones = SegLossConfig(focal_gamma=2.0, focal_alpha=0.5, class_weights=(1,) * 6)
    assert segmentation_loss(logits, target, ones)[0].item() == pytest.approx(
        segmentation_loss(logits, target, SegLossConfig(focal_gamma=2.0, focal_alpha=0.5))[0].item(), rel=1e-7)


def test_class_weights_are_checked():
    for bad in ((1.0, 2.0), (1, 1, 1, 1, 1, 0), (1, 1, 1, 1, 1, float("inf")), "1,2"):
        with pytest.raises(ValueError, match="class_weights"):
            SegLossConfig(class_weights=bad)
    with pytest.raises(ValueError, match="class_weights"):
        segmentation_loss(*_case(), SegLossConfig(class_weights=(1,) * 6))  # 3-class logits
