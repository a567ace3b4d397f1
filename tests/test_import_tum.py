"""'warpsplat import --format tum' on TUM RGB-D folders written here from the tiny traverse: colour,
depth (16-bit PNG / 5000) and ground truth associated by nearest stamps come back as they went in, the
result maps with its own depth, and bad folders or options are refused in one line."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from import_sources import (FAST_MAP, assert_gives_back, assert_nothing_left, assert_refused, depth_png,
                            rectified_reference, run_import, write_tum)

from warpsplat.camera import intrinsics_from_opencv
from warpsplat.cli import main
from warpsplat.constants import TUM_CAMERAS
from warpsplat.dataset import TraverseDataset


def camera_options(tiny):
    fx, fy, cx, cy = tiny.K_opencv()[[0, 1, 0, 1], [0, 1, 2, 2]]
    return ["--fx", fx, "--fy", fy, "--cx", cx, "--cy", cy]


@pytest.fixture(scope="module")
def tum(tiny_frames, tmp_path_factory):
    return write_tum(tiny_frames, tmp_path_factory.mktemp("tum") / "rgbd_dataset_freiburg1_tiny")


@pytest.fixture(scope="module")
def imported(tum, tiny_frames, tmp_path_factory):
    out = tmp_path_factory.mktemp("tum_out") / "data"
    assert run_import(tum, out, "tum", *camera_options(tiny_frames)) == 0
    return out


def test_import_gives_back_colour_depth_and_poses(imported, tiny_frames):
    depth = [depth_png(d).astype(np.float32) / np.float32(5000) for d in tiny_frames.depth]
    ds = assert_gives_back(imported, tiny_frames, stereo=False, depth=depth)
    assert ds.frame_folders == ("left", "depth") and ds.baseline is None
    sky = ~np.isfinite(tiny_frames.depth[0])
    assert sky.any() and (ds.depth(0).numpy()[sky] == 0).all()  # no value: 0, never invented
    assert ds.meta["source"]["frames_associated"] == len(tiny_frames.left)


def test_frames_without_depth_or_ground_truth_within_the_bound_are_left_out(tum, tiny_frames, tmp_path):
    src = tmp_path / "src"
    shutil.copytree(tum, src)
    lines = (src / "depth.txt").read_text().splitlines()
    t, name = lines[3].split()  # frame 2's depth 0.004 s late -> 0.05 s late: beyond --max-time-diff 0.02
    lines[3] = f"{float(t) + 0.046:.6f} {name}"
    (src / "depth.txt").write_text("\n".join(lines) + "\n")
    assert run_import(src, tmp_path / "out", "tum", *camera_options(tiny_frames)) == 0
    assert_gives_back(tmp_path / "out", tiny_frames, frames=[0, 1, 3, 4], stereo=False)
    assert run_import(src, tmp_path / "out2", "tum", *camera_options(tiny_frames), "--max-time-diff", "0.1") == 0
    assert len(TraverseDataset(tmp_path / "out2")) == 5


def test_the_import_maps_with_its_depth_and_refuses_stereo(imported, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["map", str(imported), "--out", str(run), "--depth", "gt", "--semantics", "manet", *FAST_MAP]) == 0
    assert (run / "map.ply").is_file() and (run / "renders" / "final_novel_views.png").is_file()
    capsys.readouterr()
    assert_refused(capsys, main(["map", str(imported), "--out", str(tmp_path / "r2"), "--depth", "sgbm", *FAST_MAP]),
                   "--depth sgbm", "no right camera")


def test_a_camera_preset_gives_its_published_intrinsics(tum, tmp_path):
    assert run_import(tum, tmp_path / "out", "tum", "--tum-camera", "fr3", "--max-frames", "2") == 0
    ds = TraverseDataset(tmp_path / "out")
    (fx, fy, cx, cy), _ = TUM_CAMERAS["fr3"]
    K = intrinsics_from_opencv([[fx, 0, cx], [0, fy, cy], [0, 0, 1]]).numpy()
    np.testing.assert_allclose(np.asarray(ds.meta["K"]), K)
    assert len(ds) == 2 and np.isclose(K[0, 2], 320.6)


def test_a_camera_with_distortion_is_undistorted_colour_bilinear_depth_nearest(tum, tiny_frames, tmp_path):
    D = [0.06, -0.03, 0.002, 0.001, 0.0]
    assert run_import(tum, tmp_path / "out", "tum", *camera_options(tiny_frames), "--distortion",
                      ",".join(map(str, D))) == 0
    ds = TraverseDataset(tmp_path / "out")
    assert ds.meta["source"]["undistorted"]
    K = tiny_frames.K_opencv()
    expected, inside = rectified_reference(tiny_frames.left[1].astype(np.float64), K, np.array(D), np.eye(3), K)
    got = ds.rgb(1).numpy().astype(np.float64)
    diff = np.abs(got - expected)[inside]
    assert inside.mean() > 0.8 and diff.mean() < 0.5 and diff.max() <= 2.0
    assert np.abs(got - tiny_frames.left[1])[inside].mean() > 4 * diff.mean()
    raw = depth_png(tiny_frames.depth[1]).astype(np.float32) / np.float32(5000)
    assert set(np.unique(ds.depth(1).numpy())) <= set(np.unique(raw)) | {0.0}  # nearest: no blended depth


def test_missing_intrinsics_unsorted_stamps_and_bad_poses_are_named(tum, tiny_frames, tmp_path, capsys):
    assert_refused(capsys, run_import(tum, tmp_path / "out", "tum"), "--tum-camera", "--fx")
    src = tmp_path / "src"
    shutil.copytree(tum, src)
    lines = (src / "rgb.txt").read_text().splitlines()
    lines[3], lines[4] = lines[4], lines[3]
    (src / "rgb.txt").write_text("\n".join(lines) + "\n")
    assert_refused(capsys, run_import(src, tmp_path / "out", "tum", *camera_options(tiny_frames)),
                   f"{src / 'rgb.txt'}:5", "not sorted")
    shutil.copy(tum / "rgb.txt", src / "rgb.txt")
    gt = (src / "groundtruth.txt").read_text().splitlines()
    words = gt[2].split()
    gt[2] = " ".join(words[:4] + ["0.1", "0.1", "0.1", "0.1"])  # quaternion of norm 0.2
    (src / "groundtruth.txt").write_text("\n".join(gt) + "\n")
    assert_refused(capsys, run_import(src, tmp_path / "out", "tum", *camera_options(tiny_frames)),
                   "groundtruth.txt", "not a rigid pose")
    assert_nothing_left(tmp_path / "out")
