"""The incremental mapper on an analytic ground-plane world: insertion, optimisation, pruning,
background worker, checkpoints and bad input."""

import dataclasses
import math
import time

import numpy as np
import pytest
import torch

from planar_world import ground_frame, ground_traverse
from warpsplat.benchmarking import counting_cuda_syncs, counting_host_reads
from warpsplat.constants import CPU_TILE_SIZE, SKY, TILE_SIZE
from warpsplat.mapping.background import BackgroundOptimizer
from warpsplat.mapping.baseline import PointCloudMapper
from warpsplat.mapping.config import MapperConfig, PruneConfig
from warpsplat.mapping.gaussian_map import PARAM_NAMES
from warpsplat.mapping.mapper import Mapper

FAST = MapperConfig(voxel_size=0.1, iterations_per_frame=3, final_iterations=5, keyframe_capacity=8,
                    keyframe_recent_window=4)


def _mapper(device, **kw):
    return Mapper(dataclasses.replace(FAST, **kw), device=device)


def test_on_the_cpu_the_mapper_bins_on_small_tiles_and_walks_far_shorter_lists(monkeypatch):
    """The CPU's speed of an optimiser iteration is the pixels' walk through their tiles' lists (Warp
    runs one pixel after another): every render of the mapper on the CPU bins on CPU_TILE_SIZE tiles,
    and on a map of many small Gaussians that walk is well under half of what 16 px tiles list."""
    import sys

    render_module = sys.modules["warpsplat.render"]
    binned = []
    bin_gaussians = render_module.bin_gaussians

    def recording(tile_min, tile_max, depths, tiles_touched, width, height, tile_size):
        ranges, ids = bin_gaussians(tile_min, tile_max, depths, tiles_touched, width, height, tile_size)
        tiles_x = (width + tile_size - 1) // tile_size
        tile_of = (torch.arange(height)[:, None] // tile_size) * tiles_x + torch.arange(width)[None] // tile_size
        binned.append((tile_size, int((ranges[:, 1] - ranges[:, 0])[tile_of].sum())))  # entries walked, all pixels
        return ranges, ids

    monkeypatch.setattr(render_module, "bin_gaussians", recording)
    m = _mapper("cpu", voxel_size=0.05, iterations_per_frame=2)
    f = ground_frame(0, 0.0)
    m.add_frame(f)
    cam = m.camera_for(f.c2w, f.K, f.width, f.height)
    m.render(cam)
    assert len(binned) == 3 and {t for t, _ in binned} == {CPU_TILE_SIZE}
    m.tile_size = TILE_SIZE
    m.render(cam)
    assert binned[-1][0] == TILE_SIZE
    assert binned[-2][1] < 0.5 * binned[-1][1], binned


def test_same_frame_twice_adds_nothing_the_second_time(device):
    m = _mapper(device, iterations_per_frame=0)
    f = ground_frame(0, 0.0)
    first = m.add_frame(f)["added"]
    assert first > 100 and len(m.map) == first
    assert m.add_frame(f)["added"] == 0 and len(m.map) == first
    # one Gaussian per voxel: no two means share a voxel
    v = torch.floor(m.map.means.detach() / m.config.voxel_size).long()
    assert torch.unique(v, dim=0).shape[0] == first


def test_new_gaussians_take_colour_and_label_from_the_frame(device):
    m = _mapper(device, iterations_per_frame=0)
    f = ground_frame(0, 0.0)
    m.add_frame(f)
    uv, _ = __import__("warpsplat").camera.project(m.map.means.detach().cpu(), torch.linalg.inv(f.c2w), f.K)
    px = uv.floor().long()
    colour = f.rgb[px[:, 1], px[:, 0]].float() / 255
    assert torch.allclose(m.map.colors.detach().cpu(), colour, atol=1 / 255 + 1e-6)
    assert torch.equal(m.map.labels().cpu(), f.labels[px[:, 1], px[:, 0]].long())
    # sized by the neighbours: in-plane sigma close to the spacing of the voxel-filtered points, the
    # thin axis (along the depth normal, tests/test_normals.py) flat_ratio of it
    sigma = m.map.log_scales.detach().exp()
    assert torch.allclose(sigma[:, 0], sigma[:, 1]) and 0.02 < sigma[:, 0].median() < 0.5
    assert torch.allclose(sigma[:, 2], (sigma[:, 0] * m.config.flat_ratio).clamp_min(m.config.min_initial_scale))


def test_sky_only_frame_and_non_finite_depth(device):
    m = _mapper(device, iterations_per_frame=0)
    f = ground_frame(0, 0.0)
    sky = dataclasses.replace(f, labels=torch.full_like(f.labels, SKY))
    assert m.add_frame(sky)["added"] == 0 and len(m.map) == 0
    holes = f.depth.clone()
    holes[::2] = float("nan")
    holes[1::4] = float("inf")
    row = m.add_frame(dataclasses.replace(f, depth=holes))
    assert row["added"] > 0 and torch.isfinite(m.map.means).all()
    assert row["dense_pixels"] < int(torch.isfinite(f.depth).sum())


def test_bad_input_names_the_field(device):
    m = _mapper(device)
    f = ground_frame(0, 0.0)
    skew = f.c2w.clone()
    skew[0, 1] += 0.2
    with pytest.raises(ValueError, match="c2w"):
        m.add_frame(dataclasses.replace(f, c2w=skew))
    with pytest.raises(ValueError, match="depth"):
        m.add_frame(f, depth=torch.ones(5, 5))
    with pytest.raises(ValueError, match="labels"):
        m.add_frame(f, labels=torch.zeros(5, 5, dtype=torch.uint8))
    with pytest.raises(ValueError, match="depth"):
        m.add_frame(dataclasses.replace(f, depth=None))
    with pytest.raises(TypeError, match="frame"):
        m.add_frame("frame.png")
    assert len(m.map) == 0


def test_a_rejected_frame_changes_nothing(device):
    m = _mapper(device, iterations_per_frame=0)
    f = ground_frame(0, 0.0)
    bad = f.labels.long()
    bad[0, 0] = 17  # not a class
    with pytest.raises(ValueError, match="labels"):
        m.add_frame(f, labels=bad)
    assert len(m.map) == 0 and len(m.voxels) == 0 and len(m.keyframes) == 0 and m.frames_added == 0
    # integer class ids of another dtype are accepted as they are
    assert m.add_frame(f, labels=f.labels.long())["added"] > 0 and len(m.keyframes) == 1


def test_finish_runs_once_even_after_a_checkpoint_round_trip(device):
    m = _mapper(device, iterations_per_frame=1, final_iterations=4)
    m.add_frame(ground_frame(0, 0.0))
    m.finish()
    done = m.iteration
    again = Mapper.from_state_dict(m.state_dict(), device=device)
    again.finish()
    assert again.iteration == done and again.finished


def test_optimisation_lowers_the_loss_on_the_keyframes(device):
    m = _mapper(device, iterations_per_frame=0)
    for f in ground_traverse(3):
        m.add_frame(f)
    before = m.optimize(1)[0]["total"]
    m.optimize(40)
    after = sum(r["total"] for r in m.optimize(5)) / 5
    assert after < 0.8 * before, (before, after)
    assert {"rgb", "depth", "empty", "dense", "semantic", "scale_ratio", "total"} <= set(m.loss_log[-1])


def test_prune_against_the_prior_elevation_model(device):
    m = _mapper(device, iterations_per_frame=0, prune=PruneConfig(dem_below_margin=0.2, dem_above_margin=1.0, max_scale=100.0))
    m.add_frame(ground_frame(0, 0.0))
    n = len(m.map)
    with torch.no_grad():
        m.map.means[:10, 2] -= 0.5  # under the ground
        m.map.means[10:15, 2] += 2.0  # floating high above it
        m.map.opacity_logits[15:20] = -10.0  # faint
    m.prior_height = lambda xy: torch.where(xy[:, 0] < 100, torch.zeros_like(xy[:, 0]), math.nan)
    assert m.prune() == 20 and len(m.map) == n - 20


def test_keyframes_logging_different_terms_share_the_loss_log(device):
    """A keyframe without labels logs no semantic term: steps on it and on labelled ones (alone and
    together in one step) all reach the log, each with its own terms."""
    frames = ground_traverse(3)
    frames[1] = dataclasses.replace(frames[1], labels=None)
    for views in (1, 2):
        m = _mapper(device, iterations_per_frame=0, views_per_iteration=views)
        for f in frames:
            m.add_frame(f)
        rows = m.optimize(30)
        assert len(m.loss_log) == 30 and all(isinstance(r["total"], float) for r in rows)
        if views == 1:
            logged = [("semantic" in r, r["views"] == [1]) for r in m.loss_log]
            assert (False, True) in logged and (True, False) in logged
            assert all(has != unlabelled for has, unlabelled in logged)


def _run(device, frames, stop_at=None, resume_from=None, **kw):
    m = Mapper.from_state_dict(resume_from, device=device) if resume_from else _mapper(device, **kw)
    for f in frames:
        if f.index <= m.last_frame_index:
            continue
        m.add_frame(f)
        if stop_at is not None and f.index == stop_at:
            return m.state_dict()
    m.finish()
    return m


@pytest.mark.parametrize("active_region", [False, True])
def test_resume_from_a_checkpoint_equals_the_uninterrupted_run(tmp_path, active_region):
    """Also with the active region (issue 31): its index and the per-row Adam step counts come back."""
    frames = ground_traverse(5)
    full = _run("cpu", frames, active_region=active_region, active_cell_size=0.5,
                 active_range=1.0 if active_region else None)
    state = _run("cpu", frames, stop_at=2, active_region=active_region, active_cell_size=0.5,
                 active_range=1.0 if active_region else None)
    path = tmp_path / "ckpt.pt"
    from warpsplat.checkpoint import load, save_atomic

    save_atomic(state, path)
    resumed = _run("cpu", frames, resume_from=load(path))
    assert len(resumed.map) == len(full.map) and resumed.iteration == full.iteration
    for name in PARAM_NAMES:
        assert torch.equal(getattr(resumed.map, name), getattr(full.map, name)), name
    assert [r["total"] for r in resumed.loss_log] == [r["total"] for r in full.loss_log]
    if active_region:
        assert len(resumed.region) == len(full.region) > 1
        assert np.array_equal(resumed.region.starts, full.region.starts)
        steps = [m.optimizer.state[m.map.means]["row_step"] for m in (resumed, full)]
        assert torch.equal(*steps) and len(set(steps[0].tolist())) > 1  # rows took different numbers of steps


def test_background_worker_runs_while_frames_arrive(device):
    m = _mapper(device, mode="background", background_interval=0.001, prune=PruneConfig(every=0))
    added = 0
    with BackgroundOptimizer(m) as worker:
        for f in ground_traverse(4):
            added += m.add_frame(f)["added"]
            time.sleep(0.05)
        deadline = time.time() + 30
        while m.iteration < 10 and time.time() < deadline:
            time.sleep(0.01)
    assert not worker.running and m.iteration >= 10
    # nothing lost: every inserted Gaussian is there, and Adam's moments line up with the rows
    assert len(m.map) == added
    for group in m.optimizer.param_groups:
        p = group["params"][0]
        assert p is getattr(m.map, group["name"]), group["name"]  # the optimiser follows the grown map
        assert m.optimizer.state[p]["exp_avg"].shape == p.shape, group["name"]
    frames_at_iteration = [r["frames_added"] for r in m.loss_log]
    assert frames_at_iteration == sorted(frames_at_iteration) and len(set(frames_at_iteration)) > 1


def test_background_worker_surfaces_errors():
    m = _mapper("cpu", mode="background", background_interval=0.001)
    m.add_frame(ground_frame(0, 0.0))

    def broken(iterations):
        raise RuntimeError("boom")

    m.optimize = broken
    w = BackgroundOptimizer(m).start()
    time.sleep(0.05)
    with pytest.raises(RuntimeError, match="background optimiser failed"):
        w.stop()


def test_point_cloud_baseline_uses_the_same_voxel_filter(device):
    # exact depth (the frames' own) and no optimiser step: nothing is moved or pruned, so re-seeding
    # (on) refills nothing and the 3DGS seeds are the point cloud's points
    cfg = dataclasses.replace(FAST, iterations_per_frame=0)
    assert cfg.reseed_empty
    m, b = Mapper(cfg, device=device), PointCloudMapper(cfg, device=device)
    for f in ground_traverse(3):
        m.add_frame(f)
        b.add_frame(f)
    assert len(b.cloud) == len(m.map)
    assert torch.allclose(b.cloud.points, m.map.means.detach())
    state = b.state_dict()
    b2 = PointCloudMapper(cfg, device=device)
    b2.load_state_dict(state)
    assert b2.add_frame(ground_frame(2, 0.6)) == 0  # its voxel set came back too


def test_the_optimiser_loop_reads_the_device_once_per_iteration(device):
    """Issue 13: per iteration only the intersection count (bin_gaussians) is read back, plus the
    keyframe draw's CPU random numbers; the loss terms of a whole optimize call come back at once."""
    m = _mapper(device, iterations_per_frame=0, prune=PruneConfig(every=0))
    for f in ground_traverse(3):
        m.add_frame(f)
    m.optimize(1)  # first launches (Warp compiles) outside the count
    assert m.keyframes.num_views == len(m.keyframes)  # every keyframe's view is kept on the device
    iterations = 6
    with counting_host_reads() as calls:
        with counting_cuda_syncs(device) as syncs:
            rows = m.optimize(iterations)
        if device.type == "cuda":
            assert len(syncs) == iterations + 1, syncs
    assert len(rows) == iterations and all(isinstance(r["total"], float) for r in rows)
    assert calls.pop("bin_gaussians") == iterations and calls.pop("_flush_log") == 1
    assert calls.pop("sample_prepared") == iterations  # tolist of the CPU draw
    if device.type == "cpu":  # torch's CPU Adam reads its step counter (a CPU tensor) once per attribute
        assert calls.pop("_get_value") == iterations * len(PARAM_NAMES)
    assert not calls, calls


def _reference_totals(m: Mapper, iterations: int) -> list[float]:
    """The loop as it was before issue 13, on a copy of ``m``'s map: upload a sampled keyframe, masks,
    label checks and float logs every iteration, torch's default Adam (each mean's step scaled by its
    depth variance, issue 29)."""
    from warpsplat.camera import Camera, viewmat_from_c2w
    from warpsplat.mapping.losses import LossTarget, scale_ratio_loss, total_loss
    from warpsplat.mapping.mapper import semantic_target
    from warpsplat.render import render

    c = m.config
    params = {name: getattr(m.map, name).detach().clone().requires_grad_(True) for name in PARAM_NAMES}
    opt = torch.optim.Adam([{"params": [params[n]], "lr": getattr(c.lr, n)} for n in PARAM_NAMES], eps=1e-15)
    gen = torch.Generator()
    gen.set_state(m.generator.get_state())
    totals = []
    for _ in range(iterations):
        view = m.keyframes.sample(1, gen, device=m.device)[0]
        cam = Camera(viewmat_from_c2w(view.c2w.float()), view.K.float(), view.width, view.height)
        out = render(params["means"], params["quats"], params["log_scales"], params["opacity_logits"],
                     params["colors"], cam.viewmat, cam.K, cam.width, cam.height,
                     semantic_logits=params["semantic_logits"], depth_mode=c.depth_mode)
        loss, logged = total_loss(out, LossTarget(view.rgb, view.depth, semantic_target(view)), c.loss)
        ratio = scale_ratio_loss(params["log_scales"], c.loss.max_scale_ratio)
        (loss + c.loss.scale_ratio_weight * ratio).backward()
        before = params["means"].detach().clone()
        opt.step()
        opt.zero_grad()
        with torch.no_grad():
            params["colors"].clamp_(0.0, 1.0)
            if m.fusion is not None:  # a mean takes var / (var + anchor^2) of its step (issue 29)
                var = m.fusion.variance[:, None]
                gain = var / (var + c.fusion.anchor_sigma ** 2)
                params["means"].copy_(before + gain * (params["means"] - before))
        totals.append(logged["total"] + c.loss.scale_ratio_weight * ratio.item())
    return totals


def test_the_optimiser_loop_follows_the_plain_reference_loop(device):
    m = _mapper(device, iterations_per_frame=0, prune=PruneConfig(every=0))
    for f in ground_traverse(3):
        m.add_frame(f)
    want = _reference_totals(m, 12)
    got = [r["total"] for r in m.optimize(12)]
    # CPU: the same arithmetic; CUDA: fused Adam and atomics reorder the sums
    rel = 1e-5 if device.type == "cpu" else 1e-2
    assert got == pytest.approx(want, rel=rel)
    # no keyframe kept on the device (each prepared when drawn): the same steps
    lean = _mapper(device, iterations_per_frame=0, prune=PruneConfig(every=0), keyframe_device_bytes=0)
    for f in ground_traverse(3):
        lean.add_frame(f)
    assert lean.keyframes.num_views == 0
    lean_totals = [r["total"] for r in lean.optimize(12)]
    if device.type == "cpu":  # the same kernels on the same inputs: bit for bit
        assert lean_totals == got
    else:
        assert lean_totals == pytest.approx(got, rel=rel)
