"""The one-pass SSIM (warpsplat.mapping.ssim) against an independent plain-torch SSIM: a full 2-D
Gaussian kernel (the outer product of the 1-D window, 11x11) on a reflect-padded image, every moment
blurred on its own, differentiated by autograd; float64, values and gradients to ~1e-10."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from warpsplat.mapping import losses as L
from warpsplat.mapping import ssim as S

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


def ssim_2d(a: torch.Tensor, b: torch.Tensor, window: int = 11, sigma: float = 1.5) -> torch.Tensor:
    """Mean SSIM of ``[H, W, C]`` images with a 2-D window (not separable), reflect borders, autograd."""
    x = torch.arange(window, dtype=torch.float64) - window // 2
    g = torch.tensor([math.exp(-(v * v) / (2 * sigma * sigma)) for v in x.tolist()], dtype=torch.float64)
    k2 = torch.outer(g, g) / g.sum() ** 2
    k2 = k2.to(a)[None, None]
    r = window // 2

    def blur(m):  # [H, W] -> [H, W]
        return F.conv2d(F.pad(m[None, None], (r, r, r, r), mode="reflect"), k2)[0, 0]

    c1, c2 = 0.01**2, 0.03**2
    maps = []
    for c in range(a.shape[2]):
        p, t = a[..., c], b[..., c]
        mp, mt = blur(p), blur(t)
        vp, vt, cov = blur(p * p) - mp * mp, blur(t * t) - mt * mt, blur(p * t) - mp * mt
        maps.append((2 * mp * mt + c1) * (2 * cov + c2) / ((mp * mp + mt * mt + c1) * (vp + vt + c2)))
    return torch.stack(maps).mean()


def images(h, w, c, seed, device="cpu"):
    gen = torch.Generator().manual_seed(seed)
    a = torch.rand(h, w, c, generator=gen, dtype=torch.float64)
    b = (0.6 * a + 0.4 * torch.rand(h, w, c, generator=gen, dtype=torch.float64)).clamp(0, 1)
    return a.to(device), b.to(device)


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("shape", [(6, 6, 1), (7, 9, 3), (23, 18, 3), (40, 33, 2)])
def test_value_and_gradient_match_a_2d_window_reference_in_float64(device, shape):
    a, b = images(*shape, seed=sum(shape), device=device)
    pa = a.clone().requires_grad_(True)
    got = S.ssim(pa, b)
    (g_got,) = torch.autograd.grad(got, pa)
    ra = a.clone().requires_grad_(True)
    want = ssim_2d(ra, b)
    (g_want,) = torch.autograd.grad(want, ra)
    assert abs(got.item() - want.item()) < 1e-12
    # gradients of a mean over ~1e3 pixels are ~1e-3 per pixel: compare to 1e-10 of their largest
    scale = g_want.abs().max().item()
    assert scale > 0 and (g_got - g_want).abs().max().item() < 1e-10 * scale


@pytest.mark.parametrize("device", DEVICES)
def test_float32_agrees_with_the_float64_reference(device):
    a, b = images(48, 64, 3, seed=5, device=device)
    pa = a.float().requires_grad_(True)
    got = S.ssim(pa, b.float())
    (g_got,) = torch.autograd.grad(got, pa)
    ra = a.clone().requires_grad_(True)
    want = ssim_2d(ra, b)
    (g_want,) = torch.autograd.grad(want, ra)
    assert abs(got.item() - want.item()) < 1e-6
    assert (g_got.double() - g_want).abs().max().item() < 1e-4 * g_want.abs().max().item()


def test_blur_adjoint_is_the_transpose_of_the_blur():
    gen = torch.Generator().manual_seed(7)
    g = S.gaussian_window(11, 1.5, torch.float64, torch.device("cpu"))
    for h, w in ((6, 6), (6, 11), (13, 7), (30, 31)):
        x = torch.randn(4, h, w, generator=gen, dtype=torch.float64)
        y = torch.randn(4, h, w, generator=gen, dtype=torch.float64)
        lhs, rhs = (S.blur(x, g) * y).sum(), (x * S.blur_adjoint(y, g)).sum()
        assert abs(lhs.item() - rhs.item()) < 1e-12 * max(1.0, abs(lhs.item()))


def test_gradcheck_identical_images_and_no_target_gradient():
    a, b = images(9, 8, 2, seed=3)
    pa = a.clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda x: S.ssim(x, b), (pa,), eps=1e-6, atol=1e-9)
    assert S.ssim(a, a.clone()).item() == pytest.approx(1.0, abs=1e-12)
    tb = b.clone().requires_grad_(True)
    out = S.ssim(pa, tb)
    out.backward()
    assert tb.grad is None and pa.grad is not None
    assert L.ssim is S.ssim  # the D-SSIM term is this one


def test_bad_inputs_are_refused():
    a, b = images(9, 8, 2, seed=4)
    with pytest.raises(ValueError, match="shape of target"):
        S.ssim(a, b[:8])
    with pytest.raises(ValueError, match=r"\[H, W, C\]"):
        S.ssim(a[..., 0], b[..., 0])
    with pytest.raises(ValueError, match="wider and taller"):
        S.ssim(a[:5], b[:5])


def test_the_ssim_benchmark_runs_and_writes_both_implementations(tmp_path, capsys):
    import json

    from benchmark_scripts import load_script

    out = tmp_path / "bench_ssim.json"
    assert load_script("bench_ssim").main(["--device", "cpu", "--sizes", "32x24", "--repeats", "1",
                                           "--out", str(out)]) == 0
    (row,) = json.loads(out.read_text())["rows"]
    assert row["forward+backward ratio"] > 0 and row["value difference"] < 1e-6
    assert row["gradient difference / max"] < 1e-5
    assert "ratio = previous / one-pass" in capsys.readouterr().out
