"""The active region (issue 31): the spatial index of the map's rows, Adam over selected rows, and the
mapper that projects and steps only what the drawn keyframes can see."""

import dataclasses

import numpy as np
import pytest
import torch

from planar_world import ground_frame, ground_traverse
from warpsplat.mapping import mapper as mapper_module
from warpsplat.constants import ACTIVE_QUERY_BLOCK
from warpsplat.mapping.active_region import RegionIndex, cell_keys, concat_ranges, far_plane, view_wedge
from warpsplat.mapping.config import FusionConfig, MapperConfig, PruneConfig
from warpsplat.mapping.gaussian_map import PARAM_NAMES, GaussianMap, attach_optimizer
from warpsplat.mapping.mapper import Mapper
from warpsplat.mapping.masked_adam import masked_adam_step

FAST = MapperConfig(voxel_size=0.1, iterations_per_frame=3, final_iterations=4, keyframe_capacity=8,
                    keyframe_recent_window=4)


def _gaussians(gmap: GaussianMap, xy, generator) -> range:
    n = len(xy)
    means = torch.cat([torch.as_tensor(xy, dtype=torch.float32), torch.zeros(n, 1)], 1)
    return gmap.add(means, torch.rand(n, 3, generator=generator), torch.randn(n, 3, generator=generator) - 3,
                    torch.randn(n, gmap.num_classes, generator=generator))


def test_concat_ranges_is_the_loop():
    starts, ends = np.array([0, 5, 9, 9]), np.array([3, 5, 12, 10])
    want = np.concatenate([np.arange(s, e) for s, e in zip(starts, ends)])
    assert np.array_equal(concat_ranges(starts, ends), want)


def test_the_index_keeps_every_row_in_a_chunk_of_its_cell_through_adds_and_prunes():
    g = torch.Generator().manual_seed(0)
    gmap = GaussianMap()
    index = RegionIndex(gmap, cell_size=2.0, pad=0.0)
    _gaussians(gmap, torch.rand(50, 2, generator=g) * 10, g)
    _gaussians(gmap, torch.rand(30, 2, generator=g) * 10 - 20, g)
    keep = torch.rand(len(gmap), generator=g) > 0.4
    gmap.prune(keep)
    _gaussians(gmap, torch.rand(20, 2, generator=g) * 4, g)

    assert index.starts[0] == 0 and index.ends[-1] == len(gmap) and np.array_equal(index.starts[1:], index.ends[:-1])
    keys = cell_keys(gmap.means.detach()[:, :2], 2.0).numpy()
    xyz = gmap.means.detach().double().numpy()
    for s, e, lo, hi in zip(index.starts, index.ends, index.lo, index.hi):
        assert len(set(keys[s:e])) == 1  # one cell a chunk
        assert (xyz[s:e] >= lo - 1e-9).all() and (xyz[s:e] <= hi + 1e-9).all()  # its box holds its means
    # a query returns exactly the rows of the chunks whose box is within reach (x, y)
    rows = index.rows([[5.0, 5.0]], reach=3.0)
    d = np.maximum(np.maximum(index.lo[:, :2] - 5.0, 5.0 - index.hi[:, :2]), 0)
    near = (d * d).sum(1) <= 9.0
    assert 0 < near.sum() < len(index)
    assert np.array_equal(rows, concat_ranges(index.starts[near], index.ends[near]))


def _adam(params, lr=0.01):
    return torch.optim.Adam([{"params": [p], "lr": lr, "name": name} for name, p in params.items()], eps=1e-15)


