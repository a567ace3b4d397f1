"""Edge cases of the rasterizer: culling, borders, huge and crowded Gaussians, N = 0, bad inputs."""

import math

import pytest
import torch

import warpsplat as ws
from warpsplat.camera import intrinsics
from warpsplat.constants import CPU_TILE_SIZE, TILE_SIZE, TRANSMITTANCE_MIN
from warpsplat.ops.binning import bin_gaussians, default_tile_size, tile_grid
from warpsplat.ops.rasterize import rasterizer_path, resolve_tiling
from warpsplat.reference import render_reference
from scenes import ARG_ORDER, random_scene

# CUDA gradients of one scene agree to this share of each tensor's largest value (8 float32 ulps: the
# order of the backward's atomic sums changes from run to run)
ATOMIC_ORDER_TOL = 1e-6


def _on(scene, device, dtype=torch.float32):
    return {k: (v.to(device=device, dtype=dtype) if isinstance(v, torch.Tensor) else v) for k, v in scene.items()}


def _both(scene, device):
    a = _on(scene, device)
    r = ws.rasterize_features(*[a[k] for k in ARG_ORDER], background=a["background"])
    b = _on(scene, "cpu", torch.float64)
    ref = render_reference(*[b[k] for k in ARG_ORDER], background=b["background"])
    return r, ref


def _close(r, ref, rel=1e-5):
    for got, want in zip((r.features, r.depth, r.alpha), ref):
        scale = max(want.abs().max().item(), 1e-3)
        assert (got.double().cpu() - want).abs().max().item() <= rel * scale


def _concat(a, b):
    return {k: (torch.cat([a[k], b[k]]) if isinstance(a[k], torch.Tensor) and a[k].dim() and
                a[k].shape[0] == len(a["means"]) and k != "viewmat" else a[k]) for k in a}


def test_gaussians_behind_the_camera_are_culled_and_change_nothing(device):
    front = random_scene(0, n=60, width=32, height=24)
    behind = random_scene(1, n=40, width=32, height=24)
    V = front["viewmat"]
    cam = behind["means"] @ V[:3, :3].T + V[:3, 3]
    cam[:, 2] = -cam[:, 2].abs() - 0.001  # all behind the camera (or right at it)
    cam[:5, 2] = 0.005  # in front, but closer than the near plane
    behind["means"] = (cam - V[:3, 3]) @ V[:3, :3]
    both = _concat(front, behind)
    a = _on(both, device)
    for k in ("means", "quats", "log_scales", "opacity_logits"):
        a[k].requires_grad_(True)
    r = ws.rasterize_features(*[a[k] for k in ARG_ORDER], background=a["background"])
    assert (r.radii[60:] == 0).all()
    f = _on(front, device)
    r_front = ws.rasterize_features(*[f[k] for k in ARG_ORDER], background=f["background"])
    # same lists, same blending (up to the last ulp of torch's vectorised sigmoid)
    assert r.num_intersections == r_front.num_intersections
    assert torch.allclose(r.features, r_front.features, atol=1e-6, rtol=0)
    assert torch.allclose(r.alpha, r_front.alpha, atol=1e-6, rtol=0)
    (r.features.sum() + r.depth.sum()).backward()
    for k in ("means", "quats", "log_scales", "opacity_logits"):
        assert (a[k].grad[60:] == 0).all(), k
        assert a[k].grad[:60].abs().sum() > 0, k


def test_gaussians_on_image_borders_and_corners(device):
    W, H = 37, 29
    s = random_scene(2, n=8, width=W, height=H)
    K = s["K"]
    # centres exactly on the borders, the corners and just outside
    uv = torch.tensor([[0, 0], [W, 0], [0, H], [W, H], [W / 2, 0], [W / 2, H], [-2, H / 2], [W + 2, H / 2]],
                      dtype=torch.float32)
    z = torch.full((8,), 3.0)
    cam = torch.stack([(uv[:, 0] - K[0, 2]) / K[0, 0] * z, (uv[:, 1] - K[1, 2]) / K[1, 1] * z, z], -1)
    s["means"] = (cam - s["viewmat"][:3, 3]) @ s["viewmat"][:3, :3]
    s["opacity_logits"] = torch.full((8,), 3.0)
    r, ref = _both(s, device)
    assert r.alpha.max() > 0.3
    assert (r.radii > 0).all(), "Gaussians straddling the border must be kept"
    _close(r, ref)


