"""'warpsplat import --format kitti' on KITTI odometry folders written here from the tiny traverse: the
frames, poses, intrinsics and baseline come back, the result maps (and, without ground truth, says why
it cannot be scored), and damaged folders are refused in one line with nothing left behind."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest
from import_sources import (FAST_MAP, STAMP0, assert_gives_back, assert_nothing_left, assert_refused, run_import,
                            write_kitti)

from warpsplat.cli import main
from warpsplat.dataset import TraverseDataset


@pytest.fixture(scope="module")
def kitti(tiny_frames, tmp_path_factory):
    return write_kitti(tiny_frames, tmp_path_factory.mktemp("kitti") / "sequences" / "07")


@pytest.fixture(scope="module")
def imported(kitti, tmp_path_factory):
    out = tmp_path_factory.mktemp("kitti_out") / "data"
    assert run_import(kitti, out, "kitti") == 0
    return out


def test_import_gives_back_the_frames_poses_and_camera(imported, tiny_frames):
    ds = assert_gives_back(imported, tiny_frames, stamp_origin=STAMP0)
    assert ds.meta["source"]["format"] == "kitti" and ds.meta["source"]["cameras"] == ["image_2", "image_3"]
    assert ds.frame_folders == ("left", "right")


def test_poses_of_camera_0_become_the_left_camera_in_a_z_up_world(kitti, tmp_path):
    """Known answer: camera 0 at KITTI's origin, then 5 m forward (KITTI z); camera 2 sits 0.06 m to its
    left (P2[0, 3] = 0.06 fx). Ours: looking north, image down = world down, 0.06 m west, then 5 m north."""
    src = tmp_path / "seq"
    shutil.copytree(kitti, src)
    for name in ("image_2", "image_3"):
        for p in sorted((src / name).iterdir())[2:]:
            p.unlink()
    (src / "times.txt").unlink()
    (src / "poses.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1 5\n")
    assert run_import(src, tmp_path / "out", "kitti") == 0
    ds = TraverseDataset(tmp_path / "out")
    R = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], dtype=np.float32)  # columns: right=east, down=-z, forward=north
    for i, north in enumerate((0.0, 5.0)):
        np.testing.assert_allclose(ds.c2w[i, :3, :3].numpy(), R, atol=1e-7)
        np.testing.assert_allclose(ds.c2w[i, :3, 3].numpy(), [-0.06, north, 0.0], atol=1e-6)
    np.testing.assert_allclose(ds.timestamps.numpy(), [0.0, 0.1])  # no times.txt: KITTI's 10 Hz


def test_the_import_maps_with_stereo_depth_and_refuses_what_it_lacks(imported, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["map", str(imported), "--out", str(run), "--depth", "sgbm", "--semantics", "manet",
                 "--holdout-every", "2", *FAST_MAP]) == 0
    assert (run / "map.ply").is_file() and (run / "renders" / "final_holdout_views.png").is_file()
    capsys.readouterr()
    assert_refused(capsys, main(["map", str(imported), "--out", str(tmp_path / "r2"), "--depth", "gt", *FAST_MAP]),
                   "--depth gt", "no ground-truth depth", "--depth sgbm")
    assert not (tmp_path / "r2").exists()
    assert_refused(capsys, main(["map", str(imported), "--out", str(tmp_path / "r2"), "--depth", "sgbm",
                                 "--semantics", "gt", *FAST_MAP]), "--semantics gt", "no ground-truth labels")
    assert_refused(capsys, main(["eval", str(run)]), str(imported), "no scene ground truth", "imported")
    from warpsplat.viewer.scene import load_run_scene

    scene = load_run_scene(run)  # what 'warpsplat view RUN' shows: the map and the data set's camera path
    np.testing.assert_allclose(scene.path, TraverseDataset(imported).c2w[:, :3, 3].double().numpy())
    assert "ground truth" not in scene.layers
    dem = tmp_path / "dem"
    assert main(["export", str(run), "--dem", str(dem), "--cell-size", "0.25", "--device", "cpu"]) == 0
    assert (dem / "elevation.npy").is_file()


def _damaged(kitti, tmp_path):
    src = tmp_path / "src"
    shutil.copytree(kitti, src)
    return src


def test_a_missing_calibration_line_is_named(kitti, tmp_path, capsys):
    src = _damaged(kitti, tmp_path)
    lines = (src / "calib.txt").read_text().splitlines()
    (src / "calib.txt").write_text("\n".join(l for l in lines if not l.startswith("P3")) + "\n")
    assert_refused(capsys, run_import(src, tmp_path / "out", "kitti"), "calib.txt", "missing line 'P3:'")
    assert_nothing_left(tmp_path / "out")


def test_unsorted_times_are_refused(kitti, tmp_path, capsys):
    src = _damaged(kitti, tmp_path)
    times = (src / "times.txt").read_text().split()
    times[1], times[2] = times[2], times[1]
    (src / "times.txt").write_text("\n".join(times) + "\n")
    assert_refused(capsys, run_import(src, tmp_path / "out", "kitti"), "times.txt", "not sorted")
    assert_nothing_left(tmp_path / "out")


def test_a_non_rigid_pose_names_its_line(kitti, tmp_path, capsys):
    src = _damaged(kitti, tmp_path)
    lines = (src / "poses.txt").read_text().splitlines()
    lines[2] = " ".join(str(2 * float(v)) for v in lines[2].split())  # scaled rotation
    (src / "poses.txt").write_text("\n".join(lines) + "\n")
    assert_refused(capsys, run_import(src, tmp_path / "out", "kitti"), "poses.txt:3", "not a rigid transform")
    assert_nothing_left(tmp_path / "out")


def test_cameras_of_two_sizes_are_refused_without_a_half_written_data_set(kitti, tmp_path, capsys):
    src = _damaged(kitti, tmp_path)
    right = src / "image_3" / "000003.png"
    cv2.imwrite(str(right), cv2.resize(cv2.imread(str(right)), (32, 24)))
    assert_refused(capsys, run_import(src, tmp_path / "out", "kitti"), str(right), "(24, 32, 3)", "one size")
    assert_nothing_left(tmp_path / "out")


def test_a_full_out_folder_is_refused_unless_overwrite(imported, kitti, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert_refused(capsys, run_import(kitti, out, "kitti"), "--out", "not empty", "--overwrite")
    assert run_import(kitti, out, "kitti", "--overwrite", "--every", "2") == 0
    assert len(TraverseDataset(out)) == 3 and (out / "notes.txt").read_text() == "mine"
    assert_refused(capsys, run_import(kitti, tmp_path / "o2", "kitti", "--left", "/cam"), "--left",
                   "--format rosbag")
