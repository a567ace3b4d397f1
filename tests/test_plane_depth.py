"""Plane depth (``depth_mode="plane"``): the kernels against the float64 reference in that model and
the old centre-depth model, and against the analytic ray-plane depth of a tilted surface."""

import math

import pytest
import torch

import warpsplat as ws
from warpsplat.camera import intrinsics
from warpsplat.reference import render_reference
from scenes import ARG_ORDER, DIFF_INPUTS, random_scene


def _args(scene, dtype, device, grad=False):
    return {k: (v.to(device=device, dtype=dtype).detach().requires_grad_(grad and k in DIFF_INPUTS)
                if isinstance(v, torch.Tensor) else v) for k, v in scene.items()}


def _flat_scene(seed, n, size):
    """Random scene of flat Gaussians (one axis 20x thinner): plane depth differs from centre depth."""
    s = random_scene(seed, n=n, width=size[0], height=size[1], channels=3, log_scale=-1.8)
    g = torch.Generator().manual_seed(seed + 7)
    s["log_scales"][:, torch.randint(0, 3, (1,), generator=g).item()] -= math.log(20.0)
    return s


def _outputs(a, mode, warp):
    if warp:
        r = ws.rasterize_features(*[a[k] for k in ARG_ORDER], background=a["background"], depth_mode=mode)
        return r.features, r.depth, r.alpha
    return render_reference(*[a[k] for k in ARG_ORDER], background=a["background"], depth_mode=mode)


def _close(got, want, rel, name):
    got, want = got.detach().double().cpu(), want.detach().double().cpu()
    scale = max(want.abs().max().item(), 1e-3)
    err = (got - want).abs().max().item()
    assert err <= rel * scale, f"{name}: max error {err:.3e} > {rel:.0e} x {scale:.3e}"


@pytest.mark.parametrize("mode", ["plane", "center"])
@pytest.mark.parametrize("seed", [0, 1])
def test_values_and_gradients_match_reference(device, mode, seed):
    size = (37, 29)
    scene = _flat_scene(seed, 90, size)
    gen = torch.Generator().manual_seed(seed + 50)
    weights = [torch.randn(size[1], size[0], 3, generator=gen), torch.randn(size[1], size[0], generator=gen),
               torch.randn(size[1], size[0], generator=gen)]
    results = []
    for warp, dtype, dev in ((True, torch.float32, device), (False, torch.float64, "cpu")):
        a = _args(scene, dtype, dev, grad=True)
        outs = _outputs(a, mode, warp)
        sum((o * w.to(o)).sum() for o, w in zip(outs, weights)).backward()
        results.append((outs, {k: a[k].grad for k in DIFF_INPUTS}))
    (got, got_g), (want, want_g) = results
    for g, w, name in zip(got, want, ("features", "depth", "alpha")):
        _close(g, w, 1e-5, name)
    for k in DIFF_INPUTS:
        assert want_g[k].abs().max() > 0, f"degenerate scene for {k}"
        _close(got_g[k], want_g[k], 1e-4, f"d loss / d {k}")


def test_plane_depth_differs_from_centre_depth():
    scene = _flat_scene(2, 90, (37, 29))
    a = _args(scene, torch.float64, "cpu")
    plane, centre = _outputs(a, "plane", False)[1], _outputs(a, "center", False)[1]
    assert (plane - centre).abs().max() > 1e-2  # the test above compares two different models


def _tilted_ground(depth_mode, device):
    """Flat discs on the ground plane y = 1 (camera 1 m above it, looking along +z), seen at a grazing
    angle; returns the rendered normalised depth, the analytic ray-plane depth and the hit mask."""
    W, H = 48, 32
    K = intrinsics(40.0, 40.0, W / 2, H / 2)
    xs, zs = torch.meshgrid(torch.linspace(-6, 6, 49), torch.linspace(1.5, 12, 43), indexing="ij")
    n = xs.numel()
    means = torch.stack([xs.reshape(-1), torch.ones(n), zs.reshape(-1)], -1)
    # the disc's thin axis along y: rotate the local z axis onto y (90 degrees about x)
    quats = torch.tensor([[math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0]]).repeat(n, 1)
    log_scales = torch.tensor([[math.log(0.2), math.log(0.2), math.log(0.01)]]).repeat(n, 1)
    out = ws.render(means.to(device), quats.to(device), log_scales.to(device), torch.full((n,), 4.0, device=device),
                    torch.rand(n, 3).to(device), torch.eye(4, device=device), K.to(device), W, H,
                    depth_mode=depth_mode)
    v = torch.arange(H, dtype=torch.float32) + 0.5
    ray_y = (v - K[1, 2]) / K[1, 1]  # y of the ray at z = 1
    truth = (1.0 / ray_y.clamp_min(1e-6))[:, None].expand(H, W)  # the ray meets y = 1 at z = 1 / ray_y
    hit = (out.alpha.cpu() > 0.9) & (ray_y[:, None] > 0.12) & (truth < 9.0)
    return out.depth_normalized.cpu(), truth, hit


def test_plane_depth_of_tilted_ground_is_the_ray_plane_depth(device):
    plane, truth, hit = _tilted_ground("plane", device)
    centre, _, _ = _tilted_ground("center", device)
    assert hit.float().mean() > 0.3
    rel_plane = ((plane - truth).abs() / truth)[hit]
    rel_centre = ((centre - truth).abs() / truth)[hit]
    assert rel_plane.max() < 5e-3, rel_plane.max()
    assert rel_centre.mean() > 5 * rel_plane.mean()  # the centre depth is biased there


def test_depth_mode_is_checked():
    s = random_scene(0, n=4, width=16, height=16)
    with pytest.raises(ValueError, match="depth_mode"):
        ws.rasterize_features(*[s[k] for k in ARG_ORDER], depth_mode="mean")
    with pytest.raises(ValueError, match="depth_mode"):
        render_reference(*[s[k] for k in ARG_ORDER], depth_mode="mean")


def test_depth_gradients_through_the_plane_match_reference(device):
    # a depth-only loss on Gaussians of every flatness: the slope's paths to quats (the normal) and
    # log-scales (the flatness 1 - (s_min / s_mid)^2) are not hidden behind the colour's gradients
    size = (29, 23)
    scene = random_scene(5, n=70, width=size[0], height=size[1], channels=3, log_scale=-1.8)
    weight = torch.randn(size[1], size[0], generator=torch.Generator().manual_seed(9))
    grads = []
    for warp, dtype, dev in ((True, torch.float32, device), (False, torch.float64, "cpu")):
        a = _args(scene, dtype, dev, grad=True)
        plane = _outputs(a, "plane", warp)[1]
        (plane * weight.to(plane)).sum().backward()
        grads.append({k: a[k].grad for k in ("means", "quats", "log_scales", "viewmat")})
    for k in grads[1]:
        assert grads[1][k].abs().max() > 0
        _close(grads[0][k], grads[1][k], 1e-4, f"d depth / d {k}")