def test_one_huge_gaussian_covers_every_tile(device):
    W, H = 50, 37
    s = random_scene(3, n=1, width=W, height=H)
    s["means"] = torch.tensor([[0.0, 0.0, 3.0]]) @ torch.eye(3)
    s["viewmat"] = torch.eye(4)
    s["log_scales"] = torch.full((1, 3), math.log(5.0))
    s["opacity_logits"] = torch.tensor([4.0])
    r, ref = _both(s, device)
    tx, ty = tile_grid(W, H, resolve_tiling(None, None, torch.device(device))[1])  # the render's tiles
    assert r.num_intersections == tx * ty
    assert r.alpha.min() > 0.9
    _close(r, ref)


def test_hundreds_of_gaussians_in_one_tile_stop_at_min_transmittance(device):
    W, H = 32, 32
    s = random_scene(4, n=400, width=W, height=H)
    K, V = s["K"], torch.eye(4)
    g = torch.Generator().manual_seed(0)
    uv = 2 + torch.rand(400, 2, generator=g) * (TILE_SIZE - 4)  # all inside tile (0, 0)
    z = 2 + torch.rand(400, generator=g) * 2
    s["means"] = torch.stack([(uv[:, 0] - K[0, 2]) / K[0, 0] * z, (uv[:, 1] - K[1, 2]) / K[1, 1] * z, z], -1)
    s["viewmat"] = V
    s["log_scales"] = torch.full((400, 3), math.log(0.15))
    s["opacity_logits"] = torch.full((400,), 2.0)
    r, ref = _both(s, device)
    tile0 = r.alpha[:TILE_SIZE, :TILE_SIZE]
    # the early stop was reached: blending ended before T fell below the threshold
    assert tile0.max() > 1 - 10 * TRANSMITTANCE_MIN and tile0.max() <= 1 - TRANSMITTANCE_MIN + 1e-6
    _close(r, ref)


def test_the_tile_size_changes_the_lists_not_the_image_or_its_gradients(device):
    """Each pixel blends the same Gaussians in the same order whatever the tile side (every Gaussian
    with alpha >= ALPHA_MIN at a pixel is in its tile's list, sorted by depth, ties by index), so the
    images agree bit for bit, and so do the gradients on the CPU (pixels run in the same order; on CUDA
    the atomic sums of the backward come in any order); only the list lengths change. On the "pixel"
    path, the one that takes any tile side ("tile" takes TILE_SIZE only: test_rasterizer_paths)."""
    s = random_scene(6, n=300, width=45, height=29, channels=4)
    s["log_scales"] = s["log_scales"] - 1.0  # small splats, as a map of many Gaussians has
    results = {}
    for tile in sorted({1, CPU_TILE_SIZE, 5, TILE_SIZE}):
        a = _on(s, device)
        for k in ("means", "quats", "log_scales", "opacity_logits", "features"):
            a[k].requires_grad_(True)
        with rasterizer_path("pixel"):
            r = ws.rasterize_features(*[a[k] for k in ARG_ORDER], background=a["background"], tile_size=tile)
        (r.features.square().sum() + r.depth.sum() + r.alpha.sum()).backward()
        results[tile] = (r, [a[k].grad for k in ("means", "quats", "log_scales", "opacity_logits", "features")])
    first_r, first_g = results[1]
    assert first_r.alpha.max() > 0.5
    for tile, (r, grads) in results.items():
        for got, want in zip((r.features, r.depth, r.alpha), (first_r.features, first_r.depth, first_r.alpha)):
            assert torch.equal(got, want), f"tile {tile}"
        for got, want in zip(grads, first_g):
            if got.is_cpu:
                assert torch.equal(got, want), f"tile {tile}"
            else:  # float atomics in any order: measured on an H100 (2026-12-22), six runs of the same
                # tile side differ by up to 2.9e-7 of the tensor's largest value, as much as two sides do
                # (elementwise rtol fails where large terms cancel); a real difference is far above this
                torch.testing.assert_close(got, want, rtol=0, atol=ATOMIC_ORDER_TOL * float(want.abs().max()),
                                           msg=lambda m: f"tile {tile}: {m}")
    counts = [results[t][0].num_intersections for t in sorted(results)]
    assert counts == sorted(counts, reverse=True) and counts[0] > counts[-1]  # smaller tiles: more pairs
    b = _on(s, "cpu", torch.float64)
    _close(first_r, render_reference(*[b[k] for k in ARG_ORDER], background=b["background"]))


def test_default_tile_size_follows_the_device():
    assert default_tile_size("cpu") == CPU_TILE_SIZE and default_tile_size(torch.device("cuda", 0)) == TILE_SIZE


@pytest.mark.parametrize("bad", [0, -4, 2.5, True, "4"])
def test_bad_tile_size_is_a_value_error(bad):
    s = random_scene(7, n=3, width=8, height=8)
    with pytest.raises(ValueError, match="tile_size"):
        ws.rasterize_features(*[s[k] for k in ARG_ORDER], tile_size=bad)


