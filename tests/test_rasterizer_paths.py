"""The rasterizer paths ("tile": shared-memory batches per 16x16 tile, "warp": the same kernels with a
32-thread block per 8x4 part of a tile, "pixel": one thread per pixel) against each other and against
the dense float64 reference: forward values and gradients of every
differentiable input, on random scenes and on the tiled path's edge cases (empty tiles, lists longer
than one batch, blocks that stop early because every pixel is saturated, sizes not divisible by 16).

Tolerances as in test_rasterizer.py: 1e-5 of the output's scale for values, 1e-4 of each gradient's
scale. The two paths blend in the same order with the same arithmetic, so their values agree to 1e-6;
their gradients differ in summation order (block reductions, back-to-front transmittance).
"""

import pytest
import torch
import warp as wp

import warpsplat as ws
from warpsplat.constants import DEFAULT_RASTERIZER_PATHS, ALPHA_MAX, CPU_TILE_SIZE, TILE_SIZE, TRANSMITTANCE_MIN
from warpsplat.kernels.rasterize_tiled import BLOCK_SIZE
from warpsplat.ops.rasterize import (RASTERIZER_PATH_ENV, TILED_BLOCKS, default_path, rasterizer_path, resolve_path,
                                    resolve_tiling, tile_path_available)
from warpsplat.reference import render_reference
from scenes import ARG_ORDER, DIFF_INPUTS, random_scene


def _needs_tile(device):
    if not tile_path_available(device):
        pytest.skip(f"warp {wp.__version__} cannot run the tiled kernels on {device}")


def _render(scene, path, device, dtype=torch.float32, depth_mode="plane", weights=None):
    """Outputs (features, depth, alpha) and, with ``weights``, the gradients of sum(outputs * weights)."""
    a = {k: (v.to(device=device, dtype=dtype).detach().requires_grad_(weights is not None and k in DIFF_INPUTS)
             if isinstance(v, torch.Tensor) else v) for k, v in scene.items()}
    args = [a[k] for k in ARG_ORDER]
    if path == "reference":
        outs = render_reference(*args, background=a["background"], depth_mode=depth_mode)
    else:
        with rasterizer_path(path):
            r = ws.rasterize_features(*args, background=a["background"], depth_mode=depth_mode)
        outs = (r.features, r.depth, r.alpha)
    grads = None
    if weights is not None:
        sum((o * w.to(o)).sum() for o, w in zip(outs, weights)).backward()
        grads = {k: a[k].grad for k in DIFF_INPUTS}
    return outs, grads


def _close(got, want, rel, name):
    got, want = got.detach().double().cpu(), want.detach().double().cpu()
    scale = max(want.abs().max().item(), 1e-3)
    err = (got - want).abs().max().item()
    assert err <= rel * scale, f"{name}: max error {err:.3e} > {rel:.0e} x scale {scale:.3e}"


def _weights(scene, seed):
    g = torch.Generator().manual_seed(seed)
    H, W, C = scene["height"], scene["width"], scene["features"].shape[1]
    return [torch.randn(H, W, C, generator=g), torch.randn(H, W, generator=g), torch.randn(H, W, generator=g)]


TILED = pytest.mark.parametrize("path", sorted(TILED_BLOCKS))  # every tiled path against "pixel"


def _compare_all(scene, device, path, depth_mode="plane", reference=True):
    """A tiled ``path`` vs pixel (values 1e-6, gradients 1e-4) and both vs the float64 reference."""
    w = _weights(scene, 123)
    tile = _render(scene, path, device, depth_mode=depth_mode, weights=w)
    pixel = _render(scene, "pixel", device, depth_mode=depth_mode, weights=w)
    want = _render(scene, "reference", "cpu", torch.float64, depth_mode, w) if reference else None
    for i, name in enumerate(("features", "depth", "alpha")):
        _close(tile[0][i], pixel[0][i], 1e-6, f"{path} vs pixel {name}")
        if want:
            _close(tile[0][i], want[0][i], 1e-5, f"{path} vs reference {name}")
    for k in DIFF_INPUTS:
        _close(tile[1][k], pixel[1][k], 1e-4, f"{path} vs pixel d/d{k}")
        if want:
            assert want[1][k].abs().max() > 0, f"degenerate scene: zero reference gradient for {k}"
            _close(tile[1][k], want[1][k], 1e-4, f"{path} vs reference d/d{k}")
    return tile


@TILED
@pytest.mark.parametrize("channels,size,depth_mode", [(3, (37, 29), "plane"), (10, (16, 32), "plane"),
                                                      (10, (50, 20), "center")])
