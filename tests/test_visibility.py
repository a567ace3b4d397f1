"""Per-Gaussian blend weights (mapping.visibility) against the float64 torch reference, and the
map-management rule that removes what no held keyframe draws.

Tolerance: a weight is the gradient of the image's sum with respect to a constant feature, so it
inherits the rasterizer's gradient tolerance (1e-4 of the largest, tests/test_rasterizer.py)."""

import torch

from warpsplat.camera import Camera, intrinsics
from warpsplat.frame import Frame
from warpsplat.mapping.config import MapperConfig, PruneConfig
from warpsplat.mapping.insertions import UNKNOWN_FRAME
from warpsplat.mapping.mapper import Mapper
from warpsplat.mapping.visibility import blend_weights, max_blend_weights, unseen_mask
from warpsplat.reference import render_reference
from scenes import random_scene


def _params(means, log_scales, opacity_logits, device):
    n = means.shape[0]
    quats = torch.zeros(n, 4)
    quats[:, 0] = 1
    return {"means": means.to(device), "quats": quats.to(device), "log_scales": log_scales.to(device),
            "opacity_logits": opacity_logits.to(device), "colors": torch.full((n, 3), 0.5, device=device)}


def test_blend_weights_match_the_reference(device):
    s = random_scene(5, n=90, width=37, height=29)
    params = {"means": s["means"], "quats": s["quats"], "log_scales": s["log_scales"],
              "opacity_logits": s["opacity_logits"], "colors": s["features"][:, :3]}
    camera = Camera(s["viewmat"].to(device), s["K"].to(device), s["width"], s["height"])
    got, touched = blend_weights({k: v.to(device) for k, v in params.items()}, camera)
    ones = torch.ones(90, 1, dtype=torch.float64, requires_grad=True)
    d = {k: v.double() for k, v in params.items()}
    feats, _, _ = render_reference(d["means"], d["quats"], d["log_scales"], d["opacity_logits"], ones,
                                   s["viewmat"].double(), s["K"].double(), s["width"], s["height"])
    feats.sum().backward()
    want = ones.grad[:, 0]
    assert want.max() > 1.0 and (want < 1e-3).any(), "the scene should hold both drawn and hidden Gaussians"
    err = (got.double().cpu() - want).abs().max().item()
    assert err <= 1e-4 * want.max().item(), f"max error {err:.3e}"
    assert got.device.type == device.type and touched.dtype == torch.bool
    # each weight is at most the pixel area the Gaussian covers (weights of a pixel sum to its alpha <= 1)
    assert float(got.sum()) <= s["width"] * s["height"] + 1e-3


def test_a_gaussian_behind_an_opaque_one_is_not_drawn(device):
    K = intrinsics(40.0, 40.0, 32.0, 16.0)
    camera = Camera(torch.eye(4, device=device), K.to(device), 64, 32)
    # a wall of three opaque layers (each 0.99 at its core, ~0.95 two pixels off it), a Gaussian behind
    # it, one beside it and one behind the camera
    means = torch.tensor([[0.0, 0.0, 2.0], [0.0, 0.0, 2.05], [0.0, 0.0, 2.1], [0.0, 0.0, 3.0], [1.6, 0.0, 3.0],
                          [0.0, 0.0, -2.0]])
    log_scales = torch.log(torch.tensor([[0.3] * 3] * 3 + [[0.05] * 3] * 3))
    opacity_logits = torch.tensor([8.0, 8.0, 8.0, 2.0, 2.0, 2.0])
    w, touched = blend_weights(_params(means, log_scales, opacity_logits, device), camera)
    alone, _ = blend_weights(_params(means[3:4], log_scales[3:4], opacity_logits[3:4], device), camera)
    assert alone[0] > 1.0  # drawn by itself over a few pixels
    assert w[3] < 1e-3 * alone[0]  # hidden behind the wall
    assert w[4] > 0.9 * alone[0]  # beside it: seen past the wall's edge
    assert touched[:5].all() and not touched[5]  # behind the camera: culled
    best, any_touched = max_blend_weights(_params(means, log_scales, opacity_logits, device), [camera, camera])
    assert torch.equal(best, w) and torch.equal(any_touched, touched)


