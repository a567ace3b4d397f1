"""The data set reader against folders written here by hand in the documented layout (docs/dataset.md):
it returns what was written and rejects every kind of bad file with a message naming it."""

from __future__ import annotations

import json
import re

import cv2
import numpy as np
import pytest
import torch

from warpsplat.camera import look_at
from warpsplat.constants import CLASS_NAMES
from warpsplat.dataset import DatasetError, SpiralsDataset, TraverseDataset
from warpsplat.ply import write_ply

W, H, N = 16, 12, 3
K = [[20.0, 0.0, 8.0], [0.0, 20.0, 6.0], [0.0, 0.0, 1.0]]


def write_sequence(root, rng, ground_truth=True):
    """A valid sequence folder with random content; returns what it wrote."""
    for folder in ("left", "right", "depth", "labels"):
        (root / folder).mkdir(parents=True)
    written = {"left": [], "right": [], "depth": [], "labels": []}
    frames = []
    for i in range(N):
        for side in ("left", "right"):
            rgb = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
            cv2.imwrite(str(root / f"{side}/{i:06d}.png"), rgb[..., ::-1])
            written[side].append(rgb)
        depth = rng.uniform(0.5, 30.0, (H, W)).astype(np.float32)
        depth[0, :3] = np.inf
        np.save(root / f"depth/{i:06d}.npy", depth)
        labels = rng.integers(0, len(CLASS_NAMES), (H, W), dtype=np.uint8)
        cv2.imwrite(str(root / f"labels/{i:06d}.png"), labels)
        written["depth"].append(depth)
        written["labels"].append(labels)
        c2w = look_at(rng.normal(size=3), rng.normal(size=3) + [0, 5, 0], dtype=torch.float64).numpy()
        frames.append({"index": i, "timestamp": 0.5 * i, "c2w": c2w.tolist()})
    (root / "poses.json").write_text(json.dumps({"frames": frames}))
    meta = {"format": "warpsplat-sequence", "version": 1, "kind": "traverse", "image": {"width": W, "height": H},
            "K": K, "baseline": 0.3, "num_frames": N, "class_names": list(CLASS_NAMES)}
    if ground_truth:
        pts = rng.normal(size=(50, 3)).astype(np.float32)
        write_ply(root / "gt_points.ply", {"x": pts[:, 0], "y": pts[:, 1], "z": pts[:, 2],
                                           "label": rng.integers(0, 6, 50).astype(np.uint8)})
        dem = rng.normal(size=(5, 7)).astype(np.float32)
        np.save(root / "gt_dem.npy", dem)
        np.save(root / "prior_dem.npy", dem[::2, ::2].copy())
        meta["gt_points"] = {"file": "gt_points.ply"}
        meta["gt_dem"] = {"file": "gt_dem.npy", "x0": -1.0, "y0": 2.0, "spacing": 0.5, "shape": [5, 7]}
        meta["prior_dem"] = {"file": "prior_dem.npy", "x0": -1.0, "y0": 2.0, "spacing": 1.0, "shape": [3, 4]}
        written.update(points=pts, dem=dem)
    (root / "meta.json").write_text(json.dumps(meta))
    written["frames"] = frames
    return written


@pytest.fixture
def folder(tmp_path):
    root = tmp_path / "seq"
    return root, write_sequence(root, np.random.default_rng(0))


def test_reader_returns_what_was_written(folder):
    root, w = folder
    ds = TraverseDataset(root).validate()
    assert len(ds) == N and ds.kind == "traverse" and ds.has_ground_truth
    for i in range(N):
        f = ds[i]
        np.testing.assert_array_equal(f.rgb.numpy(), w["left"][i])
        np.testing.assert_array_equal(f.right.numpy(), w["right"][i])
        np.testing.assert_array_equal(f.depth.numpy(), w["depth"][i])
        np.testing.assert_array_equal(f.labels.numpy(), w["labels"][i])
        np.testing.assert_allclose(f.c2w.numpy(), np.asarray(w["frames"][i]["c2w"]), atol=1e-6)
        np.testing.assert_allclose(f.K.numpy(), K)
        assert f.timestamp == 0.5 * i and f.baseline == 0.3 and f.index == i
    assert [f.index for f in ds[1:]] == [1, 2] and ds[-1].index == N - 1
    pts, cls = ds.gt_points()
    np.testing.assert_array_equal(pts.numpy(), w["points"])
    dem = ds.gt_dem()
    np.testing.assert_array_equal(dem.heights.numpy(), w["dem"])
    assert (dem.x0, dem.y0, dem.spacing, dem.shape) == (-1.0, 2.0, 0.5, (5, 7))
    assert ds.prior_dem().shape == (3, 4)
    with pytest.raises(IndexError):
        ds[N]
    with pytest.raises(TypeError, match="index"):
        ds["0"]


