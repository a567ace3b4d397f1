"""End-to-end mapping of the simulated ``tiny`` traverse (5 frames, 64x48) with ground-truth depth and
labels: held-out depth and semantics, loss reduction, resume after a kill, and the ``warpsplat map``
command. One module fixture simulates the traverse once and maps it once through the CLI, holding out
every 2nd frame (frames 0, 2, 4 are mapped; 1 and 3 are held out)."""

from __future__ import annotations

import csv
import dataclasses
import json

import pytest
import torch
import torch.nn.functional as F

from warpsplat.checkpoint import load as load_checkpoint
from warpsplat.cli import main
from warpsplat.constants import SKY
from warpsplat.dataset import TraverseDataset
from warpsplat.mapping.config import MapperConfig
from warpsplat.mapping.gaussian_map import PARAM_NAMES
from warpsplat.mapping.losses import LossTarget, dense_and_empty_masks, total_loss
from warpsplat.mapping.mapper import Mapper, render_map
from warpsplat.mapping.run import CHECKPOINT, RunOptions, run_mapping
from warpsplat.ply import read_ply
from warpsplat.sim.simulate import simulate

HOLDOUT_EVERY = 2
# Coarse and short, for test time; only fields the CLI exposes differ from the defaults, so the CLI
# run and the library runs below use the same method settings.
VOXEL = 0.2  # m
ITERATIONS_PER_FRAME = 5
FINAL_ITERATIONS = 30
CONFIG = dataclasses.replace(MapperConfig(), voxel_size=VOXEL, iterations_per_frame=ITERATIONS_PER_FRAME,
                             final_iterations=FINAL_ITERATIONS)
CLI_MAPPER_ARGS = ["--voxel-size", str(VOXEL), "--iterations-per-frame", str(ITERATIONS_PER_FRAME),
                   "--final-iterations", str(FINAL_ITERATIONS), "--mode", "sync", "--device", "cpu",
                   "--seed", str(CONFIG.seed), "--max-depth", str(CONFIG.max_depth)]
RUN_OUTPUTS = ("map.ply", "map_points.ply", "baseline_points.ply", CHECKPOINT, "losses.csv", "losses.png",
               "renders/partial_novel_views.png", "renders/final_novel_views.png",
               "renders/final_holdout_views.png", "timings.json", "memory.json", "run.json")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The simulated traverse and one uninterrupted CLI mapping run of it: (dataset, run folder, exit code)."""
    root = tmp_path_factory.mktemp("tiny")
    data = simulate("tiny", root / "data", seed=0, progress=False, overwrite=True)
    run_dir = root / "run"
    code = main(["map", str(data), "--out", str(run_dir), "--holdout-every", str(HOLDOUT_EVERY),
                 "--checkpoint-every", "1", "--no-progress", *CLI_MAPPER_ARGS])
    return TraverseDataset(data), run_dir, code


def _final_mapper(run_dir) -> Mapper:
    return Mapper.from_state_dict(load_checkpoint(run_dir / CHECKPOINT)["mapper"])


def _neighbourhood_span(depth: torch.Tensor, valid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per pixel, the min and max of ``depth`` over the valid pixels of its 3x3 neighbourhood.  # [H, W] x2"""
    inf = torch.full_like(depth, float("inf"))
    lo = -F.max_pool2d(torch.where(valid, -depth, -inf)[None, None], 3, 1, 1)[0, 0]
    hi = F.max_pool2d(torch.where(valid, depth, -inf)[None, None], 3, 1, 1)[0, 0]
    return lo, hi


def _single_class_interior(labels: torch.Tensor) -> torch.Tensor:
    """[H, W] bool: the pixel's whole 3x3 neighbourhood (inside the image) has its label."""
    lab = labels.float()[None, None]
    big = torch.full_like(lab, 1e3)
    hi = F.max_pool2d(lab, 3, 1, 1)
    lo = -F.max_pool2d(torch.where(lab >= 0, -lab, -big), 3, 1, 1)
    return (hi == lo)[0, 0]