def test_masked_adam_with_every_row_is_torchs_adam_bit_for_bit_and_leaves_other_rows_alone():
    """Every row selected, rows appended between steps (they take the tensor's step count, as in torch):
    the same parameters and moments as torch's Adam; then a step of some rows changes those alone."""
    g = torch.Generator().manual_seed(1)
    maps = [GaussianMap(num_classes=3) for _ in range(2)]
    opts = []
    for gmap in maps:
        opts.append(_adam(gmap.named_parameters()))
        attach_optimizer(gmap, opts[-1])
    for step in range(6):
        if step in (0, 3):  # rows appended: zero moments, and (masked) row_step = the tensor's count
            state = g.get_state()
            for gmap in maps:
                g.set_state(state)
                _gaussians(gmap, torch.rand(7, 2, generator=g), g)
        grads = {name: torch.randn(p.shape, generator=g) for name, p in maps[0].named_parameters().items()}
        for name, p in maps[0].named_parameters().items():
            p.grad = grads[name].clone()
        opts[0].step()
        masked_adam_step(opts[1], torch.arange(len(maps[1])), grads)
    for name in PARAM_NAMES:
        dense, masked = getattr(maps[0], name), getattr(maps[1], name)
        assert torch.equal(dense, masked), name
        for key in ("exp_avg", "exp_avg_sq"):
            assert torch.equal(opts[0].state[dense][key], opts[1].state[masked][key]), (name, key)
        assert torch.equal(opts[1].state[masked]["row_step"], torch.full((len(maps[1]),), 6.0))

    gmap, opt = maps[1], opts[1]
    before = {name: p.detach().clone() for name, p in gmap.named_parameters().items()}
    moments = {name: opt.state[p]["exp_avg"].clone() for name, p in gmap.named_parameters().items()}
    rows = torch.tensor([1, 4, 9])
    masked_adam_step(opt, rows, {name: torch.randn((3, *p.shape[1:]), generator=g)
                                 for name, p in gmap.named_parameters().items()})
    other = torch.ones(len(gmap), dtype=torch.bool)
    other[rows] = False
    for name, p in gmap.named_parameters().items():
        assert torch.equal(p.detach()[other], before[name][other]), name
        assert torch.equal(opt.state[p]["exp_avg"][other], moments[name][other]), name
        assert not torch.equal(p.detach()[rows], before[name][rows]), name
        assert opt.state[p]["row_step"][rows].tolist() == [7.0] * 3 and (opt.state[p]["row_step"][other] == 6).all()


def test_every_row_selected_the_mapper_is_todays_bit_for_bit(monkeypatch):
    """Active region with a reach over the whole map (and new rows left in frame order): the same
    losses and the same map as the dense mapper (fusion, masked Adam, prunes)."""
    monkeypatch.setattr(mapper_module, "cell_order", lambda points, cell: torch.arange(points.shape[0]))

    def run(**kw):
        m = Mapper(dataclasses.replace(FAST, prune=PruneConfig(every=4), **kw))
        for f in ground_traverse(3):
            m.add_frame(f)
        m.finish()
        return m

    dense, active = run(), run(active_region=True, active_range=1e3, active_frustum=False)
    assert [r["active"] for r in active.loss_log] == [r["gaussians"] for r in active.loss_log]
    assert [r["total"] for r in active.loss_log] == [r["total"] for r in dense.loss_log]
    for name in PARAM_NAMES:
        assert torch.equal(getattr(active.map, name), getattr(dense.map, name)), name


def test_a_gaussian_outside_every_drawn_keyframes_reach_is_neither_projected_nor_stepped(monkeypatch):
    # stereo noise (the frames' own depth would be exact, and an exact seed's mean does not move at all)
    m = Mapper(dataclasses.replace(FAST, active_region=True, iterations_per_frame=0, prune=PruneConfig(every=0),
                                   fusion=FusionConfig(disparity_sigma=0.5)))
    for f in ground_traverse(3):
        m.add_frame(f)
    assert bool((m.fusion.variance > 0).all())
    g = torch.Generator().manual_seed(2)
    far = _gaussians(m.map, [[m.config.reach + 50.0, 0.0]], g)[0]  # beyond reach of every keyframe (x <= 0.6)
    near = 0
    m.optimize(2)  # the far row gets its Adam state
    far_mean = m.map.means.detach()[far].clone()
    projected = []
    render = mapper_module.render

    def recording(means, *args, **kwargs):
        projected.append(means.detach().clone())
        return render(means, *args, **kwargs)

    monkeypatch.setattr(mapper_module, "render", recording)
    before = {name: p.detach().clone() for name, p in m.map.named_parameters().items()}
    m.optimize(5)
    assert len(projected) == 5
    assert all(len(p) == len(m.map) - 1 for p in projected)
    assert not any((p == far_mean).all(1).any() for p in projected)
    for name, p in m.map.named_parameters().items():
        assert torch.equal(p.detach()[far], before[name][far]), name
        assert m.optimizer.state[p]["row_step"][far] == 0
    for name in ("means", "colors", "opacity_logits"):  # a row in reach does move
        assert not torch.equal(getattr(m.map, name).detach()[near], before[name][near]), name
    assert m.optimizer.state[m.map.means]["row_step"][near] == 7