def expect_error(root, pattern, what, read=lambda ds: ds.validate()):
    with pytest.raises(DatasetError) as exc:
        read(TraverseDataset(root))
    message = str(exc.value)
    assert pattern in message and re.search(what, message), message


def test_missing_frame_file_is_named_at_open(folder):
    root, _ = folder
    (root / "right/000001.png").unlink()
    expect_error(root, "right/000001.png", "missing file")


def test_wrong_shapes_and_dtypes_are_named(folder):
    root, _ = folder
    np.save(root / "depth/000002.npy", np.ones((H, W + 1), np.float32))
    expect_error(root, "depth/000002.npy", r"shape \(12, 17\)")
    np.save(root / "depth/000002.npy", np.ones((H, W), np.float64))
    expect_error(root, "depth/000002.npy", "float32")
    np.save(root / "depth/000002.npy", np.full((H, W), -1.0, np.float32))
    expect_error(root, "depth/000002.npy", "negative")
    np.save(root / "depth/000002.npy", np.ones((H, W), np.float32))
    cv2.imwrite(str(root / "left/000001.png"), np.zeros((H, W - 2, 3), np.uint8))
    expect_error(root, "left/000001.png", "shape")
    cv2.imwrite(str(root / "left/000001.png"), np.zeros((H, W, 3), np.uint8))
    cv2.imwrite(str(root / "labels/000000.png"), np.full((H, W), 9, np.uint8))
    expect_error(root, "labels/000000.png", "class ids")
    cv2.imwrite(str(root / "labels/000000.png"), np.zeros((H, W, 3), np.uint8))
    expect_error(root, "labels/000000.png", "shape")


def test_corrupted_files_are_named(folder):
    root, _ = folder
    data = (root / "left/000000.png").read_bytes()
    (root / "left/000000.png").write_bytes(data[:20] + b"\x00" * 40)
    expect_error(root, "left/000000.png", "cannot be decoded")
    (root / "left/000000.png").write_bytes(data)
    (root / "depth/000001.npy").write_bytes(b"not an array")
    expect_error(root, "depth/000001.npy", "cannot be read")


def test_bad_meta_and_poses_are_named(folder):
    root, w = folder
    meta = json.loads((root / "meta.json").read_text())
    (root / "meta.json").write_text("{ nope")
    expect_error(root, "meta.json", "not valid JSON", read=lambda ds: ds)
    for key, value, what in (("version", 99, "version 99"), ("K", [[1, 2], [3, 4]], "K must be"),
                             ("class_names", ["a"], "class_names"), ("num_frames", 5, "has 3 frames")):
        (root / "meta.json").write_text(json.dumps({**meta, key: value}))
        with pytest.raises(DatasetError) as exc:
            TraverseDataset(root)
        assert re.search(what, str(exc.value)) and ("meta.json" in str(exc.value) or "poses.json" in str(exc.value))
    broken = {k: v for k, v in meta.items() if k != "baseline"}
    (root / "meta.json").write_text(json.dumps(broken))
    expect_error(root, "meta.json", "baseline", read=lambda ds: ds)
    (root / "meta.json").write_text(json.dumps(meta))
    frames = [dict(f) for f in w["frames"]]
    frames[1]["c2w"] = (2 * np.eye(4)).tolist()
    (root / "poses.json").write_text(json.dumps({"frames": frames}))
    expect_error(root, "poses.json", "frame 1.*not a rigid transform", read=lambda ds: ds)
    (root / "poses.json").unlink()
    expect_error(root, "poses.json", "missing file", read=lambda ds: ds)