def test_zero_gaussians_render_the_background(device):
    bg = torch.tensor([0.2, 0.4, 0.6], device=device, requires_grad=True)
    e = lambda *s: torch.zeros(*s, device=device)  # noqa: E731
    K = intrinsics(20, 20, 10, 8).to(device)
    out = ws.render(e(0, 3), e(0, 4), e(0, 3), e(0), e(0, 3), torch.eye(4, device=device), K, 21, 17,
                    semantic_logits=e(0, 6), background=bg)
    assert out.rgb.shape == (17, 21, 3) and out.semantics.shape == (17, 21, 6)
    assert torch.allclose(out.rgb, bg.detach().expand(17, 21, 3))
    assert (out.alpha == 0).all() and (out.depth == 0).all() and (out.semantics == 0).all()
    out.rgb.sum().backward()
    assert torch.allclose(bg.grad, torch.full((3,), 17.0 * 21.0, device=device))


def test_intersection_overflow_fails_loudly():
    n = 3
    tiles_touched = torch.full((n,), 2**30, dtype=torch.int32)
    z = torch.zeros(n, 2, dtype=torch.int32)
    with pytest.raises(OverflowError, match="overflow"):
        bin_gaussians(z, z, torch.ones(n), tiles_touched, 64, 64)


def _good_inputs():
    s = random_scene(5, n=4, width=16, height=16)
    return [s[k] for k in ARG_ORDER]


@pytest.mark.parametrize(
    "index,bad,exc,name",
    [
        (0, torch.zeros(4, 2), ValueError, "means"),
        (1, torch.zeros(3, 4), ValueError, "quats"),
        (2, torch.zeros(4), ValueError, "log_scales"),
        (3, torch.zeros(4, 1), ValueError, "opacity_logits"),
        (4, torch.zeros(5, 3), ValueError, "features"),
        (5, torch.eye(3), ValueError, "viewmat"),
        (6, torch.eye(4), ValueError, "K"),
        (0, torch.zeros(4, 3, dtype=torch.int64), TypeError, "means"),
        (5, torch.eye(4, dtype=torch.int32), TypeError, "viewmat"),
        (4, [[0.0, 0.0, 0.0]] * 4, TypeError, "features"),
        (7, 0, ValueError, "width"),
        (8, 3.5, ValueError, "height"),
    ],
)
def test_bad_inputs_name_the_argument(index, bad, exc, name):
    args = _good_inputs()
    args[index] = bad
    with pytest.raises(exc, match=name):
        ws.rasterize_features(*args)


@pytest.mark.parametrize("index,name", [(0, "means"), (2, "log_scales"), (5, "viewmat"), (4, "features")])
def test_non_finite_inputs_name_the_argument(index, name):
    args = _good_inputs()
    args[index] = args[index].clone()
    args[index].view(-1)[1] = float("nan") if index % 2 == 0 else float("inf")
    with pytest.raises(ValueError, match=name):
        ws.rasterize_features(*args)


def test_mixed_devices_are_rejected():
    args = _good_inputs()
    args[1] = args[1].to("meta")  # any second device will do; "meta" exists without a GPU
    with pytest.raises(ValueError, match="quats"):
        ws.rasterize_features(*args)


def test_projection_writes_every_output_of_a_culled_gaussian(device, monkeypatch):
    """The projection allocates its outputs uninitialised (no zero fill per render): the kernel itself must
    write every output of every Gaussian, so dirty memory never reaches the binning or the rasterizer."""
    from warpsplat.ops.projection import ProjectGaussians

    scene = random_scene(2, n=30, width=32, height=24)
    V = scene["viewmat"]
    cam = scene["means"] @ V[:3, :3].T + V[:3, 3]
    cam[:10, 2] = -1.0  # behind the camera
    scene["means"] = (cam - V[:3, 3]) @ V[:3, :3]
    opac = torch.sigmoid(scene["opacity_logits"])
    opac[10:15] = 1e-4  # below the alpha threshold: culled too
    empty = torch.empty

    def dirty_empty(*args, **kwargs):  # what an uninitialised allocation may hold
        t = empty(*args, **kwargs)
        return t.fill_(float("nan") if t.is_floating_point() else -7)

    a = _on(scene, device)
    monkeypatch.setattr(torch, "empty", dirty_empty)
    outs = ProjectGaussians.apply(a["means"], a["quats"], a["log_scales"], a["viewmat"], opac.to(device), a["K"],
                                  a["width"], a["height"], 0.01, 1e10, True)
    monkeypatch.setattr(torch, "empty", empty)
    for out in outs:
        assert torch.isfinite(out.float()).all() and (out[:15] == 0).all()
    assert (outs[4][15:] > 0).any()  # the others are projected
