"""Multi-view depth fusion of the seeds: the stereo noise model, the depth lookup, one frame's votes
against a hand computation, and the mapper culling a seed that later frames see through while it
keeps (and sharpens) the seeds they agree with."""

import dataclasses
import math

import pytest
import torch

from warpsplat.camera import intrinsics
from warpsplat.constants import REGOLITH, ROCK, SKY, STEREO_DISPARITY_SIGMA
from warpsplat.frame import Frame
from warpsplat.mapping.config import FusionConfig, MapperConfig
from warpsplat.mapping.fusion import (depth_sigma, fuse_depth, fuse_semantics, pixel_values, sample_depth, step_gain,
                                      uniform_cell)
from warpsplat.mapping.mapper import Mapper

K = intrinsics(100.0, 100.0, 32.0, 24.0)  # 64 x 48


def test_depth_sigma_grows_as_the_square_of_depth_with_a_floor():
    z = torch.tensor([1.0, 2.0, 10.0])
    s = depth_sigma(z, 100.0, 0.3, 0.5, 0.01)
    assert torch.allclose(s, torch.tensor([max(0.01, 0.5 / 30), 0.5 * 4 / 30, 0.5 * 100 / 30]))
    assert torch.equal(depth_sigma(z, 100.0, None, 0.5, 0.02), torch.full((3,), 0.02))


def test_sample_depth_is_exact_on_a_tilted_plane_and_refuses_holes_and_edges():
    H, W = 48, 64
    v, u = torch.meshgrid(torch.arange(H) + 0.5, torch.arange(W) + 0.5, indexing="ij")
    # a plane n . X = d seen by K: its inverse z-depth is linear in the pixel coordinates
    inv = 0.2 + 0.002 * (u - 32) + 0.004 * (v - 24)
    depth = 1.0 / inv
    qu, qv = torch.tensor([10.3, 40.77, 5.5]), torch.tensor([7.9, 30.12, 20.5])
    z, ok = sample_depth(depth, qu, qv, torch.full((3,), 10.0))
    expected = 1.0 / (0.2 + 0.002 * (qu - 32) + 0.004 * (qv - 24))
    assert ok.all() and torch.allclose(z, expected, rtol=1e-5)
    holed = depth.clone()
    holed[7, 10] = 0.0  # a corner of the first query's cell
    _, ok = sample_depth(holed, qu, qv, torch.full((3,), 10.0))
    assert ok.tolist() == [False, True, True]
    _, ok = sample_depth(depth, qu, qv, torch.full((3,), 1e-4))  # any step is an edge
    assert not ok.any()
    _, ok = sample_depth(depth, torch.tensor([0.2, 63.9, -3.0]), torch.tensor([10.0, 10.0, 10.0]),
                         torch.full((3,), 10.0))
    assert not ok.any()  # outside the pixel centres' grid


def test_one_frame_votes_and_fuses_by_inverse_variance():
    depth = torch.full((48, 64), 5.0)  # a wall at z = 5 in front of the camera at the origin
    means = torch.tensor([[0.0, 0.0, 5.3],   # behind the wall within the gate: fused
                          [0.0, 0.0, 4.0],   # 1 m in front: the frame sees through it
                          [0.5, 0.0, 6.5],   # far behind: hidden, no verdict
                          [0.0, 0.0, -2.0]])  # behind the camera: not seen
    var = torch.full((4,), 0.2**2)
    b, sd, floor, gate = 0.3, 0.2, 0.01, 3.0
    votes = fuse_depth(means, var, depth, K, torch.eye(4), b, sd, floor, gate, 20.0)
    assert votes.agreed.tolist() == [True, False, False, False]
    assert votes.violated.tolist() == [False, True, False, False]
    s2 = (sd * 25 / (100 * b)) ** 2  # the measurement's variance at 5 m
    z = (5.3 / 0.04 + 5.0 / s2) / (1 / 0.04 + 1 / s2)
    assert torch.allclose(votes.means[0], torch.tensor([0.0, 0.0, z]), atol=1e-5)
    assert math.isclose(float(votes.variance[0]), 1 / (1 / 0.04 + 1 / s2), rel_tol=1e-5)
    assert torch.equal(votes.means[1:], means[1:]) and torch.equal(votes.variance[1:], var[1:])


