"""Surface metrics and the LAC map score against brute-force numpy/scipy, and known shifted-copy cases
(the Dem's own sampling is tested in test_dem.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial.distance import cdist

from warpsplat.constants import CLASS_NAMES
from warpsplat.dem import Dem
from warpsplat.eval.surface_metrics import lac_map_score, nearest_distances, surface_scores

from test_dem import random_dem, reference_heights


def plane_cloud(rng, n, z=0.2, size=1.0):
    """Points on the horizontal plane z = ``z`` over [0, size]^2."""
    return np.column_stack([rng.uniform(0, size, (n, 2)), np.full(n, z)])


def test_brute_force_distances_fscore_and_per_class():
    rng = np.random.default_rng(1)
    gt = rng.uniform(0, 0.5, (300, 3))
    cls = rng.integers(0, 3, 300)
    cls[cls == 1] = 5  # classes 0, 2 and 5 (lander) present
    rec = gt[rng.choice(300, 150)] + rng.normal(0, 0.03, (150, 3))
    t = 0.04
    report = surface_scores(torch.from_numpy(rec), gt, cls, threshold=t, backend="kdtree")  # float64 on any host
    D = cdist(rec, gt)  # [N, M]
    d_rec, d_gt, nn = D.min(axis=1), D.min(axis=0), D.argmin(axis=1)
    P, R = np.mean(d_rec < t), np.mean(d_gt < t)
    o = report.overall
    assert o.accuracy == pytest.approx(d_rec.mean(), rel=1e-12)
    assert o.completeness == pytest.approx(d_gt.mean(), rel=1e-12)
    assert (o.precision, o.recall) == (pytest.approx(P), pytest.approx(R))
    assert o.fscore == pytest.approx(2 * P * R / (P + R))
    assert 0.2 < P < 0.95 and 0.2 < R < 0.95  # both sides of the threshold are exercised
    assert math.isnan(o.height_error) and o.n_height == 0  # no DEM given
    assert set(report.per_class) == {CLASS_NAMES[0], CLASS_NAMES[2], CLASS_NAMES[5]}
    for c in (0, 2, 5):
        s = report.per_class[CLASS_NAMES[c]]
        on_rec, on_gt = cls[nn] == c, cls == c
        assert s.accuracy == pytest.approx(d_rec[on_rec].mean(), rel=1e-12)
        assert s.completeness == pytest.approx(d_gt[on_gt].mean(), rel=1e-12)
        assert s.precision == pytest.approx(np.mean(d_rec[on_rec] < t))
        assert s.recall == pytest.approx(np.mean(d_gt[on_gt] < t))
        assert (s.n_rec, s.n_gt) == (on_rec.sum(), on_gt.sum())


def test_height_error_against_brute_force():
    rng = np.random.default_rng(2)
    dem = random_dem(rng)
    xmin, ymin, xmax, ymax = dem.extent
    rec = np.column_stack([rng.uniform(xmin - 0.1, xmax, 200), rng.uniform(ymin, ymax + 0.1, 200), rng.normal(0, 0.1, 200)])
    gt = rng.uniform(-0.2, 0.2, (50, 3))
    o = surface_scores(rec, gt, dem=dem).overall
    ref = np.abs(rec[:, 2] - reference_heights(dem, rec))
    assert o.n_height == np.isfinite(ref).sum() < 200
    assert o.height_error == pytest.approx(np.nanmean(ref), rel=1e-12)


def test_identical_clouds_score_perfectly():
    rng = np.random.default_rng(3)
    gt = plane_cloud(rng, 400)
    dem = Dem(np.full((5, 5), 0.2), 0.0, 0.0, 0.25)
    o = surface_scores(gt.copy(), gt, dem=dem).overall
    assert (o.accuracy, o.completeness, o.height_error) == (0.0, 0.0, pytest.approx(0.0, abs=1e-15))
    assert (o.precision, o.recall, o.fscore) == (1.0, 1.0, 1.0)


def test_copy_shifted_3cm_up():
    rng = np.random.default_rng(4)
    gt = plane_cloud(rng, 400)
    dem = Dem(np.full((5, 5), 0.2), 0.0, 0.0, 0.25)
    rec = gt + [0.0, 0.0, 0.03]
    at5 = surface_scores(rec, gt, dem=dem, threshold=0.05).overall
    assert at5.accuracy == pytest.approx(0.03) and at5.completeness == pytest.approx(0.03)
    assert at5.height_error == pytest.approx(0.03)
    assert at5.precision == 1.0 and at5.recall == 1.0 and at5.fscore == 1.0
    at2 = surface_scores(rec, gt, dem=dem, threshold=0.02).overall
    assert at2.precision == 0.0 and at2.recall == 0.0 and at2.fscore == 0.0


def test_height_error_on_a_tilted_plane_is_exact():
    # bilinear interpolation reproduces a plane, so a 3 cm lift gives exactly 3 cm everywhere
    a, b, c = 0.3, -0.2, 0.1
    ys, xs = np.mgrid[0:6, 0:8] * 0.2
    dem = Dem(a * xs + b * ys + c, 0.0, 0.0, 0.2)
    rng = np.random.default_rng(5)
    xy = rng.uniform(0, 1.0, (300, 2))
    rec = np.column_stack([xy, a * xy[:, 0] + b * xy[:, 1] + c + 0.03])
    o = surface_scores(rec, rec - [0, 0, 0.03], dem=dem).overall
    assert o.height_error == pytest.approx(0.03, abs=1e-12) and o.n_height == 300


def test_per_class_follows_nearest_ground_truth_class():
    rng = np.random.default_rng(6)
    regolith = plane_cloud(rng, 100, z=0.0)
    rock = plane_cloud(rng, 100, z=0.0) + [5.0, 0.0, 0.0]  # far away, never reconstructed
    gt = np.vstack([regolith, rock])
    cls = np.r_[np.zeros(100, int), np.ones(100, int)]
    report = surface_scores(regolith + [0, 0, 0.01], gt, cls)
    reg, rck = report.per_class["regolith"], report.per_class["rock"]
    assert reg.precision == 1.0 and reg.recall == 1.0 and reg.n_rec == 100
    assert rck.n_rec == 0 and math.isnan(rck.precision) and math.isnan(rck.accuracy) and math.isnan(rck.fscore)
    assert rck.recall == 0.0 and rck.completeness > 4.0
    assert report.overall.recall == pytest.approx(0.5)


def test_nearest_distances_handles_empty_sets():
    d, i = nearest_distances(np.ones((3, 3)), np.zeros((0, 3)))
    assert np.isinf(d).all()
    o = surface_scores(np.zeros((0, 3)), np.ones((4, 3))).overall
    assert o.recall == 0.0 and np.isinf(o.completeness) and math.isnan(o.precision)


def brute_force_lac(rec, dem, cell, tol):
    xmin, ymin, xmax, ymax = dem.extent
    ncx, ncy = int(round((xmax - xmin) / cell)), int(round((ymax - ymin) / cell))
    n_cells = n_correct = 0
    for i in range(ncy):
        for j in range(ncx):
            x0, y0 = xmin + j * cell, ymin + i * cell
            h_gt = reference_heights(dem, np.array([[x0 + cell / 2, y0 + cell / 2]]))[0]
            if np.isnan(h_gt):
                continue
            n_cells += 1
            inside = (rec[:, 0] >= x0) & (rec[:, 0] < x0 + cell) & (rec[:, 1] >= y0) & (rec[:, 1] < y0 + cell)
            if inside.any() and abs(rec[inside, 2].mean() - h_gt) < tol:
                n_correct += 1
    return n_correct / n_cells, n_cells


def test_lac_map_score_matches_brute_force():
    rng = np.random.default_rng(7)
    heights = rng.uniform(-0.05, 0.05, (10, 13))
    heights[:3, :4] = np.nan  # a corner outside the ground-truth area
    dem = Dem(heights, 1.0, -2.0, 0.05)  # 0.60 x 0.45 m: 4 x 3 cells of 15 cm
    xmin, ymin, xmax, ymax = dem.extent
    n = 60
    rec = np.column_stack(
        [rng.uniform(xmin - 0.1, xmax + 0.1, n), rng.uniform(ymin - 0.1, ymax + 0.1, n), rng.normal(0, 0.1, n)]
    )
    got = lac_map_score(rec, dem)
    score, n_cells = brute_force_lac(rec, dem, 0.15, 0.05)
    assert got.n_cells == n_cells == 11  # 12 cells, one with a NaN centre height
    assert got.score == pytest.approx(score)
    assert 0 < got.score < 1


def test_lac_map_score_known_cases():
    rng = np.random.default_rng(8)
    dem = Dem(np.full((7, 7), 0.2), 0.0, 0.0, 0.15)  # 0.9 m square: 6 x 6 cells
    dense = plane_cloud(rng, 4000, z=0.2, size=0.9)
    assert lac_map_score(dense + [0, 0, 0.03], dem).score == 1.0
    assert lac_map_score(dense + [0, 0, 0.06], dem).score == 0.0
    west = dense[dense[:, 0] < 0.45]  # the eastern half of the cells has no points: failures
    half = lac_map_score(west, dem)
    assert half.score == 0.5 and half.n_observed == 18 and half.n_cells == 36


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="rec"):
        surface_scores(np.ones((3, 2)), np.ones((3, 3)))
    with pytest.raises(ValueError, match="gt"):
        surface_scores(np.ones((3, 3)), np.array([[0.0, np.nan, 1.0]]))
    with pytest.raises(ValueError, match="gt_classes"):
        surface_scores(np.ones((3, 3)), np.ones((3, 3)), np.array([0, 1]))
    with pytest.raises(ValueError, match="gt_classes"):
        surface_scores(np.ones((3, 3)), np.ones((3, 3)), np.array([0, 1, 9]))
    with pytest.raises(ValueError, match="cell_size"):
        lac_map_score(np.ones((3, 3)), Dem(np.ones((3, 3)), 0, 0, 0.01))
    with pytest.raises(TypeError, match="dem"):
        lac_map_score(np.ones((3, 3)), np.ones((3, 3)))


@pytest.mark.parametrize("backend", ["kdtree", "grid"])
def test_nearest_distances_backends_agree_with_brute_force(backend):
    rng = np.random.default_rng(3)
    points = rng.uniform(-5.0, 5.0, (2000, 3)) * [1.0, 1.0, 0.1]
    query = rng.uniform(-6.0, 6.0, (500, 3)) * [1.0, 1.0, 0.1]
    d, i = nearest_distances(query, points, backend=backend)
    brute = np.linalg.norm(query[:, None, :] - points[None, :, :], axis=2)  # [Q, P]
    np.testing.assert_allclose(d, brute.min(axis=1), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(brute[np.arange(len(query)), i], brute.min(axis=1), rtol=1e-5, atol=1e-5)
    d0, i0 = nearest_distances(query, np.zeros((0, 3)), backend=backend)
    assert np.isinf(d0).all() and (i0 == 0).all()


def test_nearest_distances_rejects_an_unknown_backend():
    with pytest.raises(ValueError, match="backend"):
        nearest_distances(np.ones((2, 3)), np.ones((2, 3)), backend="faiss")


class _Column:
    """A column that records the longest slice read from it (to show what is in memory at once)."""

    def __init__(self, values, reads):
        self.values, self.reads = values, reads

    def __len__(self):
        return len(self.values)

    def __getitem__(self, s):
        out = self.values[s]
        self.reads.append(len(out))
        return out


@pytest.mark.parametrize("shuffle", [False, True])
def test_chunked_ground_truth_equals_unchunked_on_a_long_traverse(shuffle):
    """A 200 m strip of ground truth read 3000 samples at a time scores exactly as read whole (and as
    a brute-force k-d tree), far-off reconstructed points included."""
    from scipy.spatial import cKDTree

    from warpsplat.eval.surface_metrics import PointChunks

    rng = np.random.default_rng(7)
    m = 40_000
    gt = np.column_stack([np.sort(rng.uniform(0, 200, m)), rng.uniform(0, 3, m), rng.normal(0, 0.05, m)])
    cls = rng.integers(0, 3, m)
    if shuffle:  # chunks then span the whole strip: slower, still exact
        order = rng.permutation(m)
        gt, cls = gt[order], cls[order]
    rec = gt[rng.choice(m, 3000)] + rng.normal(0, 0.04, (3000, 3))
    rec[:20, 2] += rng.uniform(1.0, 5.0, 20)  # beyond the chunk margin: found by the second pass
    whole = surface_scores(rec, gt, cls, threshold=0.05, backend="kdtree")  # float64 on any host
    reads = []
    chunks = PointChunks(*(_Column(gt[:, k], reads) for k in range(3)), _Column(cls, reads), chunk_points=3000)
    chunked = surface_scores(rec, chunks, threshold=0.05, backend="kdtree")
    assert max(reads) <= 3000 and len(reads) > 4 * (m // 3000)
    d_rec, nn = cKDTree(gt).query(rec)
    d_gt, _ = cKDTree(rec).query(gt)
    assert whole.overall.accuracy == pytest.approx(d_rec.mean(), rel=1e-12)
    assert whole.overall.completeness == pytest.approx(d_gt.mean(), rel=1e-12)
    for a, b in [(whole.overall, chunked.overall)] + [(whole.per_class[k], chunked.per_class[k]) for k in whole.per_class]:
        for name in ("accuracy", "completeness", "precision", "recall", "fscore"):
            assert getattr(b, name) == pytest.approx(getattr(a, name), rel=1e-12), name
        assert (a.n_rec, a.n_gt) == (b.n_rec, b.n_gt)
    assert chunked.per_class[CLASS_NAMES[1]].n_rec == int((cls[nn] == 1).sum())
