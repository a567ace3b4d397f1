"""The experiment pipeline: scoring a run, the ablation grid, the report, the figures and the
``warpsplat demo`` / ``warpsplat eval`` commands.

One module fixture runs the demo pipeline once, end to end, on the simulated ``tiny`` traverse
(5 frames, 64x48): simulate, map every registered depth source with the 3DGS mapper and the point
cloud (few iterations; frames 1 and 3 held out), score, draw, write the report. The helpers the
scores rest on (z-buffer projection, DEM masks, 3-D semantic IoU) are checked against brute-force
numpy on small random inputs and known cases."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys

import cv2
import numpy as np
import pytest
import torch
from chunk_helpers import record_chunk_reads

from warpsplat.camera import intrinsics, look_at, project, viewmat_from_c2w
from warpsplat import distributed
from warpsplat.cli import main
from warpsplat.constants import CLASS_NAMES, DEMO_DEPTH_SOURCES, LANDER, NEAR_PLANE, NUM_CLASSES, REGOLITH, ROCK, SKY
from warpsplat.dataset import TraverseDataset
from warpsplat.dem import Dem
from warpsplat.demo import (CELL_EXTRAS_FILE, DATASET_FOLDER, FIGURES_FOLDER, REPORT_FILE, default_workers, demo_config,
                            preset_defaults, run_demo)
from warpsplat.eval.ablation import ABLATION_FILE, Cell, ablation_grid
from warpsplat.eval.evaluate import RESULTS_FILE, _ViewScores, cloud_view, load_run, map_view, score_surface
from warpsplat.eval.ground_truth import natural_dem
from warpsplat.eval.report import TIMING_RULE, write_report
from warpsplat.frame import Frame
from warpsplat.perception.semantics import SEMANTIC_SOURCES

HOLDOUT_EVERY = 2  # frames 1 and 3 are held out, 0, 2 and 4 mapped
MAPPED_EVERY = 2  # the views of mapped frames 0 and 4 are scored
CONFIG = demo_config(iterations_per_frame=1, final_iterations=2)  # few iterations, for test time
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """(output folder, report path) of one demo pipeline run on the tiny preset."""
    out = tmp_path_factory.mktemp("demo")
    report = run_demo(out, preset="tiny", device="cpu", config=CONFIG, holdout_every=HOLDOUT_EVERY,
                      mapped_every=MAPPED_EVERY, progress=False)
    return out, report


def _entries(out):
    import json

    return json.loads((out / ABLATION_FILE).read_text())["cells"]


# -- the pipeline end to end --------------------------------------------------------------------------

def test_demo_maps_its_depth_sources_and_scores_both_methods(demo):
    out, _ = demo
    entries = _entries(out)
    ran = [e for e in entries if e["available"]]
    # one cell per demo depth source and segmentation source (ground truth, plus the shipped model if any)
    assert sorted(e["cell"]["depth_source"] for e in ran) == sorted(list(DEMO_DEPTH_SOURCES) * len(SEMANTIC_SOURCES))
    ds = TraverseDataset(out / DATASET_FOLDER)
    for e in ran:
        r = e["results"]
        assert r["frames"] == {"held_out": [1, 3], "mapped": [0, 2, 4]}
        assert r["scored_frames"] == {"held_out": [1, 3], "mapped": [0, 4]}
        run = load_run(e["run_dir"])
        assert r["methods"]["3dgs"]["count"] == len(run.mapper.map) > 0
        assert r["methods"]["point_cloud"]["count"] == len(run.baseline.cloud) > 0
        for m in ("3dgs", "point_cloud"):
            views = r["methods"][m]["views"]
            assert views["held_out"]["frames"] == 2 and views["mapped"]["frames"] == 2
            # every valid ground-truth pixel of the scored frames is counted once
            valid = sum(int(((ds[i].depth > 0) & (ds[i].depth <= r["max_range"])).sum()) for i in (1, 3))
            assert views["held_out"]["depth"]["n_valid_gt"] == valid
            assert r["methods"][m]["surface"]["overall"]["n_rec"] == r["methods"][m]["count"]
            assert (out / "runs" / e["name"] / RESULTS_FILE).is_file()
        # segmentation is scored where the view shows a surface and the ground truth is not sky
        mapper = load_run(e["run_dir"]).mapper
        scored = sum(int((np.isfinite(map_view(mapper, ds[i])[0]) & (ds[i].labels.numpy() != SKY)).sum())
                     for i in (0, 4))
        non_sky = sum(int((ds[i].labels != SKY).sum()) for i in (0, 4))
        # (ground-truth depth covers nearly every surface pixel; stereo leaves holes)
        coverage = 0.9 if e["cell"]["depth_source"] == "gt" else 0.2
        assert r["methods"]["3dgs"]["views"]["mapped"]["segmentation"]["n_pixels"] == scored > coverage * non_sky
        perception = r["perception"]["depth"]
        if perception["source"] == "gt":  # the ground truth scored against itself
            assert perception["mae"] == 0 and perception["coverage"] == 1 and perception["delta1"] == 1
        else:
            assert 0 < perception["coverage"] < 1 and perception["mae"] > 0


def test_point_cloud_from_ground_truth_depth_lies_on_the_surface(demo):
    """Points back-projected from exact depth: near-zero height error on regolith, and their
    projections into the mapped frames agree with the ground-truth depth (bounds: voxel filter and
    one-pixel z-buffer bleed-through, both far below these)."""
    r = next(e for e in _entries(demo[0]) if e["available"] and e["cell"]["depth_source"] == "gt"
             and e["cell"]["semantic_source"] == "gt")["results"]
    pc = r["methods"]["point_cloud"]
    assert pc["surface"]["per_class"]["regolith"]["height_error"] < 0.02
    assert pc["surface"]["overall"]["precision"] > 0.9
    assert pc["views"]["mapped"]["depth"]["delta1"] > 0.9
    assert pc["semantics_3d"]["mean_iou"] > 0.8


def test_demo_workers_default_to_one_per_core_and_free_memory_on_the_cpu_and_one_on_a_gpu(monkeypatch):
    import warpsplat.demo as demo_module

    def default(preset, device="cpu"):
        d = preset_defaults(preset)
        return default_workers(d["workers"], device, d["worker_gib"])

    monkeypatch.setattr(demo_module, "_available_gib", lambda: 64.0)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    assert default("demo") == 2
    assert default("paper") == 1  # its memory: one cell at a time
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(16)), raising=False)
    assert default("demo") == preset_defaults("demo")["workers"] > 2
    assert default("paper-slice") == 2
    monkeypatch.setattr(demo_module, "_available_gib", lambda: 2.6 * preset_defaults("demo")["worker_gib"])
    assert default("demo") == 2 and default("paper-slice") == 1  # as many as the free memory holds
    monkeypatch.setattr(demo_module, "_available_gib", lambda: 0.5)
    assert default("demo") == 1  # at least one
    monkeypatch.setattr(demo_module, "_available_gib", lambda: None)  # not known (not Linux): cores only
    assert default("demo") == preset_defaults("demo")["workers"]
    assert default("demo", "cuda:0") == 1  # the cells would share one card
    monkeypatch.setattr(distributed, "world_size", lambda: 2)  # under torchrun the ranks share the cells already
    assert default("demo") == 1


def test_the_demo_keeps_each_cells_figures_and_says_how_many_cells_ran_at_once(demo):
    out, report = demo
    ran = [e for e in _entries(out) if e["available"]]
    assert re.search(rf"{len(ran)} of {len(ran)} mapped, scored and drawn in this invocation, [1-4] at a time",
                     report.read_text())
    for e in ran:  # kept for a resumed demo, relative to the run folder, naming figures that are there
        import json

        run_dir = out / "runs" / e["name"]
        kept = json.loads((run_dir / CELL_EXTRAS_FILE).read_text())
        assert {"top_down", "depth_errors"} <= set(kept["figures"]) and "breakdown" not in kept
        assert all(not os.path.isabs(p) and (run_dir / p).is_file() for p in kept["figures"].values())


def test_kept_figures_are_drawn_again_once_the_run_is_scored_again(tmp_path):
    import json

    from warpsplat.demo import CellExtras

    run_dir, figures = tmp_path / "runs" / "cell", tmp_path / "figures"
    run_dir.mkdir(parents=True)
    figures.mkdir()
    (figures / "cell_top_down.png").write_bytes(PNG_MAGIC)
    (run_dir / RESULTS_FILE).write_text('{"a": 1}')
    post = CellExtras(figures)
    assert post.kept(run_dir) is None  # nothing kept yet
    extras = {"scores": hashlib.sha256(b'{"a": 1}').hexdigest(),
              "figures": {"top_down": "../../figures/cell_top_down.png"}}
    (run_dir / CELL_EXTRAS_FILE).write_text(json.dumps(extras))
    assert post.kept(run_dir)["figures"] == {"top_down": str((figures / "cell_top_down.png").resolve())}
    assert CellExtras(figures, breakdown=True).kept(run_dir) is None  # a slice also wants the breakdown
    (run_dir / RESULTS_FILE).write_text('{"a": 2}')  # mapped and scored again (other settings)
    assert post.kept(run_dir) is None
    (run_dir / RESULTS_FILE).write_text('{"a": 1}')
    (figures / "cell_top_down.png").unlink()  # a figure gone
    assert post.kept(run_dir) is None
    (run_dir / CELL_EXTRAS_FILE).write_text("{not json")  # damaged: drawn again, no error
    assert post.kept(run_dir) is None


def test_a_worker_process_that_dies_ends_the_demo_with_an_error_not_a_wait(demo, tmp_path):
    """An unguarded script's workers die as they import it again (as one killed for memory would)."""
    out, _ = demo
    shutil.copytree(out / DATASET_FOLDER, tmp_path / "run" / DATASET_FOLDER)
    script = tmp_path / "unguarded.py"
    script.write_text("import sys\nfrom warpsplat.demo import demo_config, run_demo\n"
                      "run_demo(sys.argv[1], preset='tiny', device='cpu', depth_sources=['gt'], workers=2, "
                      "progress=False, config=demo_config(iterations_per_frame=1, final_iterations=2))\n")
    r = subprocess.run([sys.executable, str(script), str(tmp_path / "run")], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode != 0
    last = r.stderr.strip().splitlines()[-1]
    assert "worker process died" in last and "--workers 1" in last and '__name__ == "__main__"' in last


def test_ctrl_c_in_the_demo_says_that_the_same_command_resumes_it(tmp_path, monkeypatch, capsys):
    import warpsplat.demo as demo_module

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(demo_module, "run_demo", interrupted)
    assert main(["demo", "--preset", "tiny", "--out", str(tmp_path / "demo"), "--no-progress"]) == 130
    err = capsys.readouterr().err.strip()
    assert err.startswith("interrupted: ") and f"kept in {tmp_path / 'demo'}: run the same command again" in err


def test_a_finished_demo_run_again_reads_every_cell_back_without_a_worker(demo, tmp_path, monkeypatch, capsys):
    from warpsplat.eval import ablation

    out, report = demo
    again = tmp_path / "again"
    shutil.copytree(out, again)
    monkeypatch.setattr(ablation, "_run_cells", lambda *a, **k: pytest.fail("a worker was started"))
    text = run_demo(again, preset="tiny", device="cpu", config=CONFIG, holdout_every=HOLDOUT_EVERY,
                    mapped_every=MAPPED_EVERY, progress=True).read_text()
    ran = [e for e in _entries(out) if e["available"]]
    cells = [line for line in capsys.readouterr().out.splitlines() if line.startswith("[ablation]")]
    assert len(cells) == len(ran) and all(line.endswith(": kept (mapped and scored earlier)") for line in cells), cells
    assert f"0 of {len(ran)} mapped, scored and drawn in this invocation" in text
    first = report.read_text()
    for section in ("## Summary", "## Timing"):  # the same scores, and the times of the invocation that made them
        assert text.split(section)[1].split("\n## ")[0] == first.split(section)[1].split("\n## ")[0].replace(
            str(out), str(again))
    timing = text.split("## Timing")[1].split("\n## ")[0]
    assert "—" not in timing.split("|---|")[1], "a kept run lost its wall times"


def test_report_has_the_tables_and_links_existing_figures(demo):
    out, report = demo
    assert report == out / REPORT_FILE
    text = report.read_text()
    for heading in ("Summary (the paper's Table 3)", "Per class (the paper's Table 6)", "bytes per attribute",
                    "Perception inputs", "held-out vs mapped"):
        assert heading in text
    assert "## Where 3DGS loses" not in text  # no breakdown unless asked for (--breakdown)
    summary = text.split("## Summary")[1].split("\n## ")[0]
    cells = len(DEMO_DEPTH_SOURCES) * len(SEMANTIC_SOURCES)
    assert summary.count("| 3DGS |") == cells and summary.count("| Point cloud |") == cells
    for attr in ("means", "quats", "log_scales", "opacity_logits", "colors", "semantic_logits", "labels"):
        assert f"| {attr} |" in text
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert links and all((out / link).is_file() for link in links)
    for e in (e for e in _entries(out) if e["available"]):
        for name in ("top_down", "depth_errors"):
            path = out / FIGURES_FOLDER / f"{e['name']}_{name}.png"
            assert path.read_bytes()[:8] == PNG_MAGIC and f"{FIGURES_FOLDER}/{path.name}" in links


def test_run_figures_read_the_ground_truth_in_chunks_and_draw_the_demos_top_down(demo, tmp_path, monkeypatch):
    from warpsplat.eval import evaluate as evaluate_module
    from warpsplat.eval import figures as figures_module
    from warpsplat.eval import ground_truth as ground_truth_module
    from warpsplat.eval.figures import run_figures

    out, _ = demo
    e = next(e for e in _entries(out) if e["available"])
    run = load_run(e["run_dir"])
    ds = evaluate_module.open_dataset(run)
    whole_reader = ground_truth_module.ground_truth_chunks
    size = len(whole_reader(ds)) // 4 + 1  # four chunks

    def small_chunks(d):
        chunks = whole_reader(d)
        chunks.chunk_points = size
        return chunks

    for module in (ground_truth_module, figures_module):
        monkeypatch.setattr(module, "ground_truth_chunks", small_chunks)
    sizes = record_chunk_reads(monkeypatch)
    ground_truth_module._natural_dems.cache_clear()  # the DEM masks are read in chunks again too
    figs = run_figures(run, ds, tmp_path, prefix=f"{e['name']}_")  # titled as the demo titles it
    # four chunks a pass: the top-down figure's bounds and raster passes, one pass for both DEM masks
    assert max(sizes) <= size and len(sizes) == 3 * 4, sizes
    for name in ("top_down", "dem_error_and_hazards"):  # the same pictures as the demo's (one chunk)
        demo_png = out / FIGURES_FOLDER / figs[name].name
        np.testing.assert_array_equal(cv2.imread(str(figs[name])), cv2.imread(str(demo_png)))


def test_unavailable_cells_are_listed_under_the_table_without_numbers(demo):
    out, _ = demo
    entries = _entries(out)
    missing = [e for e in entries if not e["available"]]
    if len(SEMANTIC_SOURCES) == 1:  # only ground-truth labels: every depth source's "estimated segmentation" cell
        assert len(missing) == len(DEMO_DEPTH_SOURCES) and all("segmentation model" in e["reason"] for e in missing)
    text = write_report(out / "check.md", entries).read_text()
    assert TIMING_RULE in text.split("## Timing")[1].split("\n## ")[0]  # what its '—' means
    summary = text.split("## Summary")[1].split("\n## ")[0]
    rows = [line for line in summary.splitlines() if line.startswith("| ") and "---" not in line][1:]
    assert len(rows) == 2 * (len(entries) - len(missing))  # two methods per cell that ran, nothing else
    assert "n/a" not in summary
    if missing:
        listed = summary.split("Not run")[1]
        for e in missing:
            assert e["reason"] in listed and "to get" in listed
    with pytest.raises(ValueError, match="no available"):
        write_report(out / "none.md", missing or [{"available": False, "cell": {}, "reason": "x", "name": "x"}])


def test_report_counts_skipped_damaged_frames(demo):
    import copy

    out, _ = demo
    entries = copy.deepcopy(_entries(out))
    ran = next(e for e in entries if e["available"])
    ran["results"]["timings"]["skipped_frames"] = [{"frame": 3, "file": "/data/left/000003.png", "error": "x"}]
    text = write_report(out / "skipped.md", entries).read_text()
    assert "1 damaged frame(s) skipped" in text and "frame 3 (/data/left/000003.png)" in text
    timing = text.split("## Timing")[1].split("\n## ")[0]
    assert "Damaged frames skipped" in timing


def test_view_segmentation_skips_sky_and_empty_pixels_the_same_way_for_any_map():
    """Brute force on random label images: only pixels where the view shows a surface and the ground
    truth is not sky are scored; sky has no IoU and stays out of the mean; 'sky as surface' counts the
    ground-truth sky pixels the view covers."""
    rng = np.random.default_rng(3)
    H, W = 12, 16
    gt_labels = rng.integers(0, NUM_CLASSES, (H, W)).astype(np.uint8)
    gt_depth = np.where(gt_labels == SKY, np.inf, rng.uniform(1, 9, (H, W))).astype(np.float32)
    frame = Frame(index=0, rgb=torch.zeros(H, W, 3, dtype=torch.uint8), c2w=torch.eye(4),
                  K=intrinsics(10.0, 10.0, W / 2, H / 2), depth=torch.from_numpy(gt_depth),
                  labels=torch.from_numpy(gt_labels))
    pred = rng.integers(0, NUM_CLASSES, (H, W)).astype(np.uint8)
    depth = np.where(rng.uniform(size=(H, W)) < 0.7, 5.0, np.inf)
    acc = _ViewScores(20.0)
    acc.update(depth, pred, frame)
    seg = acc.result()["segmentation"]
    scored = np.isfinite(depth) & (gt_labels != SKY)
    g, p = gt_labels[scored].astype(int), pred[scored].astype(int)
    ious = {}
    for c in range(NUM_CLASSES):
        union = ((g == c) | (p == c)).sum()
        if c != SKY and union:
            ious[c] = ((g == c) & (p == c)).sum() / union
    assert seg["n_pixels"] == scored.sum()
    assert np.isnan(seg["iou"][CLASS_NAMES[SKY]])
    assert seg["mean_iou"] == pytest.approx(np.mean(list(ious.values())))
    assert seg["pixel_accuracy"] == pytest.approx((g == p).mean())
    sky = gt_labels == SKY
    assert acc.result()["sky_as_surface"] == pytest.approx((sky & np.isfinite(depth)).sum() / sky.sum())


# -- the grid ---------------------------------------------------------------------------------------

def test_grid_follows_the_registries():
    cells = ablation_grid({"gt": None, "sgbm": None}, {"gt": None})
    assert [(c.depth_kind, c.segmentation_kind) for c in cells] == [
        ("estimated", "estimated"), ("estimated", "ground truth"), ("ground truth", "estimated"),
        ("ground truth", "ground truth")]
    assert [c.available for c in cells] == [False, True, False, True]
    assert cells[1].depth_source == "sgbm" and cells[1].semantic_source == "gt"
    assert all(not c.reason for c in cells if c.available)
    assert all("segmentation model" in c.reason and c.semantic_source is None for c in cells if not c.available)
    full = ablation_grid({"gt": None, "sgbm": None, "bm": None}, {"gt": None, "segnet": None})
    assert all(c.available for c in full) and len(full) == 2 * 2 + 1 * 2  # two estimators x two seg kinds, + gt
    assert {c.name for c in full} >= {"depth-bm_seg-segnet", "depth-gt_seg-gt", "depth-sgbm_seg-gt"}
    none = ablation_grid({"gt": None}, {"gt": None})
    assert [c.available for c in none] == [False, False, False, True]
    assert "depth estimator" in none[0].reason and "segmentation model" in none[0].reason
    assert not Cell("estimated", "ground truth", None, "gt").available


# -- helpers against brute force ---------------------------------------------------------------------

def _frame(c2w, K, W, H):
    return Frame(index=0, rgb=torch.zeros(H, W, 3, dtype=torch.uint8), c2w=c2w, K=K)


def test_cloud_view_is_a_nearest_point_z_buffer():
    rng = np.random.default_rng(3)
    W, H = 24, 18
    K = intrinsics(20.0, 20.0, W / 2, H / 2)
    c2w = look_at(torch.tensor([0.0, -3.0, 1.0]), torch.tensor([0.0, 0.0, 0.0]))
    pts = torch.from_numpy(rng.uniform(-2, 2, (3000, 3))).float()
    labels = torch.from_numpy(rng.integers(0, NUM_CLASSES, 3000)).to(torch.uint8)
    depth, lab = cloud_view(pts, labels, _frame(c2w, K, W, H))
    # brute force: every point in turn, keep the nearest per pixel
    uv, z = project(pts.double(), viewmat_from_c2w(c2w.double()), K.double())
    ref_d = np.full((H, W), np.inf)
    ref_l = np.full((H, W), SKY)
    for (u, v), zi, li in zip(uv.numpy(), z.numpy(), labels.numpy()):
        i, j = int(np.floor(v)), int(np.floor(u))
        if zi > NEAR_PLANE and 0 <= i < H and 0 <= j < W and zi < ref_d[i, j]:
            ref_d[i, j], ref_l[i, j] = zi, li
    np.testing.assert_allclose(depth, ref_d, rtol=1e-12)
    np.testing.assert_array_equal(lab, ref_l)
    assert np.isfinite(depth).sum() > 100 and np.isinf(depth).sum() > 10  # both cases occur


def test_natural_dem_masks_object_footprints_and_unseen_nodes():
    rng = np.random.default_rng(4)
    heights = torch.from_numpy(rng.uniform(0, 1, (20, 30)).astype(np.float32))
    dem = Dem(heights, x0=-1.0, y0=2.0, spacing=0.1)
    gt = np.column_stack([rng.uniform(-1, 0.5, 400), rng.uniform(2, 3, 400), rng.uniform(0, 1, 400)])
    labels = rng.choice([REGOLITH, ROCK, LANDER], 400, p=[0.6, 0.3, 0.1]).astype(np.uint8)
    r = 0.12
    nodes = dem.xy().reshape(-1, 2).numpy()
    d = np.linalg.norm(nodes[:, None, :] - gt[None, :, :2], axis=2)  # [nodes, samples]
    near_object = (d[:, labels == LANDER] <= r).any(axis=1)
    unseen = ~(d <= r).any(axis=1)
    flat = heights.numpy().reshape(-1).astype(np.float64)
    got = natural_dem(dem, gt, labels, radius=r).heights.numpy().reshape(-1)
    np.testing.assert_array_equal(np.isnan(got), near_object)
    np.testing.assert_array_equal(got[~near_object], flat[~near_object])
    seen = natural_dem(dem, gt, labels, radius=r, seen_only=True).heights.numpy().reshape(-1)
    np.testing.assert_array_equal(np.isnan(seen), near_object | unseen)
    assert near_object.sum() > 5 and unseen.sum() > 5 and (~near_object & ~unseen).sum() > 50


def test_score_surface_known_cases_and_brute_force_semantics():
    rng = np.random.default_rng(5)
    gt = rng.uniform(0, 1, (500, 3))
    gt_labels = rng.integers(0, NUM_CLASSES - 1, 500).astype(np.uint8)
    dem = Dem(torch.zeros(11, 11), 0.0, 0.0, 0.1)
    grid = natural_dem(dem, gt, np.zeros(500, np.uint8))  # nothing masked
    same = score_surface(gt, gt_labels, gt, gt_labels, grid, grid)
    assert same["surface"]["overall"]["accuracy"] == 0 and same["surface"]["overall"]["fscore"] == 1
    assert same["semantics_3d"]["mean_iou"] == 1 and same["semantics_3d"]["pixel_accuracy"] == 1
    # random reconstruction and labels: the 3-D IoU from brute-force nearest neighbours
    rec = rng.uniform(0, 1, (300, 3))
    rec_labels = rng.integers(0, NUM_CLASSES, 300).astype(np.uint8)
    out = score_surface(rec, rec_labels, gt, gt_labels, grid, grid)["semantics_3d"]
    nn = np.argmin(((rec[:, None] - gt[None]) ** 2).sum(-1), axis=1)
    conf = np.zeros((NUM_CLASSES, NUM_CLASSES), np.int64)
    np.add.at(conf, (gt_labels[nn], rec_labels), 1)
    np.testing.assert_array_equal(np.asarray(out["confusion"]), conf)
    for c, name in enumerate(CLASS_NAMES):
        union = conf[c].sum() + conf[:, c].sum() - conf[c, c]
        expected = conf[c, c] / union if union else float("nan")
        assert out["iou"][name] == pytest.approx(expected, nan_ok=True)
    empty = score_surface(np.zeros((0, 3)), np.zeros(0, np.uint8), gt, gt_labels, grid, grid)
    assert empty["semantics_3d"]["n_pixels"] == 0 and empty["surface"]["overall"]["n_rec"] == 0


def test_evaluate_scores_the_point_cloud_lac_once_on_the_raster_of_its_points(demo, monkeypatch):
    from dataclasses import asdict

    from warpsplat.eval import evaluate as evaluate_module
    from warpsplat.eval.surface_metrics import lac_map_score

    e = next(e for e in _entries(demo[0]) if e["available"] and e["cell"]["depth_source"] == "gt")
    run = load_run(e["run_dir"])
    ds = evaluate_module.open_dataset(run)
    scored = []
    monkeypatch.setattr(evaluate_module, "lac_map_score", lambda rec, dem: scored.append(len(rec)) or lac_map_score(rec, dem))
    methods = evaluate_module.evaluate(run, ds, mapped_every=MAPPED_EVERY)["methods"]
    assert scored == [len(run.mapper.map)]  # the 3DGS means (lac_means) only: not the points, nor the density surface
    assert "lac" not in methods["3dgs"]["density_surface"]
    # the point cloud's LAC (from score_dems) is the score of its points per cell, as lac_map_score gives it
    gt_xyz, gt_labels = (t.numpy() for t in ds.gt_points())
    lac_dem = natural_dem(ds.gt_dem(), gt_xyz, gt_labels, seen_only=True)
    points = run.baseline.cloud.points.cpu().numpy().astype(np.float64)
    assert methods["point_cloud"]["lac"] == asdict(lac_map_score(points, lac_dem))
    means = run.mapper.map.means.detach().cpu().numpy().astype(np.float64)
    assert methods["3dgs"]["lac_means"] == asdict(lac_map_score(means, lac_dem))


# -- the commands --------------------------------------------------------------------------------------

def test_demo_command_on_the_tiny_preset(demo, tmp_path, capsys):
    out = tmp_path / "demo"
    shutil.copytree(demo[0] / DATASET_FOLDER, out / DATASET_FOLDER)  # reused, not simulated again
    code = main(["demo", "--preset", "tiny", "--out", str(out), "--device", "cpu", "--depth", "gt", "--no-progress"])
    assert code == 0
    assert (out / REPORT_FILE).is_file() and str(out / REPORT_FILE) in capsys.readouterr().out
    expected = sorted(f"depth-gt_seg-{s}" for s in SEMANTIC_SOURCES)  # --depth gt: every segmentation source
    assert sorted(e["name"] for e in _entries(out) if e["available"]) == expected
    # run again (a second 'make demo'): the runs are mapped afresh, not refused as non-empty folders
    assert main(["demo", "--preset", "tiny", "--out", str(out), "--device", "cpu", "--depth", "gt", "--no-progress"]) == 0
    # a data set of another preset in the folder is refused, not overwritten
    assert main(["demo", "--preset", "demo", "--out", str(out), "--no-progress"]) == 1
    assert "holds preset 'tiny'" in capsys.readouterr().err


def test_eval_command_scores_a_run_and_fails_clearly_without_one(demo, tmp_path, capsys):
    run_dir = demo[0] / "runs" / "depth-gt_seg-gt"
    out = tmp_path / "scored"
    assert main(["eval", str(run_dir), "--out", str(out), "--device", "cpu", "--no-progress"]) == 0
    assert (out / RESULTS_FILE).is_file() and (out / "report.md").is_file()
    assert (out / "figures" / "top_down.png").read_bytes()[:8] == PNG_MAGIC
    capsys.readouterr()
    missing = tmp_path / "no_such_run"
    assert main(["eval", str(missing)]) != 0
    err = capsys.readouterr().err
    assert "warpsplat eval: error" in err and str(missing) in err and "no run folder" in err
    empty = tmp_path / "empty_run"
    empty.mkdir()
    assert main(["eval", str(empty)]) != 0
    assert "checkpoint.pt: missing" in capsys.readouterr().err


def test_the_timing_table_splits_each_runs_wall_time_into_mapping_and_evaluation():
    from warpsplat.eval.report import timing_table

    cell = {"depth_kind": "ground truth", "depth_source": "gt", "segmentation_kind": "ground truth",
            "semantic_source": "gt"}
    timings = {"frames_mapped": 4, "skipped_frames": [], "gaussians": 10, "iterations": 3, "frames_per_second": 1.0,
               "iterations_per_second": 2.0}
    mapped = {"available": True, "cell": cell, "map_seconds": 30.0, "wall_seconds": 42.0, "results": {"timings": timings}}
    scored_only = {**mapped, "map_seconds": None, "wall_seconds": 9.0}  # the map was done before this invocation
    kept = {k: v for k, v in mapped.items() if k not in ("map_seconds", "wall_seconds")}  # scored before too
    header, _, *rows = timing_table([mapped, scored_only, kept]).splitlines()
    columns = [c.strip() for c in header.strip("|").split("|")]
    assert columns[-3:-1] == ["Mapping wall time [s]", "Evaluation wall time [s]"]
    assert [[c.strip() for c in r.strip("|").split("|")][-3:-1] for r in rows] == [["30", "12"], ["—", "9"], ["—", "—"]]
    # the process: a demo's worker by its pid, else the torchrun rank
    in_worker = {**mapped, "rank": 0, "worker_pid": 4242, "device": "cpu"}
    in_rank = {**mapped, "rank": 1, "worker_pid": None, "device": "cuda:1"}
    processes = [r.strip("|").split("|")[-1].strip() for r in timing_table([in_worker, in_rank]).splitlines()[2:]]
    assert processes == ["worker pid 4242 (cpu)", "rank 1 (cuda:1)"]


def test_a_cells_times_are_kept_with_its_scores_and_an_earlier_runs_are_dropped(tiny_traverse, tmp_path):
    """cell.json is written with eval.json, before the figures: a job cut off while drawing keeps the times of
    the run it scored, and a run mapped afresh does not inherit an earlier run's times."""
    from warpsplat.eval.ablation import CELL_FILE, _map_and_score

    cell = next(c for c in ablation_grid() if c.available and c.depth_source == "gt" and c.semantic_source == "gt")
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / CELL_FILE).write_text('{"rank": 7, "wall_seconds": 999.0, "map_seconds": 998.0}')  # another run's

    def cut_off(*args):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _map_and_score(cell, tiny_traverse, run_dir, CONFIG, "cpu", HOLDOUT_EVERY, False, MAPPED_EVERY, False, None,
                       cut_off)
    kept = json.loads((run_dir / CELL_FILE).read_text())
    assert (run_dir / RESULTS_FILE).is_file() and kept["rank"] == 0 and not kept["reused"]
    assert kept["worker_pid"] is None  # mapped in this process, not a worker
    assert 0 < kept["map_seconds"] < kept["wall_seconds"] < 998.0


def test_a_cell_mapped_in_a_worker_process_names_that_process():
    from warpsplat.eval.ablation import worker_pid
    from warpsplat.workers import in_workers

    assert worker_pid() is None
    (pid,) = in_workers(worker_pid, [()], 1)
    assert isinstance(pid, int) and pid != os.getpid()
