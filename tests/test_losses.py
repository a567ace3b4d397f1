"""Mapping losses against hand computations and an independent SSIM (scipy), masks, empty masks."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from scipy import ndimage

from warpsplat.constants import NUM_CLASSES, SKY
from warpsplat.mapping import losses as L

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


def ssim_scipy(a: np.ndarray, b: np.ndarray) -> float:
    """Mean SSIM of [H, W, C] images (Wang et al. 2004): 11-tap Gaussian window, sigma 1.5, mirror borders."""
    c1, c2 = 0.01**2, 0.03**2

    def blur(x):
        return ndimage.gaussian_filter(x, sigma=1.5, truncate=5 / 1.5, mode="mirror")  # radius 5 -> 11 taps

    out = []
    for c in range(a.shape[2]):
        x, y = a[..., c].astype(np.float64), b[..., c].astype(np.float64)
        mx, my = blur(x), blur(y)
        vx, vy, cxy = blur(x * x) - mx * mx, blur(y * y) - my * my, blur(x * y) - mx * my
        out.append(((2 * mx * my + c1) * (2 * cxy + c2)) / ((mx**2 + my**2 + c1) * (vx + vy + c2)))
    return float(np.mean(out))


def test_ssim_matches_an_independent_implementation_and_is_one_on_identical_images():
    gen = torch.Generator().manual_seed(0)
    a = torch.rand(18, 23, 3, generator=gen, dtype=torch.float64)
    b = (a + 0.2 * torch.randn(18, 23, 3, generator=gen, dtype=torch.float64)).clamp(0, 1)
    assert abs(L.ssim(a, b).item() - ssim_scipy(a.numpy(), b.numpy())) < 1e-10
    smooth = torch.from_numpy(ndimage.gaussian_filter(a.numpy(), sigma=(2, 2, 0)))
    assert abs(L.ssim(smooth, a).item() - ssim_scipy(smooth.numpy(), a.numpy())) < 1e-10
    for img in (a.float(), torch.zeros(16, 16, 3), torch.ones(16, 16, 3)):
        assert abs(L.ssim(img, img.clone()).item() - 1.0) < 1e-6
        assert L.reconstruction_loss(img, img.clone()).item() < 1e-6


def test_reconstruction_loss_is_the_weighted_l1_and_dssim():
    gen = torch.Generator().manual_seed(1)
    a, b = torch.rand(16, 16, 3, generator=gen, dtype=torch.float64), torch.rand(16, 16, 3, generator=gen, dtype=torch.float64)
    l1 = float(np.abs(a.numpy() - b.numpy()).mean())
    want = 0.8 * l1 + 0.2 * (1 - ssim_scipy(a.numpy(), b.numpy())) / 2
    assert abs(L.reconstruction_loss(a, b, 0.2).item() - want) < 1e-10
    assert L.l1_loss(torch.tensor([[[0.0, 1.0, 0.5]]]), torch.tensor([[[1.0, 1.0, 0.0]]])).item() == pytest.approx(0.5)


def test_scale_ratio_loss_by_hand():
    scales = torch.tensor([[1.0, 1.0, 1.0], [1.0, 2.0, 30.0], [0.1, 0.1, 5.0]])
    # ratios 1, 30, 50 over r = 10 -> relu 0, 20, 40 -> mean 20
    assert L.scale_ratio_loss(scales.log(), 10.0).item() == pytest.approx(20.0, rel=1e-5)
    assert L.scale_ratio_loss(scales[:1].log(), 10.0).item() == 0.0
    empty = torch.zeros(0, 3, requires_grad=True)
    out = L.scale_ratio_loss(empty, 10.0)
    out.backward()
    assert out.item() == 0.0


def test_masks_on_crafted_depth_and_labels():
    inf, nan = float("inf"), float("nan")
    depth = torch.tensor([[0.0, -1.0, nan, inf, 5.0, 25.0, 20.0, 20.001],
                          [1.0, 1.0, inf, 30.0, 0.0, nan, 3.0, 19.0]])
    labels = torch.zeros(2, 8, dtype=torch.uint8)
    labels[1, :6] = SKY  # sky over a near depth, inf, far, 0, NaN
    dense, empty = L.dense_and_empty_masks(depth, labels, max_depth=20.0)
    want_dense = torch.tensor([[0, 0, 0, 0, 1, 0, 1, 0], [0, 0, 0, 0, 0, 0, 1, 1]], dtype=torch.bool)
    want_empty = torch.tensor([[0, 0, 0, 0, 0, 1, 0, 1], [1, 1, 1, 1, 1, 1, 0, 0]], dtype=torch.bool)
    assert torch.equal(dense, want_dense) and torch.equal(empty, want_empty)
    probs = torch.nn.functional.one_hot(labels.long(), NUM_CLASSES).float() * 0.7 + 0.05
    assert all(torch.equal(x, y) for x, y in zip(L.dense_and_empty_masks(depth, probs, 20.0), (dense, empty)))
    no_labels = L.dense_and_empty_masks(depth, None, 20.0)
    assert torch.equal(no_labels[0][1], torch.tensor([1, 1, 0, 0, 0, 0, 1, 1], dtype=torch.bool))
    assert torch.equal(no_labels[1][1], torch.tensor([0, 0, 0, 1, 0, 0, 0, 0], dtype=torch.bool))
    with pytest.raises(ValueError, match="labels"):
        L.dense_and_empty_masks(depth, labels[:1], 20.0)
    with pytest.raises(TypeError, match="depth"):
        L.dense_and_empty_masks(depth.long(), labels, 20.0)


def test_depth_loss_by_hand():
    target = torch.tensor([[1.0, 2.0], [30.0, float("nan")]])
    pred = torch.tensor([[1.5, 1.0], [0.0, 7.0]], requires_grad=True)
    dense, _ = L.dense_and_empty_masks(target, None, 20.0)
    loss = L.depth_l1_loss(pred, target, dense)
    assert loss.item() == pytest.approx((0.5 + 1.0) / 2 / 2.0)  # mean |err| on dense / max dense depth (2 m)
    loss.backward()
    torch.testing.assert_close(pred.grad, torch.tensor([[0.25, -0.25], [0.0, 0.0]]))


def test_alpha_losses_by_hand():
    alpha = torch.tensor([[0.2, 0.5], [0.9, 1.0]])
    mask = torch.tensor([[True, False], [True, True]])
    assert L.empty_space_loss(alpha, mask, 2.0).item() == pytest.approx((0.04 + 0.81 + 1.0) / 3)
    assert L.dense_loss(alpha, mask, 2.0).item() == pytest.approx((0.64 + 0.01 + 0.0) / 3)
    assert L.empty_space_loss(alpha, mask, 0.5).item() == pytest.approx((math.sqrt(0.2) + math.sqrt(0.9) + 1) / 3)
    with pytest.raises(TypeError, match="empty"):
        L.empty_space_loss(alpha, mask.float(), 2.0)


def test_semantic_nll_by_hand_with_labels_and_probabilities():
    p = torch.tensor([[[0.7, 0.2, 0.1], [0.0, 0.5, 0.5], [0.3, 0.3, 0.3]]])  # [1, 3, 3], not normalised
    labels = torch.tensor([[0, 0, 2]])
    dense = torch.tensor([[True, True, False]])
    eps = 1e-4
    want = (-math.log(0.7) - math.log(eps)) / 2  # a zero probability is clamped to eps
    assert L.semantic_nll_loss(p, labels, dense, eps).item() == pytest.approx(want, rel=1e-6)
    q = torch.tensor([[[0.5, 0.5, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]])
    want_soft = (-(0.5 * math.log(0.7) + 0.5 * math.log(0.2)) - math.log(0.5)) / 2
    assert L.semantic_nll_loss(p, q, dense, eps).item() == pytest.approx(want_soft, rel=1e-6)
    with pytest.raises(ValueError, match="target"):
        L.semantic_nll_loss(p, torch.tensor([[0, 3, 1]]), dense, eps)


def test_empty_masks_give_zero_loss_and_finite_gradients():
    h, w = 6, 7
    alpha = torch.full((h, w), 0.5, requires_grad=True)
    depth_pred = torch.full((h, w), 3.0, requires_grad=True)
    sem = torch.full((h, w, NUM_CLASSES), 1.0 / NUM_CLASSES, requires_grad=True)
    target_depth = torch.full((h, w), float("inf"))  # an all-sky frame: nothing dense
    labels = torch.full((h, w), SKY, dtype=torch.uint8)
    dense, empty = L.dense_and_empty_masks(target_depth, labels, 20.0)
    assert not dense.any() and empty.all()
    nothing = torch.zeros(h, w, dtype=torch.bool)
    terms = [L.depth_l1_loss(depth_pred, target_depth, dense), L.dense_loss(alpha, dense, 2.0),
             L.semantic_nll_loss(sem, labels, dense), L.empty_space_loss(alpha, nothing, 0.5)]
    for t in terms:
        assert t.item() == 0.0
    sum(terms).backward()
    for x in (alpha, depth_pred, sem):
        assert torch.isfinite(x.grad).all() and not x.grad.any()


def fake_render(h, w, gen, device):
    def leaf(*shape, lo=0.0, hi=1.0):
        return (lo + (hi - lo) * torch.rand(*shape, generator=gen)).to(device).requires_grad_(True)

    alpha = leaf(h, w, lo=0.05, hi=0.95)
    return SimpleNamespace(rgb=leaf(h, w, 3), depth=leaf(h, w, lo=0.5, hi=25.0), depth_normalized=leaf(h, w, hi=25.0),
                           alpha=alpha, semantics=leaf(h, w, NUM_CLASSES))


def fake_view(seed, device, h=16, w=20):
    """A fake render and a random target for it: (render, depth with NaNs, class ids, rgb uint8, generator)."""
    gen = torch.Generator().manual_seed(seed)
    out = fake_render(h, w, gen, device)
    depth = (torch.rand(h, w, generator=gen) * 30.0).to(device)
    depth[0, :5] = float("nan")
    labels = torch.randint(0, NUM_CLASSES, (h, w), generator=gen).to(torch.uint8).to(device)
    rgb = torch.randint(0, 256, (h, w, 3), generator=gen, dtype=torch.uint8).to(device)
    return out, depth, labels, rgb, gen


@pytest.mark.parametrize("device", DEVICES)
def test_total_loss_is_the_weighted_sum_of_the_terms(device):
    out, depth, labels, rgb, gen = fake_view(2, device)
    log_scales = torch.randn(50, 3, generator=gen).to(device).requires_grad_(True)
    cfg = L.LossConfig(rgb_weight=1.0, depth_weight=0.5, empty_weight=0.3, dense_weight=0.2, semantic_weight=0.7,
                       scale_ratio_weight=0.1, max_scale_ratio=2.0, alpha_exponent=2.0, max_depth=20.0,
                       use_normalized_depth=False)
    total, logged = L.total_loss(out, L.LossTarget(rgb=rgb, depth=depth, labels=labels), cfg, log_scales=log_scales)

    dense, empty = L.dense_and_empty_masks(depth, labels, 20.0)
    terms = {
        "rgb": L.reconstruction_loss(out.rgb, rgb.float() / 255.0, cfg.dssim_lambda),
        "depth": L.depth_l1_loss(out.depth, depth, dense),
        "empty": L.empty_space_loss(out.alpha, empty, 2.0),
        "dense": L.dense_loss(out.alpha, dense, 2.0),
        "semantic": L.semantic_nll_loss(out.semantics, labels, dense),
        "scale_ratio": L.scale_ratio_loss(log_scales, 2.0),
    }
    weights = {"rgb": 1.0, "depth": 0.5, "empty": 0.3, "dense": 0.2, "semantic": 0.7, "scale_ratio": 0.1}
    want = sum(weights[k] * v for k, v in terms.items())
    assert total.item() == pytest.approx(want.item(), rel=1e-6)
    assert set(logged) == set(terms) | {"l1", "ssim", "total"}
    for k, v in terms.items():
        assert logged[k] == pytest.approx(v.item(), rel=1e-6) and v.item() > 0
    total.backward()
    for x in (out.rgb, out.depth, out.alpha, out.semantics, log_scales):
        assert x.grad is not None and torch.isfinite(x.grad).all()
    assert out.depth_normalized.grad is None

    # a zero weight drops the term; normalised depth swaps the depth source; no depth -> image terms only
    cfg2 = L.LossConfig(semantic_weight=0.0, use_normalized_depth=True, max_depth=20.0)
    _, logged2 = L.total_loss(out, L.LossTarget(rgb=rgb, depth=depth, labels=labels), cfg2)
    assert "semantic" not in logged2 and "scale_ratio" not in logged2
    assert logged2["depth"] == pytest.approx(L.depth_l1_loss(out.depth_normalized, depth, dense).item(), rel=1e-6)
    _, logged3 = L.total_loss(out, L.LossTarget(rgb=rgb), cfg)
    assert set(logged3) == {"rgb", "l1", "ssim", "total"}


def test_loss_config_rejects_bad_values_naming_the_field():
    with pytest.raises(ValueError, match="depth_weight"):
        L.LossConfig(depth_weight=-1.0)
    with pytest.raises(ValueError, match="dssim_lambda"):
        L.LossConfig(dssim_lambda=1.5)
    with pytest.raises(ValueError, match="alpha_exponent"):
        L.LossConfig(alpha_exponent=0.0)
    with pytest.raises(ValueError, match="max_depth"):
        L.LossConfig(max_depth=float("nan"))
    with pytest.raises(TypeError, match="use_normalized_depth"):
        L.LossConfig(use_normalized_depth=1)


def test_ssim_gradient_matches_finite_differences():
    gen = torch.Generator().manual_seed(3)
    a = torch.rand(12, 13, 2, generator=gen, dtype=torch.float64, requires_grad=True)
    b = torch.rand(12, 13, 2, generator=gen, dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda x: L.ssim(x, b), (a,), eps=1e-6, atol=1e-8)


@pytest.mark.parametrize("device", DEVICES)
def test_a_prepared_target_gives_the_same_terms_and_checks_its_labels_once(device):
    out, depth, ids, rgb, gen = fake_view(4, device)
    probs = torch.softmax(torch.randn(*ids.shape, NUM_CLASSES, generator=gen), -1).to(device)
    for labels in (ids, probs, None):
        raw = L.LossTarget(rgb, depth, labels)
        prepared = L.prepare_target(raw, 20.0, NUM_CLASSES)
        assert prepared.prepared and not raw.prepared
        want = L.dense_and_empty_masks(depth, labels, 20.0)
        assert torch.equal(prepared.dense, want[0]) and torch.equal(prepared.empty, want[1])
        a, b = L.loss_terms(out, raw), L.loss_terms(out, prepared)
        assert list(a) == list(b) and all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(ValueError, match="labels"):
        L.prepare_target(L.LossTarget(rgb, depth, ids + NUM_CLASSES), 20.0, NUM_CLASSES)
