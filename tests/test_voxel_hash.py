"""VoxelHashSet (Warp open-addressing hash) against numpy.unique on random points."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from warpsplat.mapping.voxel_hash import VOXEL_COORD_MAX, VOXEL_COORD_MIN, VoxelHashSet

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


def voxels_of(points: torch.Tensor, voxel_size: float) -> np.ndarray:
    """Reference voxel coordinates [N, 3] int64: floor(p / s), in float32 like the kernels."""
    p = points.detach().cpu().to(torch.float32).numpy()
    return np.floor(p / np.float32(voxel_size)).astype(np.int64)


def expected_new(coords: np.ndarray, seen: set) -> np.ndarray:
    """[N] bool: first occurrence (input order) of each voxel of ``coords`` not in ``seen``."""
    _, first = np.unique(coords, axis=0, return_index=True)
    mask = np.zeros(len(coords), dtype=bool)
    mask[first] = True
    unseen = np.array([tuple(c) not in seen for c in coords.tolist()], dtype=bool)
    return mask & unseen


def clustered_points(n: int, n_centres: int, spread: float, jitter: float, seed: int) -> torch.Tensor:
    """[N, 3] points around a few centres straddling the origin: many share a voxel."""
    g = torch.Generator().manual_seed(seed)
    centres = (torch.rand(n_centres, 3, generator=g) - 0.5) * 2 * spread
    which = torch.randint(0, n_centres, (n,), generator=g)
    return centres[which] + torch.randn(n, 3, generator=g) * jitter


@pytest.mark.parametrize("device", DEVICES)
def test_known_voxels(device):
    s = VoxelHashSet(0.1, device, capacity=16)
    pts = torch.tensor([[0.05, 0.05, 0.05], [0.09, 0.01, 0.0], [-0.01, -0.01, -0.01], [0.15, -0.25, 1.0]])
    new = s.insert(pts.to(device))
    assert new.cpu().tolist() == [True, False, True, True]
    assert s.voxel_coords().cpu().tolist() == [[-1, -1, -1], [0, 0, 0], [1, -3, 10]]
    assert len(s) == 3


@pytest.mark.parametrize("device", DEVICES)
def test_insert_matches_numpy_unique_and_grows(device):
    pts = clustered_points(6000, 300, spread=5.0, jitter=0.03, seed=1)  # negative coords, duplicates
    coords = voxels_of(pts, 0.1)
    unique = np.unique(coords, axis=0)
    assert (coords < 0).any() and len(unique) < len(pts) / 2  # the test data is what it claims
    s = VoxelHashSet(0.1, device, capacity=16, max_load_factor=0.5)
    new = s.insert(pts.to(device))
    assert new.dtype == torch.bool and new.device.type == torch.device(device).type
    np.testing.assert_array_equal(new.cpu().numpy(), expected_new(coords, set()))
    assert len(s) == len(unique)
    np.testing.assert_array_equal(s.voxel_coords().cpu().numpy(), unique)
    assert s.capacity >= 16 * 2**5  # grew several times
    assert s.load_factor <= 0.5
    assert s.contains(pts.to(device)).all()


@pytest.mark.parametrize("device", DEVICES)
def test_repeated_overlapping_batches(device):
    s = VoxelHashSet(0.2, device, capacity=64)
    seen: set = set()
    base = clustered_points(3000, 100, spread=4.0, jitter=0.3, seed=2)
    for b in range(4):
        fresh = clustered_points(1500, 60, spread=4.0, jitter=0.3, seed=10 + b)
        g = torch.Generator().manual_seed(b)
        batch = torch.cat([fresh, base[torch.randint(0, len(base), (1500,), generator=g)]])
        batch = batch[torch.randperm(len(batch), generator=g)]
        coords = voxels_of(batch, 0.2)
        new = s.insert(batch.to(device)).cpu().numpy()
        np.testing.assert_array_equal(new, expected_new(coords, seen))
        seen |= {tuple(c) for c in coords.tolist()}
        assert len(s) == len(seen)
    ref = np.array(sorted(seen), dtype=np.int64)
    np.testing.assert_array_equal(s.voxel_coords().cpu().numpy(), ref)


@pytest.mark.parametrize("device", DEVICES)
def test_same_batch_twice_adds_nothing(device):
    pts = clustered_points(2000, 50, spread=2.0, jitter=0.2, seed=3).to(device)
    s = VoxelHashSet(0.05, device, capacity=16)
    first = s.insert(pts)
    n = len(s)
    assert first.sum().item() == n > 0
    assert not s.insert(pts).any()
    assert len(s) == n


@pytest.mark.parametrize("device", DEVICES)
def test_contains(device):
    inside = clustered_points(1000, 20, spread=3.0, jitter=0.1, seed=4)
    s = VoxelHashSet(0.1, device)
    s.insert(inside.to(device))
    g = torch.Generator().manual_seed(5)
    queries = torch.cat([inside[:300], (torch.rand(700, 3, generator=g) - 0.5) * 40])
    occupied = {tuple(c) for c in voxels_of(inside, 0.1).tolist()}
    want = np.array([tuple(c) in occupied for c in voxels_of(queries, 0.1).tolist()])
    assert want[:300].all() and not want.all()
    np.testing.assert_array_equal(s.contains(queries.to(device)).cpu().numpy(), want)


@pytest.mark.parametrize("device", DEVICES)
def test_empty_batches_and_empty_set(device):
    s = VoxelHashSet(0.1, device)
    empty = torch.zeros(0, 3, device=device)
    assert s.insert(empty).shape == (0,) and s.contains(empty).shape == (0,)
    assert len(s) == 0
    assert s.voxel_coords().shape == (0, 3) and s.keys().shape == (0,)
    assert not s.contains(torch.zeros(4, 3, device=device)).any()


@pytest.mark.parametrize("device", DEVICES)
def test_coordinate_range_limits(device):
    vs = 0.5
    lo, hi = VOXEL_COORD_MIN, VOXEL_COORD_MAX
    edge = torch.tensor([[lo, lo, lo], [hi, hi, hi], [lo, hi, 0]], dtype=torch.float64) * vs + vs / 2
    s = VoxelHashSet(vs, device)
    assert s.insert(edge.to(device)).all()
    assert s.voxel_coords().cpu().tolist() == sorted(voxels_of(edge, vs).tolist())
    assert voxels_of(edge, vs).tolist() == [[lo, lo, lo], [hi, hi, hi], [lo, hi, 0]]
    for bad in ([hi + 1, 0, 0], [0, lo - 1, 0], [0, 0, 1e30]):
        p = torch.tensor([bad], dtype=torch.float64) * vs + vs / 2
        with pytest.raises(ValueError, match="points"):
            s.insert(torch.cat([edge, p]).to(device))
    assert len(s) == 3  # a rejected batch inserts nothing


@pytest.mark.parametrize("device", DEVICES)
def test_float64_points_use_float32_voxels(device):
    pts = clustered_points(500, 10, spread=2.0, jitter=0.3, seed=6).double()
    s = VoxelHashSet(0.07, device)
    s.insert(pts.to(device))
    np.testing.assert_array_equal(s.voxel_coords().cpu().numpy(), np.unique(voxels_of(pts, 0.07), axis=0))


@pytest.mark.parametrize("device", DEVICES)
def test_state_dict_round_trip(device):
    pts = clustered_points(2000, 40, spread=3.0, jitter=0.2, seed=7)
    a = VoxelHashSet(0.1, device, capacity=32)
    a.insert(pts.to(device))
    state = a.state_dict()
    assert state["keys"].device.type == "cpu"
    seen = {tuple(c) for c in voxels_of(pts, 0.1).tolist()}
    more = clustered_points(2000, 40, spread=3.0, jitter=0.2, seed=8)
    for target in DEVICES:  # a checkpoint taken on one device loads on any
        b = VoxelHashSet(1.0, target)
        b.load_state_dict(state)
        assert (b.voxel_size, b.capacity, len(b)) == (a.voxel_size, a.capacity, len(a))
        assert torch.equal(b.voxel_coords().cpu(), a.voxel_coords().cpu())
        new = b.insert(more.to(target)).cpu().numpy()
        np.testing.assert_array_equal(new, expected_new(voxels_of(more, 0.1), seen))


def test_bad_arguments():
    s = VoxelHashSet(0.1)
    with pytest.raises(TypeError, match="points"):
        s.insert(np.zeros((3, 3), dtype=np.float32))
    with pytest.raises(ValueError, match="points"):
        s.insert(torch.zeros(3, 2))
    with pytest.raises(ValueError, match="points"):
        s.contains(torch.zeros(3))
    with pytest.raises(TypeError, match="points"):
        s.insert(torch.zeros(3, 3, dtype=torch.int32))
    with pytest.raises(ValueError, match="points"):
        s.insert(torch.tensor([[0.0, float("nan"), 0.0]]))
    with pytest.raises(ValueError, match="points"):
        s.contains(torch.tensor([[0.0, 0.0, float("inf")]]))
    with pytest.raises(ValueError, match="points"):
        s.insert(torch.zeros(3, 3, device="meta"))  # not on the set's device
    assert len(s) == 0
    for kwargs, err in (
        (dict(voxel_size=0.0), ValueError),
        (dict(voxel_size=-1.0), ValueError),
        (dict(voxel_size=float("inf")), ValueError),
        (dict(voxel_size="0.1"), TypeError),
        (dict(voxel_size=0.1, capacity=0), ValueError),
        (dict(voxel_size=0.1, capacity=2.5), ValueError),
        (dict(voxel_size=0.1, max_load_factor=1.0), ValueError),
        (dict(voxel_size=0.1, device="tpu"), ValueError),
        (dict(voxel_size=0.1, device="meta"), ValueError),
    ):
        name = next(k for k in kwargs if k != "voxel_size") if len(kwargs) > 1 else "voxel_size"
        with pytest.raises(err, match=name):
            VoxelHashSet(**kwargs)
    with pytest.raises(ValueError, match="keys"):
        s.load_state_dict({"voxel_size": 0.1, "max_load_factor": 0.5, "capacity": 16, "keys": torch.zeros(2, 3)})
    with pytest.raises(ValueError, match="missing"):
        s.load_state_dict({"voxel_size": 0.1})


def test_capacity_rounds_up_to_a_power_of_two():
    assert VoxelHashSet(0.1, capacity=1000).capacity == 1024
    assert VoxelHashSet(0.1, capacity=1).capacity == 16
