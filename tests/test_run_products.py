"""A real run of the tiny traverse, then everything this issue adds on top of it: the insertion log
(against a plain list model, and saved in map.ply and the checkpoint), live snapshots, the viewer's run
scene, ``warpsplat export`` and ``warpsplat view --screenshot``."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from warpsplat.checkpoint import load as load_checkpoint
from warpsplat.cli import main
from warpsplat.mapping.gaussian_map import GaussianMap
from warpsplat.mapping.insertions import InsertionLog
from warpsplat.ply import read_ply
from warpsplat.viewer.browser import find_chromium, free_port

MAP_ARGS = ["--voxel-size", "0.2", "--iterations-per-frame", "2", "--final-iterations", "5", "--mode", "sync",
            "--device", "cpu", "--no-progress"]


@pytest.fixture(scope="module")
def run(tmp_path_factory, tiny_traverse):
    run_dir = tmp_path_factory.mktemp("tinyrun") / "run"
    assert main(["map", str(tiny_traverse), "--out", str(run_dir), "--live-every", "2", "--checkpoint-every", "2",
                 *MAP_ARGS]) == 0
    return run_dir


def test_insertion_log_follows_adds_prunes_and_loads():
    rng = np.random.default_rng(0)
    gmap = GaussianMap()
    log = InsertionLog(gmap)
    model = []  # plain list: the frame of each row
    for frame in range(6):
        n = int(rng.integers(0, 40))
        log.current = frame
        gmap.add(torch.randn(n, 3), torch.rand(n, 3), torch.zeros(n, 3), torch.zeros(n, gmap.num_classes))
        model += [frame] * n
        if frame % 2:
            keep = torch.from_numpy(rng.random(len(gmap)) < 0.7)
            gmap.prune(keep)
            model = [f for f, k in zip(model, keep.tolist()) if k]
        assert log.frames.tolist() == model
    gmap.load_state_dict(gmap.state_dict())  # a load knows no history
    assert (log.frames == -1).all() and len(log.frames) == len(gmap)
    with pytest.raises(ValueError, match="frames"):
        log.load(torch.zeros(len(gmap) + 1))


def test_run_saves_insertion_frames_in_the_ply_and_the_checkpoint(run):
    cols = read_ply(run / "map.ply")
    state = load_checkpoint(run / "checkpoint.pt")["mapper"]
    np.testing.assert_array_equal(cols["frame"], state["insertion_frames"].numpy())
    mapped = {r["frame"] for r in state["frame_log"]}
    assert set(np.unique(cols["frame"]).tolist()) <= mapped and len(np.unique(cols["frame"])) >= 2
    assert cols["frame"].min() == 0  # the first frame's Gaussians are there


def test_live_snapshot_and_run_scene(run):
    from warpsplat.viewer.live import LIVE_FILE, SnapshotFollower
    from warpsplat.viewer.scene import load_run_scene

    follower = SnapshotFollower(run / LIVE_FILE)
    live = follower.read()
    state = load_checkpoint(run / "checkpoint.pt")["mapper"]
    # written every 2nd of the 5 frames and once more after the final optimisation: the finished map
    assert len(live.splats) == len(read_ply(run / "map.ply")["x"]) == len(state["map"]["params"]["means"])
    assert [k.index for k in live.keyframes] == [r["frame"] for r in state["frame_log"]]
    assert follower.read() is None  # unchanged: nothing to do
    scene = load_run_scene(run)
    assert len(scene.splats) == len(read_ply(run / "map.ply")["x"])
    assert len(scene.keyframes) == len(state["frame_log"]) and scene.path.shape[1] == 3
    assert set(scene.layers) == {"point-cloud baseline", "ground truth"}


def state_variance(run):
    """The depth variance of the run's Gaussians in its checkpoint (float32, as the PLY stores it)."""
    return load_checkpoint(run / "checkpoint.pt")["mapper"]["fusion"]["variance"].numpy().astype(np.float32)


