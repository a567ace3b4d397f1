"""Camera augmentations of stereo batches: shapes and ranges, left and right drawn apart, every step
consistent with the disparity target (checked by matching a textured plane of known disparity)."""

import pytest
import torch
import torch.nn.functional as F

from warpsplat.perception.raft_stereo.train import disparity_target
from warpsplat.perception.stereo_augment import (StereoAugmentConfig, augment_stereo, camera_effects,
                                                 rectification_error, vignette, zoom_pair)

H, W, D = 48, 96, 6  # image size and the plane's disparity (px)
FX, B = 60.0, 0.2


def _batch(n=2, seed=0):
    """A textured fronto-parallel plane at disparity D: left[x] = right[x - D], as a right camera at
    +baseline along x sees it."""
    g = torch.Generator().manual_seed(seed)
    tex = F.avg_pool2d(torch.rand(n, 3, H, W + D, generator=g), 3, 1, 1) * 255
    left, right = tex[..., :W].contiguous(), tex[..., D:].contiguous()
    return {"left": left.round().to(torch.uint8), "right": right.round().to(torch.uint8),
            "depth": torch.full((n, H, W), FX * B / D), "fx": torch.full((n,), FX), "baseline": torch.full((n,), B)}


def _best_shift(left, right, shifts, rows=slice(8, -8), cols=slice(20, -20)):
    """The horizontal shift s (px) that makes left[x] match right[x - s] best: the largest zero-mean
    normalised cross-correlation of the grey images (blind to gain, offset and colour).  # [3, H, W] x2"""
    def zn(x):
        x = x.mean(0)[rows, cols]
        return (x - x.mean()) / x.std()
    scores = [(zn(left) * zn(torch.roll(right, s, -1))).mean() for s in shifts]
    return shifts[int(torch.stack(scores).argmax())]


def test_camera_effects_shapes_ranges_and_asymmetry():
    b = _batch()
    g = torch.Generator().manual_seed(0)
    x = b["left"].float()
    out_l, out_r = camera_effects(x, g), camera_effects(x, g)  # the same input, two draws
    assert out_l.shape == x.shape and out_l.dtype == torch.float32
    assert out_l.min() >= 0 and out_l.max() <= 255 and torch.isfinite(out_l).all()
    assert (out_l - out_r).abs().mean() > 1.0  # left and right get different cameras
    again = camera_effects(x, torch.Generator().manual_seed(0))
    torch.testing.assert_close(again, out_l, rtol=0, atol=0)  # the generator fixes every draw
    assert (out_l - x).abs().mean() > 1.0


def test_camera_effects_move_no_pixel():
    b = _batch(1)
    g = torch.Generator().manual_seed(3)
    cfg = StereoAugmentConfig(blur_prob=1.0)  # blur every image: it must not move features either
    left, right = camera_effects(b["left"].float(), g, cfg), camera_effects(b["right"].float(), g, cfg)
    assert _best_shift(left[0], right[0], list(range(0, 12))) == D


def test_vignette_darkens_the_corners_only():
    v = vignette(9, 13, torch.tensor([0.4, 0.0]))
    assert v.shape == (2, 1, 9, 13)
    assert v[0, 0, 4, 6] == pytest.approx(1.0) and v[0, 0, 0, 0] == pytest.approx(0.6)
    assert (v[1] == 1).all() and (v[0] <= 1).all()


def test_zoom_scales_the_disparity_and_the_target_follows():
    b = _batch(1)
    s = 1.5  # D = 6 px -> 9 px
    left, right, depth, fx = zoom_pair(b["left"].float(), b["right"].float(), b["depth"], b["fx"], s, 5, 17)
    assert left.shape == (1, 3, H, W) and right.shape == left.shape and depth.shape == (1, H, W)
    assert fx.item() == pytest.approx(FX * s)
    disp, valid = disparity_target(depth, fx, b["baseline"])
    assert valid.all() and torch.allclose(disp, torch.full_like(disp, D * s))
    assert _best_shift(left[0], right[0], list(range(0, 15))) == round(D * s)
    with pytest.raises(ValueError, match="scale"):
        zoom_pair(b["left"].float(), b["right"].float(), b["depth"], b["fx"], 0.9, 0, 0)
    with pytest.raises(ValueError, match="offset"):
        zoom_pair(b["left"].float(), b["right"].float(), b["depth"], b["fx"], 1.5, 0, W)
    inf = torch.full((1, H, W), float("inf"))  # sky stays sky through the nearest resampling
    assert torch.isinf(zoom_pair(left, right, inf, fx, 1.2, 0, 0)[2]).all()


def test_rectification_error_shifts_rows_and_rotates():
    g = torch.Generator().manual_seed(1)
    img = torch.rand(2, 3, H, W, generator=g)
    same = rectification_error(img, torch.zeros(2), torch.zeros(2))
    torch.testing.assert_close(same, img, rtol=0, atol=1e-5)
    down = rectification_error(img, torch.tensor([2.0, -1.0]), torch.zeros(2))
    torch.testing.assert_close(down[0, :, 2:], img[0, :, :-2], rtol=0, atol=1e-5)  # pixel (x, y) -> (x, y + 2)
    torch.testing.assert_close(down[1, :, :-1], img[1, :, 1:], rtol=0, atol=1e-5)
    dot = torch.zeros(1, 1, 41, 41)
    dot[..., 20, 35] = 1.0  # 15 px right of the centre; rotated by 90 degrees it lands 15 px below
    turned = rectification_error(dot, torch.zeros(1), torch.tensor([90.0]))
    assert divmod(int(turned.argmax()), 41) == (35, 20)


def test_augment_stereo_keeps_the_pair_consistent_with_its_target():
    for seed in range(4):
        b = _batch(1, seed)
        out = augment_stereo(b, torch.Generator().manual_seed(seed))
        assert out["left"].shape == (1, 3, H, W) and out["right"].shape == (1, 3, H, W)
        assert out["left"].min() >= 0 and out["left"].max() <= 255
        disp, valid = disparity_target(out["depth"], out["fx"], out["baseline"])
        d = float(disp[valid].mean())
        assert D * 1.0 - 1e-4 <= d <= D * 1.3 + 1e-4  # the zoom range of the defaults
        assert torch.allclose(disp, torch.full_like(disp, d))
        assert abs(_best_shift(out["left"][0], out["right"][0], list(range(0, 12))) - d) <= 1.0
    plain = augment_stereo(b, torch.Generator().manual_seed(0), StereoAugmentConfig(scale=(1.0, 1.0)))
    assert plain["fx"].item() == FX and torch.equal(plain["depth"], b["depth"])
