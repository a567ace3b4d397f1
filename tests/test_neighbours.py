"""k-NN distances on a Warp HashGrid against scipy's cKDTree."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree

from warpsplat.mapping.neighbours import estimated_spacing, knn_distances, knn_mean_distance, nearest_neighbour

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
# float32 distances against float64 ones: coordinates up to ~10 m, rounding ~1e-6 m
ATOL, RTOL = 2e-6, 1e-5


def cloud(kind: str, n: int, seed: int) -> torch.Tensor:
    """[N, 3] test clouds: uniform box, tight clusters far apart, terrain-like sheet, with duplicates."""
    g = torch.Generator().manual_seed(seed)
    if kind == "uniform":
        pts = (torch.rand(n, 3, generator=g) - 0.5) * 10
    elif kind == "clustered":
        centres = (torch.rand(8, 3, generator=g) - 0.5) * 20
        pts = centres[torch.randint(0, 8, (n,), generator=g)] + torch.randn(n, 3, generator=g) * 0.02
    elif kind == "sheet":
        xy = (torch.rand(n, 2, generator=g) - 0.5) * 10
        pts = torch.cat([xy, 0.1 * torch.sin(xy[:, :1]) + 0.001 * torch.rand(n, 1, generator=g)], dim=1)
    else:
        raise ValueError(kind)
    dup = torch.randint(0, n, (n // 10,), generator=g)
    pts[torch.randperm(n, generator=g)[: n // 10]] = pts[dup]  # exact duplicates
    return pts


def reference_knn(points: torch.Tensor, k: int, reference: torch.Tensor | None = None) -> np.ndarray:
    """[N, k] cKDTree distances to the k nearest other points of points + reference (inf-padded)."""
    p = points.double().cpu().numpy()
    search = p if reference is None else np.concatenate([p, reference.double().cpu().numpy()])
    # ask for one more and drop self: with duplicates self may not come first, but its distance is 0
    # as is the duplicate's, so dropping the first column drops one zero either way
    d, _ = cKDTree(search).query(p, k=min(k + 1, len(search)))
    d = d.reshape(len(p), -1)[:, 1:]
    return np.pad(d, ((0, 0), (0, k - d.shape[1])), constant_values=np.inf)


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("kind", ["uniform", "clustered", "sheet"])
@pytest.mark.parametrize("k", [1, 3, 8])
def test_knn_matches_ckdtree(device, kind, k):
    pts = cloud(kind, 1500, seed=k)
    got = knn_distances(pts.to(device), k)
    assert got.shape == (1500, k) and got.dtype == torch.float32
    np.testing.assert_allclose(got.cpu().numpy(), reference_knn(pts, k), rtol=RTOL, atol=ATOL)
    mean = knn_mean_distance(pts.to(device), k)
    np.testing.assert_allclose(mean.cpu().numpy(), reference_knn(pts, k).mean(axis=1), rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("device", DEVICES)
def test_knn_against_a_reference_set(device):
    new = cloud("sheet", 400, seed=11)
    existing = cloud("sheet", 2000, seed=12)
    got = knn_mean_distance(new.to(device), 3, reference=existing.to(device))
    want = reference_knn(new, 3, existing).mean(axis=1)
    np.testing.assert_allclose(got.cpu().numpy(), want, rtol=RTOL, atol=ATOL)
    # the reference set really matters: without it the distances are larger
    alone = knn_mean_distance(new.to(device), 3).cpu().numpy()
    assert (alone >= want - ATOL).all() and (alone > want + 1e-3).mean() > 0.5


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("radius", [1e-4, 0.3, 100.0])
def test_starting_radius_does_not_change_the_result(device, radius):
    pts = cloud("clustered", 800, seed=5)
    got = knn_distances(pts.to(device), 3, radius=radius)
    np.testing.assert_allclose(got.cpu().numpy(), reference_knn(pts, 3), rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("device", DEVICES)
def test_isolated_outliers_far_from_the_cloud(device):
    pts = torch.cat([cloud("uniform", 500, seed=6) * 0.01, torch.tensor([[500.0, 0.0, 0.0], [0.0, -800.0, 3.0]])])
    got = knn_distances(pts.to(device), 3)
    np.testing.assert_allclose(got.cpu().numpy(), reference_knn(pts, 3), rtol=RTOL, atol=1e-4)


@pytest.mark.parametrize("device", DEVICES)
def test_fewer_points_than_neighbours(device):
    pts = torch.tensor([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [0.0, 0.0, 1.0]], device=device)
    r26 = math.sqrt(26.0)
    want = torch.tensor([[1.0, 5.0, math.inf], [5.0, r26, math.inf], [1.0, r26, math.inf]])
    torch.testing.assert_close(knn_distances(pts, 3).cpu(), want)
    mean = knn_mean_distance(pts, 3).cpu()
    torch.testing.assert_close(mean, torch.tensor([3.0, (5.0 + r26) / 2, (1.0 + r26) / 2]))
    single = torch.tensor([[1.0, 2.0, 3.0]], device=device)
    assert torch.isnan(knn_mean_distance(single, 3)).all()
    assert knn_mean_distance(single, 3, fallback=0.05).item() == pytest.approx(0.05)
    # a single new point against a map: its neighbours come from the map
    got = knn_mean_distance(single, 2, reference=torch.tensor([[1.0, 2.0, 5.0], [1.0, 2.0, 4.0]], device=device))
    assert got.item() == pytest.approx(1.5)
    coincident = torch.zeros(4, 3, device=device)
    assert torch.equal(knn_distances(coincident, 3).cpu(), torch.zeros(4, 3))


@pytest.mark.parametrize("device", DEVICES)
def test_no_points(device):
    empty = torch.zeros(0, 3, device=device)
    assert knn_distances(empty, 3).shape == (0, 3)
    assert knn_mean_distance(empty, 3, reference=torch.ones(5, 3, device=device)).shape == (0,)


def test_estimated_spacing_of_lattices():
    assert estimated_spacing([1.0, 1.0, 1.0], 1000) == pytest.approx(0.1)  # volume, 10^3 points
    assert estimated_spacing([1.0, 0.0, 1.0], 10000) == pytest.approx(0.01)  # sheet, 100^2 points
    assert estimated_spacing([0.0, 2.0, 0.0], 200) == pytest.approx(0.01)  # line


def test_bad_arguments():
    pts = torch.rand(10, 3)
    with pytest.raises(TypeError, match="points"):
        knn_distances(pts.numpy())
    with pytest.raises(ValueError, match="points"):
        knn_distances(torch.rand(10, 2))
    with pytest.raises(TypeError, match="points"):
        knn_distances(torch.zeros(10, 3, dtype=torch.int64))
    with pytest.raises(ValueError, match="points"):
        knn_distances(torch.tensor([[0.0, float("nan"), 0.0]]))
    with pytest.raises(ValueError, match="reference"):
        knn_distances(pts, reference=torch.tensor([[float("inf"), 0.0, 0.0]]))
    with pytest.raises(ValueError, match="reference"):
        knn_distances(pts, reference=torch.rand(4, 4))
    with pytest.raises(ValueError, match="reference"):
        knn_distances(pts, reference=torch.rand(4, 3, device="meta"))
    for k in (0, -1, 2.0, True):
        with pytest.raises(ValueError, match="k"):
            knn_distances(pts, k)
    for radius in (0.0, -1.0, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="radius"):
            knn_distances(pts, radius=radius)
    with pytest.raises(TypeError, match="fallback"):
        knn_mean_distance(pts, fallback="auto")


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("kind", ["uniform", "clustered", "sheet"])
def test_nearest_neighbour_against_cKDTree(device, kind):
    points = cloud(kind, 3000, seed=21)
    # queries near the cloud, far from it (outside its box) and exactly on its points
    g = torch.Generator().manual_seed(22)
    queries = torch.cat([cloud(kind, 700, seed=23) + 0.05 * torch.randn(700, 3, generator=g),
                         torch.tensor([[40.0, -3.0, 2.0], [0.0, 0.0, -55.0]]), points[:50]])
    dist, index = nearest_neighbour(queries.to(device), points.to(device))
    want_d, want_i = cKDTree(points.double().numpy()).query(queries.double().numpy())
    np.testing.assert_allclose(dist.cpu().numpy(), want_d, rtol=RTOL, atol=1e-5)
    assert index.dtype == torch.int64
    # the index found is a nearest one: its distance equals the nearest distance (ties may differ)
    d_of_index = (points[index.cpu()] - queries).double().norm(dim=1).numpy()
    np.testing.assert_allclose(d_of_index, want_d, rtol=RTOL, atol=1e-5)
    agree = (index.cpu().numpy() == want_i).mean()
    assert agree > 0.85  # the clouds hold 10 % exact duplicates, which tie


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("radius", [1e-4, 0.5, 100.0])
def test_nearest_neighbour_starting_radius_and_ties(device, radius):
    points = torch.tensor([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 3.0, 0.0]], device=device)
    queries = torch.tensor([[1.0, 0.0, 0.0], [2.1, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 9.0, 0.0]], device=device)
    dist, index = nearest_neighbour(queries, points, radius=radius)
    torch.testing.assert_close(dist.cpu(), torch.tensor([1.0, 0.1, 1.0, 6.0]))
    # equidistant: the lowest index wins (0 before 1 and 2; 1 before its duplicate 2)
    assert index.cpu().tolist() == [0, 1, 3, 3]


@pytest.mark.parametrize("device", DEVICES)
def test_nearest_neighbour_empty_sets(device):
    d, i = nearest_neighbour(torch.zeros(0, 3, device=device), torch.ones(4, 3, device=device))
    assert d.shape == (0,) and i.shape == (0,)
    d, i = nearest_neighbour(torch.ones(2, 3, device=device), torch.zeros(0, 3, device=device))
    assert torch.isinf(d).all() and (i == -1).all()


def test_nearest_neighbour_bad_arguments():
    with pytest.raises(ValueError, match="queries"):
        nearest_neighbour(torch.rand(3, 2), torch.rand(3, 3))
    with pytest.raises(ValueError, match="points"):
        nearest_neighbour(torch.rand(3, 3), torch.tensor([[0.0, float("nan"), 0.0]]))
    with pytest.raises(ValueError, match="radius"):
        nearest_neighbour(torch.rand(3, 3), torch.rand(3, 3), radius=0.0)
