"""The error breakdown (warpsplat.eval.breakdown) against a plain per-point, per-view loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree

from warpsplat.eval.breakdown import UNSEEN, breakdown_table, error_breakdown, ground_truth_visibility, visibility
from warpsplat.eval.surface_metrics import PointChunks

W, H, F = 40, 30, 30.0
K = np.array([[F, 0, W / 2], [0, F, H / 2], [0, 0, 1.0]])
MAX_DEPTH = 8.0
TOL = 0.03
# the breakdown's nearest distances: scipy's k-d tree in float64 on a CPU machine, Warp's hash grid in
# float32 where CUDA is present (surface_metrics.nearest_index "auto"; float32 rounds ~6e-8 relative)
DISTANCE_REL = 1e-6 if torch.cuda.is_available() else 1e-9


def plane_z(x, y):
    """A tilted wall in front of the cameras (they look along +z): z = 4 + 0.5 y."""
    return 4.0 + 0.5 * np.asarray(y)


def cameras():
    c2w = np.tile(np.eye(4), (3, 1, 1))
    c2w[:, 0, 3] = [-1.0, 0.0, 1.5]
    depths = np.empty((3, H, W), np.float32)
    for f in range(3):  # ray (x', y', 1) t meets the wall where t = 4 + 0.5 y' t
        yp = (np.arange(H) + 0.5 - K[1, 2]) / K[1, 1]
        depths[f] = (4.0 / (1.0 - 0.5 * yp))[:, None]
    return c2w, depths


def loop_visibility(points, c2w, depths):
    views, near = [], []
    for p in points:
        n, best = 0, math.inf
        for f in range(len(c2w)):
            x, y, z = (np.linalg.inv(c2w[f]) @ np.append(p, 1.0))[:3]
            if not (0.01 < z <= MAX_DEPTH):
                continue
            u, v = math.floor(K[0, 0] * x / z + K[0, 2]), math.floor(K[1, 1] * y / z + K[1, 2])
            if 0 <= u < W and 0 <= v < H and z <= depths[f, v, u] * (1 + TOL):
                n, best = n + 1, min(best, z)
        views.append(n)
        near.append(best)
    return np.array(views), np.array(near)


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(0)
    gx, gy = np.meshgrid(np.arange(-4.0, 4.0, 0.05), np.arange(-5.0, 3.0, 0.05))
    gt = np.stack([gx.ravel(), gy.ravel(), plane_z(gx, gy).ravel()], -1)
    gt_cls = (gt[:, 0] > 0).astype(np.int64)  # two classes, left and right
    pick = rng.choice(len(gt), 3000, replace=False)
    rec = gt[pick] + rng.normal(0, 1, (3000, 3)) * 0.01 * gt[pick, 2:3]  # error grows with range
    rec = np.concatenate([rec, [[0.0, 0.0, -3.0], [50.0, 0.0, 5.0]]])  # two points no camera sees
    return rec, gt, gt_cls


def test_visibility_counts_the_views_that_see_a_point_and_the_nearest_range(scene):
    rec, _, _ = scene
    c2w, depths = cameras()
    probe = np.array([[0.0, 0.0, 3.0], [0.0, 0.0, 4.0], [0.0, 0.0, 5.0], [0.0, 0.0, -1.0], [9.0, 0.0, 4.0]])
    views, near = visibility(probe, c2w, K, depths, MAX_DEPTH, TOL)
    # in front of the wall: all three; on it: all three; behind it (5 > 4 * 1.03): none; behind the
    # cameras: none; far to the right: out of every image (|x| / z > W / 2 / F for each camera)
    np.testing.assert_array_equal(views, [3, 3, 0, 0, 0])
    np.testing.assert_allclose(near[:2], [3.0, 4.0])
    assert np.isinf(near[2:]).all()
    want_v, want_n = loop_visibility(rec, c2w, depths)
    got_v, got_n = visibility(rec, c2w, K, depths, MAX_DEPTH, TOL)
    np.testing.assert_array_equal(got_v, want_v)
    np.testing.assert_allclose(got_n, want_n)
    assert set(want_v) >= {0, 1, 2, 3}  # every count occurs


def _loop_rows(xyz, d, bins, names):
    rows = {}
    for name in names:
        sel = [k for k in range(len(xyz)) if bins[k] == name]
        if sel:
            rows[name] = (len(sel), np.mean(d[sel]), np.mean(d[sel] < 0.05))
    return rows


def test_breakdown_equals_a_loop_over_points_and_views(scene):
    rec, gt, gt_cls = scene
    c2w, depths = cameras()
    edges, view_edges = (0.0, 3.8, 4.6), (1, 2, 3)  # the cameras see the wall 3.2-5.3 m away
    out = error_breakdown(rec, PointChunks.from_array(gt, gt_cls.astype(np.uint8), chunk_points=5000), c2w, K,
                          depths, MAX_DEPTH, 0.05, edges, view_edges, ("left", "right"))
    d_rec = cKDTree(gt).query(rec)[0]
    d_gt = cKDTree(rec).query(gt)[0]
    cls_rec = gt_cls[cKDTree(gt).query(rec)[1]]

    def range_bin(v, z):
        return UNSEEN if v == 0 else ("0-3.8 m" if z < 3.8 else "3.8-4.6 m" if z < 4.6 else ">= 4.6 m")

    def view_bin(v):
        return UNSEEN if v == 0 else {1: "1-2", 2: "2-3"}.get(v, ">= 3")

    for side, xyz, d in (("rec", rec, d_rec), ("gt", gt, d_gt)):
        v, z = loop_visibility(xyz, c2w, depths)
        for key, bins, names in (("range", [range_bin(a, b) for a, b in zip(v, z)], ["0-3.8 m", "3.8-4.6 m", ">= 4.6 m", UNSEEN]),
                                 ("views", [view_bin(a) for a in v], ["1-2", "2-3", ">= 3", UNSEEN]),
                                 ("class", [("left", "right")[c] for c in (cls_rec if side == "rec" else gt_cls)],
                                  ["left", "right"])):
            want = _loop_rows(xyz, d, bins, names)
            got = {r["bin"]: r for r in out[key]}
            assert {b for b, r in got.items() if r[f"n_{side}"]} == set(want), (side, key)
            for name, (n, mean_d, hit) in want.items():
                r = got[name]
                assert r[f"n_{side}"] == n
                first, second = ("accuracy", "precision") if side == "rec" else ("completeness", "recall")
                assert r[first] == pytest.approx(mean_d, rel=DISTANCE_REL)
                assert r[second] == pytest.approx(hit, rel=1e-9)
    ranges = {r["bin"]: r for r in out["range"]}
    assert all(ranges[b]["n_rec"] > 100 for b in ("0-3.8 m", "3.8-4.6 m", ">= 4.6 m"))
    assert ranges["0-3.8 m"]["accuracy"] < ranges[">= 4.6 m"]["accuracy"]  # the noise grows with range
    assert (visibility(rec[-2:], c2w, K, depths, MAX_DEPTH)[0] == 0).all() and ranges[UNSEEN]["n_rec"] >= 2
    table = breakdown_table(out, "range", {"3DGS": out, "point cloud": out})
    assert table.count("\n") == 1 + len(out["range"]) and "3DGS Acc. [cm]" in table


def test_breakdown_rejects_an_empty_map_and_unlabelled_ground_truth(scene):
    _, gt, gt_cls = scene
    c2w, depths = cameras()
    with pytest.raises(ValueError, match="rec_xyz"):
        error_breakdown(np.zeros((0, 3)), PointChunks.from_array(gt, gt_cls.astype(np.uint8)), c2w, K, depths, 8.0)
    with pytest.raises(ValueError, match="classes"):
        error_breakdown(gt[:10], PointChunks.from_array(gt), c2w, K, depths, 8.0)
    with pytest.raises(ValueError, match="depths"):
        visibility(gt[:10], c2w, K, depths[:2], 8.0)


def test_the_samples_views_computed_once_give_the_same_breakdown(scene, device):
    """A run scores both maps against one ground truth: its samples' views, computed once
    (ground_truth_visibility, on the run's device, from depths already there) and passed to each
    error_breakdown, give what each would compute itself."""
    rec, gt, gt_cls = scene
    c2w, depths = cameras()
    chunks = PointChunks.from_array(gt, gt_cls.astype(np.uint8), chunk_points=700)  # several chunks
    views_on_device = torch.from_numpy(depths).to(device)
    seen = ground_truth_visibility(chunks, c2w, K, views_on_device, MAX_DEPTH)
    want_v, want_n = loop_visibility(gt, c2w, depths)
    np.testing.assert_array_equal(np.concatenate([v for v, _ in seen]), want_v)
    np.testing.assert_allclose(np.concatenate([z for _, z in seen]), want_n)
    alone = error_breakdown(rec, chunks, c2w, K, depths, MAX_DEPTH)
    shared = error_breakdown(rec, chunks, c2w, K, views_on_device, MAX_DEPTH, gt_seen=seen)
    assert shared == alone
    with pytest.raises(ValueError):  # views of another ground truth (fewer chunks) do not pass silently
        error_breakdown(rec, chunks, c2w, K, depths, MAX_DEPTH, gt_seen=seen[:-1])