def test_a_views_wedge_is_its_frustum_on_the_ground():
    # at the origin, 1.5 m up, looking along +x at the ground 4 m ahead (pitched p down); fx = 25.6 px, and
    # the widest corner rays are the image's lower ones, 16 px aside and 12 px below the centre: their
    # ground bearing is atan(16 / (25.6 cos p - 12 sin p)), 39 degrees either side
    f = ground_frame(0, 0.0)
    wedge = view_wedge(f.c2w, f.K, f.width, f.height)
    p = np.arctan(1.5 / 4.0)
    half = np.arctan(16 / (25.6 * np.cos(p) - 12 * np.sin(p)))
    right, left = np.array([np.cos(half), -np.sin(half)]), np.array([np.cos(half), np.sin(half)])
    assert np.allclose(wedge, [[right[1], -right[0]], [-left[1], left[0]]], atol=1e-9)
    inside = lambda p: bool(((wedge @ np.asarray(p, float)) <= 0).all())  # noqa: E731
    assert inside([10.0, 0.0]) and inside([10.0, 7.5]) and not inside([10.0, 9.0]) and not inside([-1.0, 0.0])
    down = ground_frame(0, 0.0)
    down.c2w[:3, :3] = torch.tensor([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # straight down
    assert view_wedge(down.c2w, down.K, down.width, down.height) is None


def test_the_region_takes_the_cells_in_a_views_wedge():
    gmap = GaussianMap()
    g = torch.Generator().manual_seed(4)
    # one chunk a cell (4 m): ahead, behind, beside (outside the 39-degree wedge), about the camera
    _gaussians(gmap, [[10.0, 0.0], [-10.0, 0.0], [6.0, 13.0], [0.5, 0.5]], g)
    index = RegionIndex(gmap)
    f = ground_frame(0, 0.0)
    wedge = view_wedge(f.c2w, f.K, f.width, f.height)
    assert index.chunks_within([[0.0, 0.0]], 40.0).tolist() == [0, 1, 2, 3]  # the disc alone
    assert index.chunks_within([[0.0, 0.0]], 40.0, [wedge]).tolist() == [0, 3]
    assert index.chunks_within([[0.0, 0.0], [0.0, 0.0]], 40.0, [wedge, None]).tolist() == [0, 1, 2, 3]
    with pytest.raises(ValueError, match="wedges"):
        index.chunks_within([[0.0, 0.0]], 40.0, [wedge, wedge])


def test_a_query_through_the_blocks_takes_the_chunks_a_test_of_every_chunk_takes():
    """The blocks of ACTIVE_QUERY_BLOCK chunks only speed a query up: over a long strip of chunks (many
    blocks), after adds, a prune, means moved metres and a refresh, each query returns the chunks that
    testing every chunk's padded box against each view (disc, wedge, far plane: written out here) returns."""
    g = torch.Generator().manual_seed(7)
    gmap = GaussianMap()
    index = RegionIndex(gmap, cell_size=2.0, pad=0.25)
    f = ground_frame(0, 0.0)  # looking along +x
    wedge, far = view_wedge(f.c2w, f.K, f.width, f.height), far_plane(f.c2w, 20.0)

    def every_chunk(centre, reach, w, fp):
        lo, hi, c = index.lo - index.pad, index.hi + index.pad, np.asarray(centre, np.float64)
        d = np.maximum(np.maximum(lo[:, :2] - c, c - hi[:, :2]), 0.0)
        hit = (d * d).sum(1) <= reach * reach
        if w is not None:
            for n in w:
                hit &= (np.where(n < 0, hi[:, :2], lo[:, :2]) - c) @ n <= 0.0
        if fp is not None:
            origin, axis, depth = fp
            hit &= (np.where(axis < 0, hi, lo) - origin) @ axis <= depth
        return hit

    def check():
        for centre in ([0.0, 0.0], [60.0, 1.0], [130.0, -2.0], [400.0, 0.0]):
            moved = (far[0] + np.array([centre[0], centre[1], 0.0]), far[1], far[2])
            for reach, w, fp in ((12.0, None, None), (30.0, wedge, None), (30.0, wedge, moved), (8.0, None, moved)):
                want = np.flatnonzero(every_chunk(centre, reach, w, fp))
                got = index.chunks_within([centre], reach, None if w is None else [w], None if fp is None else [fp])
                assert np.array_equal(got, want), (centre, reach)
        both = index.chunks_within([[0.0, 0.0], [130.0, -2.0]], 15.0)
        assert np.array_equal(both, np.flatnonzero(every_chunk([0.0, 0.0], 15.0, None, None)
                                                   | every_chunk([130.0, -2.0], 15.0, None, None)))
        assert 0 < len(both) < len(index)

    for k in range(40):  # 40 "frames" along x, each seeding a few cells: a few hundred chunks
        _gaussians(gmap, torch.rand(40, 2, generator=g) * torch.tensor([6.0, 8.0]) + torch.tensor([5.0 * k, -4.0]), g)
    assert len(index) > 4 * ACTIVE_QUERY_BLOCK
    check()
    gmap.prune(torch.rand(len(gmap), generator=g) > 0.3)
    check()
    with torch.no_grad():  # a third of the rows move 40 m along y, then their chunks' boxes are refreshed
        gmap.means[::3, 1] += 40.0
    index.dirty[:] = True
    index.refresh()
    check()
    assert len(index.chunks_within([[100.0, 40.0]], 6.0)) > 0
    _gaussians(gmap, torch.rand(30, 2, generator=g) * 4 + 60, g)
    check()


def test_a_views_far_plane_is_at_its_z_depth_along_the_optical_axis():
    f = ground_frame(0, 0.0)  # 1.5 m up, looking along +x pitched down onto the ground 4 m ahead
    origin, axis, depth = far_plane(f.c2w, 20.0)
    p = np.arctan(1.5 / 4.0)
    assert np.allclose(origin, [0.0, 0.0, 1.5]) and np.allclose(axis, [np.cos(p), 0.0, -np.sin(p)]) and depth == 20.0
    # z-depth against the world: the ground point 21 m ahead lies at 21 cos p + 1.5 sin p = 20.2 m
    assert (np.array([21.0, 0.0, 0.0]) - origin) @ axis > 20.0 > (np.array([20.0, 0.0, 0.0]) - origin) @ axis


def test_the_region_leaves_out_the_cells_beyond_a_views_far_plane():
    gmap = GaussianMap()
    g = torch.Generator().manual_seed(5)
    # one chunk a cell, on the ground ahead: 10 m, 26 m (z-depth 24.9 m, beyond 20 m), and one 26 m ahead
    # lifted 20 m, nearer along the pitched-down axis (z-depth 26 cos p - 18.5 sin p = 17.8 m)
    _gaussians(gmap, [[10.0, 0.0], [26.0, 0.0]], g)
    lifted = _gaussians(gmap, [[26.0, 8.0]], g)[0]
    with torch.no_grad():
        gmap.means[lifted, 2] = 20.0
    index = RegionIndex(gmap, pad=0.0)
    f = ground_frame(0, 0.0)
    far = far_plane(f.c2w, 20.0)
    assert index.chunks_within([[0.0, 0.0]], 40.0).tolist() == [0, 1, 2]
    assert index.chunks_within([[0.0, 0.0]], 40.0, fars=[far]).tolist() == [0, 2]
    assert index.chunks_within([[0.0, 0.0], [20.0, 0.0]], 40.0, fars=[far, None]).tolist() == [0, 1, 2]
    with pytest.raises(ValueError, match="fars"):
        index.chunks_within([[0.0, 0.0]], 40.0, fars=[far, far])


def test_an_index_saved_with_ground_boxes_loads_with_boxes_from_the_map():
    gmap = GaussianMap()
    g = torch.Generator().manual_seed(6)
    _gaussians(gmap, [[1.0, 1.0], [9.0, 1.0], [1.0, 9.0]], g)
    index = RegionIndex(gmap)
    index.dirty[:] = [True, False, True]
    state = index.state_dict()
    state["lo"], state["hi"] = state["lo"][:, :2], state["hi"][:, :2]  # as saved before the far plane
    again = RegionIndex(gmap)
    again.load_state_dict(state)
    assert np.array_equal(again.lo, index.lo) and np.array_equal(again.hi, index.hi)
    assert again.dirty.tolist() == [True, False, True]  # what was worked on since the last prune stays marked


def test_a_gaussian_behind_every_drawn_keyframe_is_neither_projected_nor_stepped(monkeypatch):
    m = Mapper(dataclasses.replace(FAST, active_region=True, iterations_per_frame=0, prune=PruneConfig(every=0),
                                   fusion=FusionConfig(disparity_sigma=0.5)))
    for f in ground_traverse(3):
        m.add_frame(f)
    g = torch.Generator().manual_seed(3)
    behind = _gaussians(m.map, [[-10.0, 0.0]], g)[0]  # within reach (40 m), behind every camera (x 0-0.6, looking +x)
    assert -10.0 + m.config.reach > 0.6
    m.optimize(2)
    before = {name: p.detach().clone() for name, p in m.map.named_parameters().items()}
    projected = []
    render = mapper_module.render

    def recording(means, *args, **kwargs):
        projected.append(len(means))
        return render(means, *args, **kwargs)

    monkeypatch.setattr(mapper_module, "render", recording)
    m.optimize(3)
    assert projected == [len(m.map) - 1] * 3
    for name, p in m.map.named_parameters().items():
        assert torch.equal(p.detach()[behind], before[name][behind]), name
    # ahead of every camera but beyond its far plane (max_depth 20 m): not projected either
    beyond = _gaussians(m.map, [[25.0, 0.0]], g)[0]
    m.keyframes._views = [None] * len(m.keyframes._views)
    projected.clear()
    m.optimize(2)
    assert projected == [len(m.map) - 2] * 2  # z-depth from the cameras (x 0-0.6) >= 22.9 m
    assert torch.equal(m.map.means.detach()[beyond], torch.tensor([25.0, 0.0, 0.0]))
    # with the frustum test off the disc takes it
    m.config = dataclasses.replace(m.config, active_frustum=False)
    m.keyframes._views = [None] * len(m.keyframes._views)  # views made again, without wedges
    projected.clear()
    m.optimize(1)
    assert projected == [len(m.map)]


def test_a_pose_outside_the_world_is_refused_with_the_frame_named():
    m = Mapper(FAST)
    f = ground_frame(7, 0.0)
    f.c2w[0, 3] = 1e6
    with pytest.raises(ValueError, match=r"frame 7: camera at \(1e\+06, .*outside the world's bounds"):
        m.add_frame(f)
    assert len(m.map) == 0 and len(m.keyframes) == 0


def test_the_frame_log_reports_the_voxel_hash_and_says_when_it_grew():
    m = Mapper(dataclasses.replace(FAST, voxel_size=0.02, iterations_per_frame=0))
    m.voxels = type(m.voxels)(0.02, capacity=16)
    rows = [m.add_frame(f) for f in ground_traverse(2)]
    assert all(0 < r["voxel_load"] <= m.voxels.max_load_factor for r in rows)
    assert rows[-1]["voxel_slots"] == m.voxels.capacity > 16
    assert "voxel hash grew from 16 to" in rows[0]["note"] and rows[0]["note"].startswith("frame 0:")


def test_the_long_preset_is_ten_paper_traverses_at_a_cpu_camera():
    from warpsplat.sim.presets import preset, spirals_preset

    long, paper = preset("long"), preset("paper")
    assert long.traverse.length == 10 * paper.traverse.length and long.camera.width * long.camera.height <= 64 * 48
    assert long.traverse.num_frames == 601
    with pytest.raises(ValueError, match="traverse only"):
        spirals_preset("long")