def test_random_scenes_agree(device, path, channels, size, depth_mode):
    _needs_tile(device)
    scene = random_scene(channels + size[0], n=120, width=size[0], height=size[1], channels=channels)
    outs = _compare_all(scene, device, path, depth_mode)
    assert outs[0][2].max() > 0.5, "scene should cover the image"


def _crowd(n, opacity_logit, sigma_px, width=40, height=24, seed=0):
    """n Gaussians with centres inside image tile (0, 0) (depths 2..4 m), the other tiles empty."""
    s = random_scene(seed, n=n, width=width, height=height, channels=3)
    K = s["K"]
    g = torch.Generator().manual_seed(seed)
    uv = 3 + torch.rand(n, 2, generator=g) * (TILE_SIZE - 6)
    z = 2 + 2 * torch.rand(n, generator=g)
    s["means"] = torch.stack([(uv[:, 0] - K[0, 2]) / K[0, 0] * z, (uv[:, 1] - K[1, 2]) / K[1, 1] * z, z], -1)
    s["viewmat"] = torch.eye(4)
    s["log_scales"] = torch.log(sigma_px * z / K[0, 0])[:, None] + 0.2 * torch.randn(n, 3, generator=g)
    s["opacity_logits"] = torch.full((n,), float(opacity_logit))
    return s


def _intersections(scene, device) -> int:
    a = {k: (v.to(device) if isinstance(v, torch.Tensor) else v) for k, v in scene.items()}
    return ws.rasterize_features(*[a[k] for k in ARG_ORDER]).num_intersections


@TILED
def test_translucent_crowd_walks_several_batches(device, path):
    # ~0.018 opacity each: a pixel saturates only after hundreds of splats, in the list's 2nd or 3rd batch
    _needs_tile(device)
    scene = _crowd(700, -4.0, 5.0)
    assert _intersections(scene, device) > 2 * BLOCK_SIZE
    outs = _compare_all(scene, device, path, reference=False)  # (the dense reference: test_rasterizer_edges)
    alpha = outs[0][2][:TILE_SIZE, :TILE_SIZE]
    assert alpha.max() > 1 - 10 * TRANSMITTANCE_MIN, "some pixels should reach the transmittance stop"
    assert alpha.min() < 0.99, "and some should not (they walk the whole list)"
    assert (outs[0][2][:, 2 * TILE_SIZE:] == 0).all(), "the tiles right of the crowd are empty"


@TILED
def test_opaque_crowd_stops_the_block_early(device, path):
    # opaque splats covering the whole tile: every pixel saturates in the first batch of a 3-batch list
    _needs_tile(device)
    scene = _crowd(600, 4.0, 12.0, width=16, height=16)
    assert _intersections(scene, device) > 2 * BLOCK_SIZE
    alpha = _compare_all(scene, device, path)[0][2]
    # every pixel took the transmittance stop (without it 600 opaque splats would leave T ~ 0, alpha = 1);
    # the stop leaves T in [T_MIN, T_MIN / (1 - ALPHA_MAX))
    assert alpha.min() > 1 - TRANSMITTANCE_MIN / (1 - ALPHA_MAX) and alpha.max() <= 1 - TRANSMITTANCE_MIN + 1e-6


@TILED
def test_tiny_image_and_sparse_scene(device, path):
    # 5x3 px (one partial tile) and a 70x45 view where most tiles are empty
    _needs_tile(device)
    _compare_all(random_scene(9, n=6, width=5, height=3, channels=3), device, path)
    sparse = random_scene(10, n=40, width=70, height=45, channels=3, spread=0.3, log_scale=-3.5)
    outs = _compare_all(sparse, device, path)
    assert (outs[0][2] == 0).float().mean() > 0.5, "most of the view should be empty"


@TILED
def test_zero_gaussians_render_the_background_on_the_tiled_paths(device, path):
    _needs_tile(device)
    bg = torch.tensor([0.2, 0.4, 0.6], device=device, requires_grad=True)
    e = lambda *s: torch.zeros(*s, device=device)  # noqa: E731
    K = torch.tensor([[20.0, 0, 10], [0, 20.0, 8], [0, 0, 1]], device=device)
    with rasterizer_path(path):
        r = ws.rasterize_features(e(0, 3), e(0, 4), e(0, 3), e(0), e(0, 3), torch.eye(4, device=device), K, 21, 17,
                                  background=bg)
    assert torch.equal(r.features, bg.detach().expand(17, 21, 3)) and (r.alpha == 0).all()
    r.features.sum().backward()
    assert torch.allclose(bg.grad, torch.full((3,), 17.0 * 21.0, device=device))


def test_tile_launch_on_the_cpu_leaves_warp_config_as_it_was():
    _needs_tile(torch.device("cpu"))
    before = wp.config.enable_cpu_blocks
    scene = random_scene(11, n=10, width=16, height=16)
    _render(scene, "tile", "cpu", weights=_weights(scene, 0))
    assert wp.config.enable_cpu_blocks == before