def test_fused_means_move_along_the_new_cameras_ray():
    depth = torch.full((48, 64), 5.0)
    c2w = torch.eye(4)
    c2w[:3, 3] = torch.tensor([0.3, -0.2, 0.0])  # the camera moved sideways
    viewmat = torch.linalg.inv(c2w)
    mean = torch.tensor([[1.0, 0.5, 5.2]])
    votes = fuse_depth(mean, torch.tensor([0.3**2]), depth, K, viewmat, 0.3, 0.2, 0.01, 3.0, 20.0)
    assert votes.agreed.item()
    ray_old = mean[0] - c2w[:3, 3]
    ray_new = votes.means[0] - c2w[:3, 3]
    assert torch.allclose(torch.linalg.cross(ray_old, ray_new), torch.zeros(3), atol=1e-5)
    assert 5.0 < float(votes.means[0, 2]) < 5.2


def _wall_frame(index: int, cam_z: float, depth: torch.Tensor) -> Frame:
    """A camera at (0, 0, cam_z) looking along +z (OpenCV axes) at a given depth map."""
    c2w = torch.eye(4)
    c2w[2, 3] = cam_z
    H, W = depth.shape
    rgb = torch.full((H, W, 3), 128, dtype=torch.uint8)
    return Frame(index=index, rgb=rgb, c2w=c2w, K=K, depth=depth, baseline=0.3,
                 labels=torch.full((H, W), REGOLITH, dtype=torch.uint8))


def _mapper(enabled: bool) -> Mapper:
    cfg = MapperConfig(voxel_size=0.1, iterations_per_frame=0, final_iterations=0, normal_offset=0,
                       fusion=FusionConfig(enabled=enabled, disparity_sigma=0.1, min_sigma=0.01))
    return Mapper(cfg)


def test_the_mapper_culls_a_seed_later_frames_see_through_and_keeps_the_wall():
    wall = torch.full((48, 64), 5.0)
    first = wall.clone()
    first[20:28, 28:36] = 3.0  # a wrong patch 2 m in front of the wall, seen from the first frame only
    later = [_wall_frame(i, 1.0, wall - 1.0) for i in (1, 2)]  # nearer, the wall at 4 m
    kept = {}
    for enabled in (False, True):
        m = _mapper(enabled)
        m.add_frame(_wall_frame(0, 0.0, first))
        for f in later:
            m.add_frame(f)
        z = m.map.means.detach()[:, 2]
        kept[enabled] = ((z - 5.0).abs() < 0.05).sum().item(), ((z - 3.0).abs() < 0.05).sum().item()
        if enabled:
            assert m.frame_log[-1]["culled"] > 0 and sum(r.get("culled", 0) for r in m.frame_log) == kept[False][1]
    assert kept[False][1] > 0  # without fusion the floater stays
    assert kept[True] == (kept[False][0], 0)  # with it: gone, and the wall keeps every Gaussian


def test_fusion_pulls_noisy_seeds_toward_the_nearer_views_depth():
    gen = torch.Generator().manual_seed(0)
    noisy = 5.0 + 0.15 * torch.randn(48, 64, generator=gen)  # the first, far view: noisy depth
    m = _mapper(True)
    m.add_frame(_wall_frame(0, 0.0, noisy))
    seeds = m.map.means.detach().clone()
    seen = (seeds[:, 0].abs() < 0.5) & (seeds[:, 1].abs() < 0.4)  # inside the nearer view (+-0.64 x 0.48 m)
    before = (seeds[seen, 2] - 5.0).abs().mean()
    m.add_frame(_wall_frame(1, 3.0, torch.full((48, 64), 2.0)))  # 2 m from the wall: sigma 1.3 cm, not 8 cm
    after = (m.map.means.detach()[:len(seeds)][seen, 2] - 5.0).abs().mean()
    assert after < 0.3 * before, (before, after)


def test_the_fusion_state_survives_a_checkpoint_round_trip():
    m = _mapper(True)
    m.add_frame(_wall_frame(0, 0.0, torch.full((48, 64), 5.0)))
    m.add_frame(_wall_frame(1, 1.0, torch.full((48, 64), 4.0)))
    again = Mapper.from_state_dict(m.state_dict())
    for name in ("variance", "support", "violations", "label_views"):
        assert torch.equal(getattr(again.fusion, name), getattr(m.fusion, name))
    assert int(m.fusion.support.max()) == 2 and int(m.fusion.label_views.max()) == 2
    older = m.state_dict()  # saved before the label views were counted: the depth agreements stand in
    del older["fusion"]["label_views"]
    assert torch.equal(Mapper.from_state_dict(older).fusion.label_views, m.fusion.support)