def test_bad_ground_truth_files_are_named(folder):
    root, _ = folder
    write_ply(root / "gt_points.ply", {"x": np.zeros(3, np.float32), "y": np.zeros(3, np.float32)})
    expect_error(root, "gt_points.ply", "column 'z'", read=lambda ds: ds.gt_points())
    np.save(root / "gt_dem.npy", np.zeros((4, 7), np.float32))
    expect_error(root, "gt_dem.npy", "shape", read=lambda ds: ds.gt_dem())
    meta = json.loads((root / "meta.json").read_text())
    meta["prior_dem"]["spacing"] = 0.0
    (root / "meta.json").write_text(json.dumps(meta))
    expect_error(root, "meta.json", "'prior_dem'.*spacing", read=lambda ds: ds.prior_dem())
    (root / "prior_dem.npy").unlink()
    expect_error(root, "prior_dem.npy", "missing file", read=lambda ds: ds.prior_dem())


def test_sequences_without_ground_truth_say_so(tmp_path):
    root = tmp_path / "scene"
    write_sequence(root, np.random.default_rng(1), ground_truth=False)
    ds = TraverseDataset(root).validate()
    assert not ds.has_ground_truth
    with pytest.raises(DatasetError, match="no 'gt_dem'"):
        ds.gt_dem()


def test_a_data_set_may_lack_the_frame_folders_meta_json_leaves_out(tmp_path):
    """An imported recording: left images only, or with right or depth; absent parts read as None, and
    asking for one names meta.json."""
    import shutil

    root = tmp_path / "seq"
    w = write_sequence(root, np.random.default_rng(1), ground_truth=False)
    for folder in ("right", "labels"):
        shutil.rmtree(root / folder)
    meta = json.loads((root / "meta.json").read_text())
    del meta["baseline"]  # no right camera: no baseline needed
    (root / "meta.json").write_text(json.dumps({**meta, "frame_folders": ["left", "depth"]}))
    ds = TraverseDataset(root).validate()
    f = ds[1]
    assert f.right is None and f.labels is None and f.baseline is None
    np.testing.assert_array_equal(f.depth.numpy(), w["depth"][1])
    assert ds.has("depth") and not ds.has("right") and not ds.has("labels")
    with pytest.raises(DatasetError, match=r"meta\.json: this data set has no 'labels' frames \(frame_folders: "
                                           r"left, depth\)"):
        ds.labels(0)
    (root / "meta.json").write_text(json.dumps({**meta, "frame_folders": ["left", "right"]}))
    expect_error(root, "meta.json", "missing key 'baseline'", read=lambda ds: ds)  # a right camera needs one
    (root / "meta.json").write_text(json.dumps({**meta, "baseline": 0.3, "frame_folders": ["left", "right"]}))
    expect_error(root, "right/000000.png", "missing file", read=lambda ds: ds)
    (root / "meta.json").write_text(json.dumps({**meta, "frame_folders": ["depth"]}))
    expect_error(root, "meta.json", "'frame_folders' must list 'left'", read=lambda ds: ds)


def test_spirals_split_reads_its_scenes_in_turn(tmp_path):
    rng = np.random.default_rng(3)
    for name in ("train/scene_000", "train/scene_001", "val/scene_002"):
        write_sequence(tmp_path / name, rng, ground_truth=False)
    (tmp_path / "meta.json").write_text(json.dumps({
        "format": "warpsplat-spirals", "version": 1,
        "splits": {"train": ["train/scene_000", "train/scene_001"], "val": ["val/scene_002"], "test": []}}))
    train = SpiralsDataset(tmp_path, "train")
    assert len(train) == 2 * N and len(SpiralsDataset(tmp_path, "test")) == 0
    assert train.locate(N + 1) == (1, 1)
    np.testing.assert_array_equal(train[N + 1].rgb.numpy(), train.sequences[1][1].rgb.numpy())
    assert [f.index for f in train[N - 1:N + 1]] == [N - 1, 0]  # a slice across the scene boundary
    np.testing.assert_array_equal(train[-1].rgb.numpy(), train.sequences[1][N - 1].rgb.numpy())
    with pytest.raises(IndexError):
        train[2 * N]
    with pytest.raises(TypeError, match="index"):
        train["0"]
    (tmp_path / "val/scene_002/labels/000000.png").unlink()
    with pytest.raises(DatasetError, match="labels/000000.png"):
        SpiralsDataset(tmp_path, "val")
