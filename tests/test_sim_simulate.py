"""End to end: the tiny traverse on disk, its internal consistency, determinism by seed, the CLI,
and a small spirals set."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
from scipy.spatial import cKDTree

from warpsplat.camera import backproject
from warpsplat.cli import main
from warpsplat.constants import CLASS_NAMES, HUMAN, LANDER, ROCK, ROVER
from warpsplat.dataset import CONTACT_SHEET_FILE, MAP_FILE, SpiralsDataset, TraverseDataset
from warpsplat.sim import CameraConfig, preset, simulate, simulate_spirals, spirals_preset


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("tiny") / "seed0"
    return simulate("tiny", root, seed=0, progress=False)


def test_tiny_traverse_reads_back_with_every_class(tiny):
    cfg = preset("tiny")
    ds = TraverseDataset(tiny).validate()
    assert len(ds) == cfg.traverse.num_frames == ds.meta["num_frames"]
    assert (ds.width, ds.height) == (cfg.camera.width, cfg.camera.height)
    frame = ds[2]
    assert frame.rgb.shape == frame.right.shape == (48, 64, 3) and frame.baseline == cfg.camera.baseline
    seen = set(np.unique(np.concatenate([ds.labels(i).numpy().ravel() for i in range(len(ds))])).tolist())
    assert seen == set(range(len(CLASS_NAMES)))
    points, classes = ds.gt_points()
    assert {ROCK, ROVER, HUMAN, LANDER} <= set(np.unique(classes.numpy()).tolist())
    for name in (CONTACT_SHEET_FILE, MAP_FILE):
        image = cv2.imread(str(tiny / name))
        assert image is not None and image.shape[0] > 300


def test_depth_maps_lie_on_the_ground_truth_surface(tiny):
    ds = TraverseDataset(tiny)
    points, _ = ds.gt_points()
    tree = cKDTree(points.numpy())
    spacing = ds.meta["gt_points"]["spacing"]
    for i in range(len(ds)):
        f = ds[i]
        depth = f.depth.clone()
        valid = np.isfinite(depth.numpy()) & (depth.numpy() < ds.meta["mapping_max_depth"] - 0.5)
        xyz = backproject(depth.nan_to_num(posinf=0.0), f.K, f.c2w).numpy()[valid]
        dist = tree.query(xyz)[0]
        assert np.mean(dist < np.sqrt(3) * spacing) > 0.98 and np.median(dist) < spacing


def test_rover_poses_sit_on_the_ground_truth_dem_and_the_prior_is_close(tiny):
    ds = TraverseDataset(tiny)
    cfg = preset("tiny")
    dem, prior = ds.gt_dem(), ds.prior_dem()
    mast = ds.c2w[:, :3, 3] + 0.5 * ds.baseline * ds.c2w[:, :3, 0]  # between the two cameras
    ground = dem.sample(mast[:, :2])
    np.testing.assert_allclose(mast[:, 2] - ground, cfg.camera.mast_height, atol=0.15)
    xy = prior.xy().reshape(-1, 2)
    diff = (prior.heights.reshape(-1) - dem.sample(xy)).numpy()
    diff = diff[np.isfinite(diff)]
    assert diff.size > 100 and 0.05 < np.sqrt(np.mean(diff ** 2)) < 0.3  # prior noise std 0.1 m


def test_right_image_is_the_left_one_seen_through_the_depth(tiny):
    ds = TraverseDataset(tiny)
    f = ds[0]
    left, right = f.rgb.numpy().astype(float), f.right.numpy().astype(float)
    depth = f.depth.numpy()
    fx = float(f.K[0, 0])
    v, u = np.nonzero(np.isfinite(depth))
    ur = np.round(u + 0.5 - fx * f.baseline / depth[v, u] - 0.5).astype(int)
    ok = (ur >= 0) & (ur < ds.width)
    warped = np.abs(right[v[ok], ur[ok]] - left[v[ok], u[ok]]).mean()
    unwarped = np.abs(right[v[ok], u[ok]] - left[v[ok], u[ok]]).mean()
    assert warped < 0.5 * unwarped


def test_same_seed_same_files_other_seed_other_world(tiny, tmp_path, capsys):
    again = simulate("tiny", tmp_path / "again", seed=0, progress=False)
    previews = {CONTACT_SHEET_FILE, MAP_FILE}  # matplotlib output, not data
    files = sorted(p.relative_to(tiny) for p in tiny.rglob("*") if p.is_file() and p.name not in previews)
    assert len(files) > 20
    for rel in files:
        assert (again / rel).read_bytes() == (tiny / rel).read_bytes(), rel
    # the CLI, with another seed
    assert main(["simulate", "--preset", "tiny", "--out", str(tmp_path / "seed1"), "--seed", "1",
                 "--no-progress"]) == 0
    assert "seed 1" in capsys.readouterr().out
    other = TraverseDataset(tmp_path / "seed1")
    assert not np.array_equal(other.rgb(0).numpy(), TraverseDataset(tiny).rgb(0).numpy())
    assert other.gt_points()[0].shape != TraverseDataset(tiny).gt_points()[0].shape


def test_cli_help_and_errors(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--help"])
    assert exc.value.code == 0 and "--preset" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--preset", "huge", "--out", str(tmp_path)])
    assert exc.value.code == 2
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "note.txt").write_text("keep me")
    assert main(["simulate", "--out", str(tmp_path / "busy"), "--no-progress"]) == 1
    assert "not empty" in capsys.readouterr().err
    assert (tmp_path / "busy" / "note.txt").read_text() == "keep me"
    with pytest.raises(ValueError, match="preset"):
        preset("huge")
    with pytest.raises(TypeError, match="preset_or_config"):
        simulate(42, tmp_path / "x")


def test_small_spirals_set_has_its_splits_and_targets(tmp_path):
    cfg = dataclasses.replace(spirals_preset("tiny"), camera=CameraConfig(width=32, height=24), scenes=(2, 1, 1),
                              frames_per_scene=2)
    root = simulate_spirals(cfg, tmp_path / "spirals", seed=3, progress=False)
    sizes = {s: len(SpiralsDataset(root, s)) for s in ("train", "val", "test")}
    assert sizes == {"train": 4, "val": 2, "test": 2}
    train = SpiralsDataset(root, "train")
    targets = [s.meta["target"] for s in train.sequences]
    assert targets == ["rover", "lander"]
    target_class = {"rover": ROVER, "lander": LANDER}
    for seq in train.sequences:
        assert (seq.labels(1).numpy() == target_class[seq.meta["target"]]).mean() > 0.02  # looked at
    suns = {s.meta["sun"]["azimuth_deg"] for s in train.sequences}
    assert len(suns) == 2  # each scene its own sun
    assert train[3].index == 1 and train.locate(3) == (1, 1)
    with pytest.raises(ValueError, match="split"):
        SpiralsDataset(root, "training")



def test_an_interrupted_traverse_resumed_equals_an_uninterrupted_one(tmp_path):
    """A simulation stopped after 2 frames (as if killed), then resumed, writes the same files."""
    from warpsplat.sim.simulate import Interrupted, simulate
    from warpsplat.sim.writer import FRAMES_LOG, PROGRESS_FILE

    whole = simulate("tiny", tmp_path / "whole", seed=2, progress=False, device="cpu")
    cut = tmp_path / "cut"
    with pytest.raises(Interrupted):
        simulate("tiny", cut, seed=2, progress=False, device="cpu", stop_after=2)
    assert not (cut / "meta.json").exists() and (cut / FRAMES_LOG).read_text().split() == ["0", "1"]
    with pytest.raises(ValueError, match=r"other settings: --seed 2 \(now 3\); resume with the same settings"):
        simulate("tiny", cut, seed=3, progress=False, device="cpu", resume=True)
    with pytest.raises(ValueError, match=r"other settings: --preset 'tiny' \(now 'demo'\);"):  # not its sizes too
        simulate("demo", cut, seed=2, progress=False, device="cpu", resume=True)
    kept = cut / "left" / "000001.png"
    written = kept.stat().st_mtime_ns
    simulate("tiny", cut, seed=2, progress=False, device="cpu", resume=True)
    assert kept.stat().st_mtime_ns == written  # a logged frame is kept, not rendered again
    assert not (cut / PROGRESS_FILE).exists() and not (cut / FRAMES_LOG).exists()
    files = sorted(p.relative_to(whole) for p in whole.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(cut) for p in cut.rglob("*") if p.is_file())
    for f in files:
        assert (whole / f).read_bytes() == (cut / f).read_bytes(), f