def test_bad_fusion_settings_name_the_field():
    with pytest.raises(ValueError, match="fusion.gate"):
        MapperConfig(fusion=FusionConfig(gate=0.0))
    with pytest.raises(ValueError, match="fusion.cull_violations"):
        MapperConfig(fusion=FusionConfig(cull_violations=0))
    assert dataclasses.replace(MapperConfig(), fusion=FusionConfig(enabled=False)).fusion.enabled is False


def test_ground_truth_depth_is_fused_as_exact_and_stereo_keeps_its_noise():
    from warpsplat.mapping.config import for_depth_source

    base = MapperConfig()
    assert base.fusion.disparity_sigma is None  # the depth source's own noise model
    assert for_depth_source(base, "gt").fusion.disparity_sigma == 0.0
    assert for_depth_source(base, "sgbm").fusion.disparity_sigma == STEREO_DISPARITY_SIGMA
    assert for_depth_source(base, "raft:some/model").fusion.disparity_sigma == STEREO_DISPARITY_SIGMA
    chosen = dataclasses.replace(base, fusion=FusionConfig(disparity_sigma=0.3))
    assert for_depth_source(chosen, "gt") is chosen  # a noise set by the caller is kept
    z = torch.tensor([2.0, 10.0])
    assert torch.equal(depth_sigma(z, 100.0, 0.3, 0.0, 0.01), torch.full((2,), 0.01))  # only the floor


def test_with_exact_depth_a_gaussian_at_a_depth_edge_is_not_pulled_onto_the_surface_behind():
    depth = torch.full((48, 64), 5.0)
    depth[:, 32:] = 5.3  # a 30 cm step: a rock edge in front of the ground
    mean = torch.tensor([[0.0, 0.0, 5.0]])  # on the near side, projecting onto the edge
    # each seeded with its own model's variance at 5 m: stereo 0.5 px (42 cm), exact (the 1 cm floor)
    noisy = fuse_depth(mean, torch.tensor([(0.5 * 25 / 30) ** 2]), depth, K, torch.eye(4), 0.3, 0.5, 0.01, 3.0, 20.0)
    exact = fuse_depth(mean, torch.tensor([0.01**2]), depth, K, torch.eye(4), 0.3, 0.0, 0.01, 3.0, 20.0)
    assert noisy.agreed.item() and float(noisy.means[0, 2]) > 5.05  # the stereo model's gate mixes the two
    assert not exact.agreed.item() and torch.equal(exact.means, mean)  # exact depth: an edge, no verdict


def test_an_exact_seed_does_not_move_under_the_optimiser_and_an_unknown_one_does():
    from warpsplat.constants import UNKNOWN_DEPTH_VARIANCE

    cfg = MapperConfig(voxel_size=0.1, iterations_per_frame=0, final_iterations=0, normal_offset=0,
                       fusion=FusionConfig(disparity_sigma=0.0))  # exact depth: seeds of variance 0
    m = Mapper(cfg)
    m.add_frame(_wall_frame(0, 0.0, torch.full((48, 64), 5.0)))
    assert torch.count_nonzero(m.fusion.variance) == 0
    seeds = m.map.means.detach().clone()
    with torch.no_grad():  # a wrong colour and opacity: the photometric and depth terms pull at the means
        m.map.colors.add_(0.3)
    m.optimize(5)
    assert torch.equal(m.map.means.detach(), seeds)
    assert not torch.equal(m.map.colors.detach(), torch.full_like(m.map.colors, 0.3))  # the rest did learn
    m.fusion.variance.fill_(UNKNOWN_DEPTH_VARIANCE)  # unknown depth: the whole step
    m.optimize(3)
    assert (m.map.means.detach() - seeds).abs().max() > 1e-4


