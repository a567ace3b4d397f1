"""The Warp rasterizer against the dense float64 torch reference: forward values and gradients.

Tolerances: the kernels compute in float32 and blend at most a few hundred terms per pixel, each
O(1), so forward errors are a few float32 ulps of the output scale (observed ~1e-7 relative); we allow
1e-5 of the output's scale. Gradients go through longer chains (conic inversion, 1 / (1 - alpha) up to
100, the EWA Jacobian), observed ~1e-6 relative to the largest gradient of each tensor; we allow 1e-4
of that scale per element.
"""

import pytest
import torch

import warpsplat as ws
from warpsplat.reference import render_reference
from scenes import ARG_ORDER, DIFF_INPUTS, random_scene

SIZES = [(16, 16), (37, 29), (50, 20), (24, 41)]  # multiples of 16 and not, square and not


def _args(scene, names, dtype, device, requires_grad=False):
    out = {}
    for k in names:
        v = scene[k]
        if isinstance(v, torch.Tensor):
            v = v.to(device=device, dtype=dtype).detach().requires_grad_(requires_grad and k in DIFF_INPUTS)
        out[k] = v
    return out


def _warp_render(a):
    r = ws.rasterize_features(*[a[k] for k in ARG_ORDER], background=a["background"])
    return r.features, r.depth, r.alpha


def _ref_render(a):
    return render_reference(*[a[k] for k in ARG_ORDER], background=a["background"])


def _assert_close(got, want, rel, name):
    got = got.detach().double().cpu()
    want = want.detach().double().cpu()
    scale = max(want.abs().max().item(), 1e-3)
    err = (got - want).abs().max().item()
    assert err <= rel * scale, f"{name}: max error {err:.3e} > {rel:.0e} x scale {scale:.3e}"


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("size", SIZES)
def test_forward_matches_reference(device, seed, size):
    scene = random_scene(seed, n=150, width=size[0], height=size[1], channels=4)
    got = _warp_render(_args(scene, list(scene), torch.float32, device))
    want = _ref_render(_args(scene, list(scene), torch.float64, "cpu"))
    assert got[2].max() > 0.5, "scene should cover the image"
    for g, w, name in zip(got, want, ("features", "depth", "alpha")):
        assert g.device.type == device.type
        _assert_close(g, w, 1e-5, name)


@pytest.mark.parametrize("seed", [3, 4])
@pytest.mark.parametrize("size", [(37, 29), (16, 32)])
def test_gradients_match_reference(device, seed, size):
    scene = random_scene(seed, n=80, width=size[0], height=size[1], channels=5)
    g = torch.Generator().manual_seed(seed + 100)
    H, W = size[1], size[0]
    weights = [torch.randn(H, W, 5, generator=g), torch.randn(H, W, generator=g), torch.randn(H, W, generator=g)]

    def grads(render, dtype, dev):
        a = _args(scene, list(scene), dtype, dev, requires_grad=True)
        outs = render(a)
        loss = sum((o * w.to(o)).sum() for o, w in zip(outs, weights))
        loss.backward()
        return {k: a[k].grad for k in DIFF_INPUTS}

    got = grads(_warp_render, torch.float32, device)
    want = grads(_ref_render, torch.float64, "cpu")
    for k in DIFF_INPUTS:
        assert got[k] is not None, f"no gradient for {k}"
        assert want[k].abs().max() > 0, f"degenerate scene: zero reference gradient for {k}"
        _assert_close(got[k], want[k], 1e-4, f"d loss / d {k}")


def test_float64_inputs_get_float64_gradients():
    scene = random_scene(7, n=20, width=16, height=16)
    a = _args(scene, list(scene), torch.float64, "cpu", requires_grad=True)
    f, d, al = _warp_render(a)
    (f.sum() + d.sum() + al.sum()).backward()
    assert a["means"].grad.dtype == torch.float64 and a["viewmat"].grad.dtype == torch.float64
