"""The public render() entry: semantics, normalised depth, visibility, the pixel-centre convention."""

import math

import torch

import warpsplat as ws
from warpsplat.camera import intrinsics
from scenes import random_scene


def _render(s, device, **kw):
    d = {k: (v.to(device) if isinstance(v, torch.Tensor) else v) for k, v in s.items()}
    return ws.render(d["means"], d["quats"], d["log_scales"], d["opacity_logits"], d["features"][:, :3],
                     d["viewmat"], d["K"], d["width"], d["height"], **kw)


def test_semantics_are_probabilities_blended_with_the_colour_weights(device):
    s = random_scene(0, n=120, width=37, height=29, channels=3)
    logits = torch.randn(120, 6, generator=torch.Generator().manual_seed(1), device="cpu").to(device)
    out = _render(s, device, semantic_logits=logits)
    # probabilities sum to one per Gaussian, and semantics have a zero background: sum_k = alpha
    assert torch.allclose(out.semantics.sum(-1), out.alpha, atol=1e-5)
    # blending a one-hot class 2 everywhere gives alpha in channel 2 and zeros elsewhere
    onehot = torch.full((120, 6), -30.0, device=device)
    onehot[:, 2] = 30.0
    out1 = _render(s, device, semantic_logits=onehot)
    assert torch.allclose(out1.semantics[..., 2], out1.alpha, atol=1e-5)
    assert out1.semantics[..., [0, 1, 3, 4, 5]].abs().max() < 1e-5
    # the colour channels do not depend on the semantic channels rendered beside them
    assert torch.allclose(out.rgb, _render(s, device).rgb, atol=1e-6)


def test_normalized_depth_of_a_single_plane_is_its_depth(device):
    # a wall of overlapping flat Gaussians at z = 2: expected depth = 2 alpha, normalised depth = 2
    W, H = 32, 24
    g = torch.meshgrid(torch.linspace(-1.2, 1.2, 16), torch.linspace(-1, 1, 12), indexing="ij")
    n = g[0].numel()
    means = torch.stack([g[0].reshape(-1), g[1].reshape(-1), torch.full((n,), 2.0)], -1)
    s = dict(means=means, quats=torch.tensor([[1.0, 0, 0, 0]]).repeat(n, 1),
             log_scales=torch.tensor([[math.log(0.12), math.log(0.12), math.log(1e-3)]]).repeat(n, 1),
             opacity_logits=torch.full((n,), 3.0), features=torch.rand(n, 3), viewmat=torch.eye(4),
             K=intrinsics(30, 30, W / 2, H / 2), width=W, height=H)
    out = _render(s, device)
    hit = out.alpha > 0.5
    assert hit.float().mean() > 0.9
    assert torch.allclose(out.depth_normalized[hit], torch.full_like(out.depth_normalized[hit], 2.0), atol=1e-4)
    assert torch.allclose(out.depth, 2.0 * out.alpha, atol=1e-4)


def test_visibility_and_means2d(device):
    s = random_scene(2, n=50, width=32, height=32)
    s["means"][:10, 2] = -5.0  # behind the camera
    out = _render(s, device)
    assert out.visible.dtype == torch.bool and not out.visible[:10].any() and out.visible[10:].any()
    uv, z = ws.camera.project(s["means"][10:], s["viewmat"], s["K"])
    vis = out.visible[10:].cpu()
    assert torch.allclose(out.means2d[10:].cpu()[vis], uv[vis], atol=1e-4)
    assert torch.allclose(out.depths[10:].cpu()[vis], z[vis], atol=1e-5)


def test_pixel_centres_are_at_half_integers(device):
    # a tiny Gaussian projected onto (u, v) = (5.5, 7.5) lights pixel (5, 7) and its 4 neighbours equally
    W, H = 16, 16
    K = intrinsics(20.0, 20.0, 8.0, 8.0)
    z = 2.0
    p = torch.tensor([[(5.5 - 8.0) / 20 * z, (7.5 - 8.0) / 20 * z, z]])
    s = dict(means=p, quats=torch.tensor([[1.0, 0, 0, 0]]), log_scales=torch.full((1, 3), math.log(0.02)),
             opacity_logits=torch.tensor([5.0]), features=torch.ones(1, 3), viewmat=torch.eye(4), K=K,
             width=W, height=H)
    a = _render(s, device).alpha.cpu()
    assert a.argmax().item() == 7 * W + 5
    assert torch.allclose(a[7, 4], a[7, 6]) and torch.allclose(a[6, 5], a[8, 5]) and a[7, 4] < a[7, 5]