def test_the_variance_scaled_step_by_hand(monkeypatch):
    cfg = MapperConfig(voxel_size=0.2, iterations_per_frame=0, final_iterations=0, normal_offset=0,
                       fusion=FusionConfig(disparity_sigma=0.1, anchor_sigma=0.02))
    m = Mapper(cfg)
    m.add_frame(_wall_frame(0, 0.0, torch.full((16, 16), 5.0)))
    n = len(m.map)
    variance = torch.linspace(0.0, 4e-4, n)  # 0 .. (2 cm)^2
    m.fusion.variance = variance.clone()
    before = m.map.means.detach().clone()
    # the plain Adam step of the same state, taken on a copy of the optimiser
    free = Mapper.from_state_dict(m.state_dict())
    free.fusion = None
    free.optimize(1)
    m.optimize(1)
    full = free.map.means.detach() - before
    gain = variance / (variance + 0.02 ** 2)  # 0 .. 0.5
    assert full.abs().max() > 0
    # float32 means near 5 m: a few ulps (4.8e-7 each) of error, against steps of 3e-4 m
    assert torch.allclose(m.map.means.detach() - before, gain[:, None] * full, atol=2e-6, rtol=0)
    assert float(step_gain(torch.tensor([0.0, 4e-4]), 0.02)[1]) == pytest.approx(0.5)


def test_an_exact_seed_is_not_moved_by_fusion_and_an_unknown_one_takes_the_measurement():
    depth = torch.full((48, 64), 4.0)
    K3 = K.clone()
    viewmat = torch.eye(4)
    means = torch.tensor([[0.0, 0.0, 4.02], [0.0, 0.0, 3.5]])
    votes = fuse_depth(means, torch.tensor([0.0, 1e4]), depth, K3, viewmat, 0.3, 0.5, 0.01, 3.0, 20.0)
    assert votes.agreed.tolist() == [True, True]
    assert torch.equal(votes.means[0], means[0]) and float(votes.variance[0]) == 0.0  # exact: stays
    assert float(votes.means[1, 2]) == pytest.approx(4.0, abs=1e-4)  # unknown: takes the measured depth


@pytest.mark.parametrize("reseed", [False, True])
def test_a_voxel_emptied_after_seeding_is_seeded_again_only_with_reseed_empty(reseed):
    cfg = MapperConfig(voxel_size=0.1, iterations_per_frame=0, final_iterations=0, normal_offset=0,
                       reseed_empty=reseed, fusion=FusionConfig(disparity_sigma=0.0))
    m = Mapper(cfg)
    frame = _wall_frame(0, 0.0, torch.full((48, 64), 5.0))
    m.add_frame(frame)
    n = len(m.map)
    keep = torch.ones(n, dtype=torch.bool)
    keep[:3] = False  # three Gaussians gone (a prune, or fusion moved them into a neighbour voxel)
    gone = m.map.means.detach()[:3].clone()
    m.map.prune(keep)
    m.add_frame(_wall_frame(1, 0.0, torch.full((48, 64), 5.0)))  # the same wall again
    assert m.frame_log[-1]["added"] == (3 if reseed else 0)
    if reseed:  # the new seeds lie in the emptied voxels
        voxel = lambda p: torch.floor(p / 0.1).long()  # noqa: E731
        assert {tuple(v) for v in voxel(m.map.means.detach()[-3:]).tolist()} == {tuple(v) for v in voxel(gone).tolist()}


def test_a_checkpoint_saved_before_fusion_resumes_with_unknown_variances_not_the_floor():
    from warpsplat.constants import UNKNOWN_DEPTH_VARIANCE

    m = _mapper(True)
    m.add_frame(_wall_frame(0, 0.0, torch.full((48, 64), 5.0)))
    state = m.state_dict()
    del state["fusion"]  # as checkpoints before seed fusion were written
    again = Mapper.from_state_dict(state)
    assert torch.equal(again.fusion.variance, torch.full((len(m.map),), UNKNOWN_DEPTH_VARIANCE))
    assert float(step_gain(again.fusion.variance, again.config.fusion.anchor_sigma).min()) > 0.999  # moves freely


def test_the_frames_own_depth_is_exact_and_a_given_depth_has_the_stereo_noise_unless_told():
    cfg = MapperConfig(voxel_size=0.1, iterations_per_frame=0, final_iterations=0, normal_offset=0)
    assert cfg.fusion.disparity_sigma is None
    wall = torch.full((48, 64), 5.0)
    own, given, told = Mapper(cfg), Mapper(cfg), Mapper(cfg)
    own.add_frame(_wall_frame(0, 0.0, wall))  # its own depth: ground truth, exact
    given.add_frame(_wall_frame(0, 0.0, wall), depth=wall)  # an estimate: stereo's noise model
    told.add_frame(_wall_frame(0, 0.0, wall), depth=wall, disparity_sigma=0.0)
    assert torch.count_nonzero(own.fusion.variance) == 0 and torch.count_nonzero(told.fusion.variance) == 0
    want = (STEREO_DISPARITY_SIGMA * 25.0 / (100.0 * 0.3)) ** 2  # sigma_d z^2 / (f b) at 5 m
    assert torch.allclose(given.fusion.variance, torch.full_like(given.fusion.variance, want), rtol=1e-3)
    with pytest.raises(ValueError, match="disparity_sigma"):
        told.add_frame(_wall_frame(1, 0.0, wall), disparity_sigma=-1.0)
    assert told.frames_added == 1  # nothing changed