def test_only_the_seeds_of_held_keyframes_are_judged():
    best = torch.tensor([0.0, 0.0, 0.0, 5.0, 0.02, 0.0])
    frames = torch.tensor([3, 7, UNKNOWN_FRAME, 3, 3, 3], dtype=torch.int32)
    out = unseen_mask(best, frames, held_frames=[3, 4], min_weight=0.03)
    # seeded by held frame 3 and drawn by no held view -> removed; seeded by an evicted frame (7) or by
    # an unknown one -> kept; drawn (5 px) -> kept; drawn a little, under the threshold -> removed
    assert out.tolist() == [True, False, False, False, True, True]
    assert not unseen_mask(best, frames, [3, 4], min_weight=0.0).any()
    # with the fusion's support: a hidden seed whose depth a second view confirmed is spared
    support = torch.tensor([1, 1, 1, 1, 1, 2], dtype=torch.int32)
    assert unseen_mask(best, frames, [3, 4], 0.03, support).tolist() == [True, False, False, False, True, False]
    # with the fusion's variance: a hidden seed of exact depth (variance 0) is spared, an uncertain one is not
    variance = torch.tensor([0.0, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4])
    assert unseen_mask(best, frames, [3, 4], 0.03, variance=variance).tolist() == [False, False, False, False, True,
                                                                                  True]


def _wall_with_a_seed_behind(variance=None):
    """A mapper holding an opaque wall of exact seeds (frame 0) and one seed 1 m behind it, logged as frame
    0's, with depth variance ``variance`` (None: unknown, as rows added outside a frame get)."""
    config = MapperConfig(voxel_size=0.1, iterations_per_frame=0, final_iterations=0, reseed_empty=False,
                          prune=PruneConfig(min_visibility=0.03))
    mapper = Mapper(config)
    mapper.add_frame(_wall_frame(0), optimise=False)
    with torch.no_grad():  # the wall made opaque, as the optimiser makes a surface it draws
        mapper.map.opacity_logits.fill_(6.0)
        mapper.insertions.current = 0
        mapper.map.add(torch.tensor([[0.0, 0.0, 3.0]]), torch.full((1, 3), 0.4), torch.full((1, 3), -3.0),
                       torch.zeros(1, mapper.map.semantic_logits.shape[1]))
        if variance is not None:
            mapper.fusion.variance[-1] = variance
    return mapper


def _wall_frame(index: int, width: int = 24, height: int = 16) -> Frame:
    """A camera at the origin looking down +z at a wall 2 m away."""
    K = intrinsics(20.0, 20.0, width / 2, height / 2)
    return Frame(index=index, timestamp=float(index), rgb=torch.full((height, width, 3), 100, dtype=torch.uint8),
                 depth=torch.full((height, width), 2.0), K=K, c2w=torch.eye(4))


def test_finish_removes_the_seeds_no_keyframe_draws():
    mapper = _wall_with_a_seed_behind()
    wall = len(mapper.map) - 1
    assert bool((mapper.fusion.variance[:wall] == 0).all()), "the wall's seeds are of exact depth"
    mapper.finish()
    means = mapper.map.means.detach()
    assert not (means[:, 2] > 2.5).any(), "the hidden seed should be gone"
    assert len(mapper.map) == wall  # the wall is drawn and stays


def test_finish_keeps_a_hidden_seed_of_exact_depth():
    # measured exactly where it lies, so a surface point, however faint the optimiser left it; one of
    # the stereo default's variance goes
    for variance, kept in ((0.0, True), (1e-4, False)):
        mapper = _wall_with_a_seed_behind(variance)
        n = len(mapper.map)
        mapper.finish()
        assert len(mapper.map) == (n if kept else n - 1)
        assert bool((mapper.map.means.detach()[:, 2] > 2.5).any()) == kept