def test_export_writes_the_products_and_rejects_a_zero_cell(run, tmp_path, capsys):
    assert main(["export", str(run), "--dem", str(tmp_path / "dem"), "--cell-size", "0.1"]) == 0
    meta = json.loads((tmp_path / "dem" / "dem.json").read_text())
    elevation = np.load(tmp_path / "dem" / "elevation.npy")
    assert elevation.dtype == np.float32 and elevation.shape == (meta["grid"]["ny"], meta["grid"]["nx"])
    known = np.isfinite(elevation)
    assert known.mean() > 0.05  # a forward-looking camera sees a wedge of the box around the means
    from warpsplat.dataset import TraverseDataset
    from warpsplat.products import Grid

    ds = TraverseDataset(json.loads((run / "run.json").read_text())["dataset"])
    truth = ds.gt_dem().sample(Grid.from_dict(meta["grid"]).centres()[known])
    err = np.abs(elevation[known] - truth)[np.isfinite(truth)]
    print(f"DEM error on the tiny run: median {np.median(err):.3f} m, 90 % {np.percentile(err, 90):.3f} m")
    assert np.median(err) < 0.05  # 20 cm voxels, rocks included (the ground-truth DEM is the natural surface)
    for name in ("classes", "hazard", "slope", "roughness"):
        assert (tmp_path / "dem" / f"{name}.tif").is_file() and (tmp_path / "dem" / f"{name}.png").is_file()
    # the run's map carries each Gaussian's depth variance, which the export weighs the means by
    from warpsplat.mapfile import VARIANCE_COLUMN

    variance = read_ply(run / "map.ply")[VARIANCE_COLUMN]
    assert np.array_equal(variance, state_variance(run)) and np.all(variance >= 0)
    from warpsplat.mapfile import load_map
    from warpsplat.products import map_products

    grid = Grid.from_dict(meta["grid"])
    weighted = map_products(load_map(run), grid=grid, variance=variance).elevation.astype(np.float32)
    assert np.array_equal(np.isfinite(weighted), known)
    assert np.allclose(weighted[known], elevation[known], atol=1e-6)
    assert main(["export", str(run), "--dem", str(tmp_path / "bad"), "--cell-size", "0"]) == 1
    assert "cell_size" in capsys.readouterr().err


@pytest.mark.skipif(find_chromium() is None, reason="no Chromium: 'make browser' installs Debian's package (as root)")
def test_view_screenshot_of_a_run(run, tmp_path):
    out = tmp_path / "view.png"
    assert main(["view", str(run), "--port", str(free_port()), "--screenshot", str(out), "--seconds", "240"]) == 0
    from PIL import Image

    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape == (800, 1280, 3) and img.std() > 10


def test_serve_mapper_follows_the_mapper_in_process(run):
    import time

    from warpsplat.mapping.mapper import Mapper
    from warpsplat.viewer import serve_mapper

    mapper = Mapper.from_state_dict(load_checkpoint(run / "checkpoint.pt")["mapper"])
    viewer = serve_mapper(mapper, port=free_port(), interval=0.2)
    try:
        assert len(viewer._splats) == len(mapper.map)
        np.testing.assert_array_equal(viewer._splats.frames, mapper.insertions.frames.numpy())
        with mapper.lock:
            mapper.map.prune(torch.arange(len(mapper.map)) % 3 != 0)
        mapper.optimize(1)  # the worker sees a new iteration and sends the smaller map
        deadline = time.time() + 60
        while len(viewer._splats) != len(mapper.map) and time.time() < deadline:
            time.sleep(0.1)
        assert len(viewer._splats) == len(mapper.map)
        np.testing.assert_allclose(viewer._splats.centers, mapper.map.means.detach().numpy(), atol=1e-6)
    finally:
        viewer.stop()


def test_snapshot_follower_sends_each_new_snapshot_once(run, tmp_path):
    from warpsplat.mapping.mapper import Mapper
    from warpsplat.viewer.live import SnapshotFollower, write_snapshot

    class FakeViewer:
        def __init__(self):
            self.scenes = []

        def set_scene(self, scene):
            self.scenes.append(scene)

    mapper = Mapper.from_state_dict(load_checkpoint(run / "checkpoint.pt")["mapper"])
    follower, viewer = SnapshotFollower(tmp_path / "live.npz"), FakeViewer()
    assert not follower.update(viewer)  # nothing written yet
    write_snapshot(tmp_path / "live.npz", mapper)
    assert follower.update(viewer) and not follower.update(viewer)
    n0 = len(mapper.map)
    with mapper.lock:
        mapper.map.prune(torch.arange(len(mapper.map)) % 2 == 0)
    write_snapshot(tmp_path / "live.npz", mapper)
    assert follower.update(viewer)
    assert [len(s.splats) for s in viewer.scenes] == [n0, len(mapper.map)] and len(mapper.map) < n0
    np.testing.assert_allclose(viewer.scenes[1].splats.centers, mapper.map.means.detach().numpy(), atol=1e-6)
    assert not list(tmp_path.glob("*.tmp"))  # written through a temporary file, renamed