def test_path_selection(monkeypatch):
    monkeypatch.delenv(RASTERIZER_PATH_ENV, raising=False)  # the defaults, whatever the suite runs under
    cpu, cuda = torch.device("cpu"), torch.device("cuda")
    for dev in (cpu, cuda):
        assert default_path(dev) == DEFAULT_RASTERIZER_PATHS[dev.type] == resolve_path(None, dev)
    with rasterizer_path("pixel"):
        assert resolve_path(None, cuda) == "pixel"
        with rasterizer_path("tile"):
            assert resolve_path(None, cuda) == "tile"
            assert resolve_path("pixel", cuda) == "pixel", "an explicit path wins over the context"
        assert resolve_path(None, cuda) == "pixel"
    assert resolve_path("warp", cuda) == "warp"
    with pytest.raises(ValueError, match="path"):
        resolve_path("shared", cpu)
    with pytest.raises(ValueError, match="path"):
        with rasterizer_path("gpu"):
            pass


def test_tile_side_follows_the_path():
    """The "tile" path bins on TILE_SIZE tiles (its blocks are TILE_SIZE^2 threads) and takes no other
    side; "pixel" takes any, by default the device's."""
    cpu, cuda = torch.device("cpu"), torch.device("cuda")
    assert resolve_tiling("pixel", None, cpu) == ("pixel", CPU_TILE_SIZE)
    assert resolve_tiling("pixel", None, cuda) == ("pixel", TILE_SIZE)
    assert resolve_tiling("pixel", 5, cuda) == ("pixel", 5)
    assert resolve_tiling("tile", None, cuda) == ("tile", TILE_SIZE) == resolve_tiling("tile", TILE_SIZE, cuda)
    assert resolve_tiling("warp", None, cuda) == ("warp", TILE_SIZE)
    with pytest.raises(ValueError, match="tile_size must be 16 on the 'warp'"):
        resolve_tiling("warp", CPU_TILE_SIZE, cuda)
    with rasterizer_path("tile"):
        assert resolve_tiling(None, None, cuda) == ("tile", TILE_SIZE)
        with pytest.raises(ValueError, match="tile_size"):
            resolve_tiling(None, CPU_TILE_SIZE, cuda)
    with pytest.raises(ValueError, match="tile_size"):
        resolve_tiling("pixel", 0, cpu)


def test_the_tile_path_bins_on_its_own_tiles(device):
    """Under rasterizer_path("tile") a render with no tile_size bins on TILE_SIZE tiles (as many
    intersections as "pixel" at TILE_SIZE; on the CPU "pixel" would take CPU_TILE_SIZE) and gives the
    same image; asking "tile" for another side is a ValueError naming tile_size."""
    _needs_tile(device)
    s = random_scene(12, n=60, width=37, height=29)
    a = {k: (v.to(device) if isinstance(v, torch.Tensor) else v) for k, v in s.items()}
    args = [a[k] for k in ARG_ORDER]
    with rasterizer_path("pixel"):
        want = ws.rasterize_features(*args, background=a["background"], tile_size=TILE_SIZE)
        small = ws.rasterize_features(*args, background=a["background"], tile_size=CPU_TILE_SIZE)
    with rasterizer_path("tile"):
        got = ws.rasterize_features(*args, background=a["background"])
        with pytest.raises(ValueError, match="tile_size"):
            ws.rasterize_features(*args, background=a["background"], tile_size=CPU_TILE_SIZE)
    assert got.num_intersections == want.num_intersections != small.num_intersections
    _close(got.features, want.features, 1e-6, "tile vs pixel features")
    _close(got.depth, want.depth, 1e-6, "tile vs pixel depth")


def test_environment_variable_overrides_the_default_path(monkeypatch):
    cpu, cuda = torch.device("cpu"), torch.device("cuda")
    monkeypatch.setenv(RASTERIZER_PATH_ENV, "pixel")
    assert default_path(cuda) == "pixel" and resolve_path(None, cuda) == "pixel"
    with rasterizer_path("tile"):
        assert resolve_path(None, cuda) == "tile", "the context wins over the environment"
    monkeypatch.setenv(RASTERIZER_PATH_ENV, "tile")
    assert default_path(cuda) == "tile"
    assert default_path(cpu) == ("tile" if tile_path_available(cpu) else "pixel")
    monkeypatch.setenv(RASTERIZER_PATH_ENV, "warp")
    assert default_path(cuda) == "warp"
    monkeypatch.setenv(RASTERIZER_PATH_ENV, "fast")
    with pytest.raises(ValueError, match=RASTERIZER_PATH_ENV):
        default_path(cuda)