def test_an_unknown_variance_fused_with_an_exact_measurement_keeps_the_measurements_variance():
    # float32: gain = 1e4 / (1e4 + 1e-4) rounds to 1, and (1 - gain) var to 0: the Gaussian would become exact
    from warpsplat.constants import UNKNOWN_DEPTH_VARIANCE

    depth = torch.full((48, 64), 4.0)
    means = torch.tensor([[0.0, 0.0, 3.5]])
    votes = fuse_depth(means, torch.tensor([UNKNOWN_DEPTH_VARIANCE]), depth, K.clone(), torch.eye(4), 0.3, 0.0,
                       0.01, 3.0, 20.0)
    assert bool(votes.agreed[0])
    assert float(votes.variance[0]) == pytest.approx(1e-4, rel=1e-4)  # the measurement's (1 cm)^2, not 0


def test_reseeding_claims_one_sample_per_new_voxel_and_one_per_emptied_voxel():
    from warpsplat.mapping.frontend import PointSamples, new_voxel_points
    from warpsplat.mapping.voxel_hash import VoxelHashSet

    def samples(points):
        n = len(points)
        return PointSamples(torch.tensor(points), torch.zeros(n, 3), torch.zeros(n, 6), n, None)

    voxels, occupied = VoxelHashSet(1.0), VoxelHashSet(1.0)
    # four samples in two voxels never seen: one seed each, with or without an occupancy
    first = new_voxel_points(samples([[0.1, 0.1, 0.1], [0.2, 0.2, 0.2], [1.1, 0.1, 0.1], [1.2, 0.3, 0.1]]), voxels,
                             occupied)
    assert len(first.points) == 2
    occupied.insert(first.points[:1])  # the voxel at x 1 lost its Gaussian
    again = new_voxel_points(samples([[0.3, 0.3, 0.3], [1.4, 0.4, 0.4], [1.5, 0.5, 0.5], [2.5, 0.5, 0.5],
                                      [2.6, 0.6, 0.6]]), voxels, occupied)
    # the occupied voxel: none; the emptied one: one; the new one at x 2: one
    assert sorted(p[0] // 1 for p in again.points.tolist()) == [1.0, 2.0]


def test_fuse_semantics_is_the_running_mean_over_the_views_by_hand():
    logits = torch.tensor([[3.0, 0.0, 0.0], [1.5, 1.5, 0.0]])
    support = torch.tensor([1, 2], dtype=torch.int32)  # the seed alone; the seed and one more view
    observed = torch.tensor([[0.0, 3.0, 0.0], [0.0, 3.0, 0.0]])
    fused = fuse_semantics(logits, support, observed)
    assert torch.allclose(fused, torch.tensor([[1.5, 1.5, 0.0], [1.0, 2.0, 0.0]]))


def test_pixel_values_take_the_pixel_holding_the_coordinates_clamped():
    image = torch.arange(12).reshape(3, 4)
    u, v = torch.tensor([0.0, 0.99, 3.5, 9.0, -1.0]), torch.tensor([0.0, 1.2, 2.99, 0.5, 1.0])
    assert pixel_values(image, u, v).tolist() == [0, 4, 11, 3, 4]


def test_uniform_cell_refuses_class_edges_and_the_image_border():
    image = torch.zeros(6, 8, dtype=torch.long)
    image[:, 4:] = 1  # a class edge between columns 3 and 4
    u = torch.tensor([2.0, 4.2, 3.9, 6.0, 0.3, 7.8])
    v = torch.tensor([3.0, 3.0, 3.0, 2.0, 3.0, 3.0])
    # cells: columns 1-2 (one class); 3-4 and 3-4 (the edge); 5-6; beyond the first / last pixel centre
    assert uniform_cell(image, u, v).tolist() == [True, False, False, True, False, False]


def _labelled(frame: Frame, label: int, sky_rows: slice = slice(0, 0)) -> Frame:
    labels = torch.full((frame.height, frame.width), label, dtype=torch.uint8)
    labels[sky_rows] = SKY
    return dataclasses.replace(frame, labels=labels)


@pytest.mark.parametrize("semantics", [True, False])
def test_agreeing_views_outvote_the_seed_frames_label_only_with_semantic_fusion(semantics):
    cfg = MapperConfig(voxel_size=0.1, iterations_per_frame=0, final_iterations=0, normal_offset=0,
                       fusion=FusionConfig(disparity_sigma=0.1, semantics=semantics))
    m = Mapper(cfg)
    wall = torch.full((48, 64), 5.0)
    m.add_frame(_labelled(_wall_frame(0, 0.0, wall), ROCK))  # the seed frame mislabels the wall
    seeds = len(m.map)
    for i in (1, 2):  # two nearer views agree on its depth and call it regolith
        m.add_frame(_labelled(_wall_frame(i, 0.5 * i, wall - 0.5 * i), REGOLITH))
    labels = m.map.semantic_logits.detach()[:seeds].argmax(1)
    seen = m.fusion.support[:seeds] == 3  # both later views agree on its depth
    if semantics:  # and give it their label (away from the image's border)
        seen &= m.fusion.label_views[:seeds] == 3
    else:
        assert bool((m.fusion.label_views == 1).all())
    assert int(seen.sum()) > 0.3 * seeds
    expected = REGOLITH if semantics else ROCK
    assert bool((labels[seen] == expected).all())
    if semantics:  # seed 3 at rock, then two views: the mean of three one-hot views
        fused = m.map.semantic_logits.detach()[:seeds][seen]
        assert torch.allclose(fused[:, ROCK], torch.full_like(fused[:, ROCK], 1.0))
        assert torch.allclose(fused[:, REGOLITH], torch.full_like(fused[:, REGOLITH], 2.0))


def test_a_pixel_labelled_sky_gives_no_semantic_vote():
    cfg = MapperConfig(voxel_size=0.1, iterations_per_frame=0, final_iterations=0, normal_offset=0,
                       fusion=FusionConfig(disparity_sigma=0.1))
    m = Mapper(cfg)
    wall = torch.full((48, 64), 5.0)
    m.add_frame(_labelled(_wall_frame(0, 0.0, wall), ROCK))
    before = m.map.semantic_logits.detach().clone()
    m.add_frame(_labelled(_wall_frame(1, 1.0, wall - 1.0), REGOLITH, sky_rows=slice(0, 48)))  # all sky
    assert int(m.frame_log[-1]["fused"]) > 0  # the depth still fuses
    assert torch.equal(m.map.semantic_logits.detach()[:len(before)], before)


def test_with_the_active_region_the_occupied_voxels_are_the_frames_regions_and_reseed_the_same():
    added, hashed = {}, {}
    for active in (False, True):
        cfg = MapperConfig(voxel_size=0.1, iterations_per_frame=0, final_iterations=0, normal_offset=0,
                           active_region=active, fusion=FusionConfig(disparity_sigma=0.0))
        m = Mapper(cfg)
        m.add_frame(_wall_frame(0, 0.0, torch.full((48, 64), 5.0)))
        n = len(m.map)
        g = torch.Generator().manual_seed(0)
        far = torch.rand(500, 3, generator=g) + torch.tensor([300.0, 0.0, 5.0])  # a far part of the map
        m.map.add(far, torch.rand(500, 3, generator=g), torch.full((500, 3), -3.0), torch.zeros(500, m.num_classes))
        keep = torch.ones(len(m.map), dtype=torch.bool)
        keep[:3] = False  # three of the wall's Gaussians gone
        m.map.prune(keep)
        occupied = m._occupied_voxels(_wall_frame(1, 0.0, torch.full((48, 64), 5.0)))
        hashed[active] = len(occupied)
        m.add_frame(_wall_frame(1, 0.0, torch.full((48, 64), 5.0)))
        added[active] = m.frame_log[-1]["added"]
    assert added == {False: 3, True: 3}  # the emptied voxels are seeded again either way
    far_voxels = len({tuple(v) for v in torch.floor(far / 0.1).long().tolist()})
    assert hashed == {False: n - 3 + far_voxels, True: n - 3}  # the far map is not hashed with the region