def test_cli_writes_every_output_of_a_run(tiny):
    """``warpsplat map`` exits 0 and writes what run.py's docstring lists, each readable and consistent."""
    ds, run_dir, code = tiny
    assert code == 0
    for name in RUN_OUTPUTS:
        path = run_dir / name
        assert path.is_file() and path.stat().st_size > 0, name
    timings = json.loads((run_dir / "timings.json").read_text())
    mapped = [i for i in range(len(ds)) if i % HOLDOUT_EVERY != HOLDOUT_EVERY - 1]
    assert timings["frames_mapped"] == len(mapped) == 3
    assert timings["held_out_frames"] == [1, 3]
    assert timings["iterations"] == len(mapped) * ITERATIONS_PER_FRAME + FINAL_ITERATIONS
    run = json.loads((run_dir / "run.json").read_text())
    assert run["config"]["voxel_size"] == VOXEL and run["depth_source"] == "gt"
    memory = json.loads((run_dir / "memory.json").read_text())
    mapper = _final_mapper(run_dir)
    assert read_ply(run_dir / "map.ply")["x"].shape[0] == len(mapper.map) == timings["gaussians"] > 0
    assert read_ply(run_dir / "baseline_points.ply")["x"].shape[0] == timings["baseline_points"] > 0
    assert memory["gaussians"] and memory["baseline"]
    with open(run_dir / "losses.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == timings["iterations"]
    assert {"total", "rgb", "depth", "semantic"} <= set(rows[0])


def test_cli_names_a_missing_data_set_folder(tmp_path, capsys):
    missing = tmp_path / "no_such_traverse"
    code = main(["map", str(missing), "--out", str(tmp_path / "run"), "--no-progress", "--device", "cpu"])
    assert code != 0
    assert str(missing) in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_held_out_depth_and_semantics_match_the_ground_truth(tiny):
    """Rendered depth (alpha-normalised) and semantics of the held-out poses against the ground truth.

    The bound, from the geometry: every Gaussian is seeded at a back-projected ground-truth point, one
    per voxel of side v (0.2 m here), with a sigma of about the sample spacing, so the map represents
    the surface to within a voxel and blurs it over about one pixel on screen. A one-pixel blur is no
    small error in metres here: at 64x48 (f = 46 px) the ground seen from h = 1.3 m changes depth by
    about z^2 / (f h) per image row (0.3 m at 4 m, 1.7 m at 10 m, up to the 20 m mapping range) and
    objects stand in front of far ground. So the test is per pixel and scale-free: the rendered depth
    must lie within the span of the ground-truth depths of the pixel's 3x3 neighbourhood, widened by
    one voxel v. A correct map meets it on nearly every dense pixel; the un-optimised map of isotropic
    blobs (which renders ground too near by about sigma z / h) does not (a third of the pixels), so we
    ask for 90%. Pixels must be covered too: alpha > 0.5 on 95% of the dense pixels, and sky mostly
    empty (alpha < 0.5 on 80% of sky pixels; the horizon row blurs). Semantics: away from label
    boundaries (3x3 neighbourhood of one class) the argmax must be right on 95% of the pixels; at
    boundaries a one-pixel blur may go either way, so overall 90%.
    """
    ds, run_dir, code = tiny
    assert code == 0
    mapper = _final_mapper(run_dir)
    held_out = [i for i in range(len(ds)) if i % HOLDOUT_EVERY == HOLDOUT_EVERY - 1]
    assert held_out == [1, 3]
    for i in held_out:
        f = ds[i]
        out = mapper.render(mapper.camera_for(f.c2w, f.K, f.width, f.height))
        dense, _ = dense_and_empty_masks(f.depth, f.labels, mapper.config.max_depth)
        sky = f.labels == SKY
        assert dense.sum() > 0.5 * dense.numel() and sky.any()
        lo, hi = _neighbourhood_span(f.depth, dense)
        z = out.depth_normalized
        within = (z >= lo - VOXEL) & (z <= hi + VOXEL)
        assert within[dense].float().mean() >= 0.9, f"frame {i}: {within[dense].float().mean():.3f}"
        assert (out.alpha[dense] > 0.5).float().mean() >= 0.95
        assert (out.alpha[sky] < 0.5).float().mean() >= 0.8
        predicted = out.semantics.argmax(-1)
        right = predicted == f.labels.long()
        interior = _single_class_interior(f.labels) & dense
        assert right[interior].float().mean() >= 0.95, f"frame {i}: {right[interior].float().mean():.3f}"
        assert right[dense].float().mean() >= 0.9, f"frame {i}: {right[dense].float().mean():.3f}"


def _keyframe_loss(mapper: Mapper) -> dict:
    """Each loss term averaged over every keyframe (fixed views, no sampling).  # {name: float}"""
    sums: dict = {}
    with torch.no_grad():
        for pos in range(len(mapper.keyframes)):
            kf = mapper.keyframes[pos]
            cam = mapper.camera_for(kf.c2w, kf.K, kf.width, kf.height)
            out = render_map(mapper.map, cam)
            _, terms = total_loss(out, LossTarget(kf.rgb, kf.depth, kf.labels), mapper.config.loss,
                                  log_scales=mapper.map.log_scales)
            for k, v in terms.items():
                sums[k] = sums.get(k, 0.0) + v / len(mapper.keyframes)
    return sums


def test_optimisation_lowers_the_loss_over_the_keyframes(tiny):
    ds, _, _ = tiny
    mapper = Mapper(dataclasses.replace(CONFIG, iterations_per_frame=0), prior_height=ds.prior_dem().sample)
    for i in range(0, len(ds), HOLDOUT_EVERY):
        mapper.add_frame(ds[i])
    assert len(mapper.keyframes) == 3 and mapper.iteration == 0
    before = _keyframe_loss(mapper)
    mapper.optimize(30)
    after = _keyframe_loss(mapper)
    assert after["total"] < 0.8 * before["total"], (before, after)
    for term in ("rgb", "depth", "semantic"):
        assert after[term] < before[term], (term, before[term], after[term])


def test_a_killed_run_resumes_to_the_same_map(tiny, tmp_path):
    """Killed after its 3rd frame (a checkpoint was written after the 2nd), resumed: the same map, bit for bit."""
    ds, full_dir, code = tiny
    assert code == 0
    run_dir = tmp_path / "run"
    opts = RunOptions(holdout_every=HOLDOUT_EVERY, checkpoint_every=2, progress=False, config=CONFIG)
    assert run_mapping(ds.root, run_dir, dataclasses.replace(opts, stop_after=3)) == {"stopped_after": 3}
    killed = load_checkpoint(run_dir / CHECKPOINT)
    assert killed["mapper"]["frames_added"] == 2 and killed["mapper"]["last_frame_index"] == 2
    run_mapping(ds.root, run_dir, dataclasses.replace(opts, resume=True))

    full, resumed = (load_checkpoint(d / CHECKPOINT) for d in (full_dir, run_dir))
    a, b = full["mapper"], resumed["mapper"]
    assert a["iteration"] == b["iteration"] and a["frames_added"] == b["frames_added"] == 3
    m_full, m_res = Mapper.from_state_dict(a), Mapper.from_state_dict(b)
    assert len(m_full.map) == len(m_res.map) > 0
    for name in PARAM_NAMES:
        assert torch.equal(getattr(m_full.map, name), getattr(m_res.map, name)), name
    for ga, gb in zip(m_full.optimizer.param_groups, m_res.optimizer.param_groups):
        sa, sb = m_full.optimizer.state[ga["params"][0]], m_res.optimizer.state[gb["params"][0]]
        for key in ("exp_avg", "exp_avg_sq", "step"):
            assert torch.equal(sa[key], sb[key]), (ga["name"], key)
    assert [r["total"] for r in a["loss_log"]] == [r["total"] for r in b["loss_log"]]
    for key in ("points", "colors", "labels"):
        assert torch.equal(full["baseline"]["cloud"]["data"][key], resumed["baseline"]["cloud"]["data"][key]), key
