"""Dem: bilinear sampling against scipy's RegularGridInterpolator on the documented node convention,
for numpy and torch points (on every device), exact planes, NaN outside / next to unknown nodes /
for non-finite points, and arguments named in the errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.interpolate import RegularGridInterpolator

from warpsplat.dem import Dem

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


def random_dem(rng, rows=9, cols=12, res=0.1, origin=(-0.4, 0.3)):
    return Dem(rng.uniform(-0.2, 0.2, (rows, cols)), *origin, res)


def reference_heights(dem, xy):
    """scipy's linear interpolator on the documented convention (rows = y, cols = x)."""
    heights = dem.heights.cpu().numpy().astype(np.float64)
    rows, cols = heights.shape
    ys = dem.y0 + dem.spacing * np.arange(rows)
    xs = dem.x0 + dem.spacing * np.arange(cols)
    f = RegularGridInterpolator((ys, xs), heights, method="linear", bounds_error=False, fill_value=np.nan)
    return f(np.stack([xy[:, 1], xy[:, 0]], axis=1))


def test_bilinear_height_matches_scipy_and_is_nan_outside():
    rng = np.random.default_rng(0)
    dem = random_dem(rng)
    xmin, ymin, xmax, ymax = dem.extent
    xy = np.column_stack([rng.uniform(xmin - 0.2, xmax + 0.2, 500), rng.uniform(ymin - 0.2, ymax + 0.2, 500)])
    xy = np.vstack([xy, [[xmin, ymin], [xmax, ymax], [xmax, ymin]]])  # exact corners are inside
    got = dem.sample(xy)
    assert isinstance(got, np.ndarray) and got.dtype == np.float64 and got.shape == (len(xy),)
    ref = reference_heights(dem, xy)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(ref))
    np.testing.assert_allclose(got[~np.isnan(got)], ref[~np.isnan(ref)], rtol=0, atol=1e-12)
    assert np.isnan(got).sum() > 50 and (~np.isnan(got)).sum() > 200
    # node [i, j] sits at (x0 + j res, y0 + i res)
    assert dem.sample(np.array([[xmin + 3 * dem.spacing, ymin + 2 * dem.spacing]]))[0] == pytest.approx(
        float(dem.heights[2, 3])
    )


@pytest.mark.parametrize("device", DEVICES)
def test_dem_sampling_is_bilinear_and_nan_outside(device):
    rng = np.random.default_rng(2)
    heights = rng.normal(size=(6, 9)).astype(np.float32)
    dem = Dem(torch.from_numpy(heights), x0=-2.0, y0=1.0, spacing=0.25)
    xs, ys = -2.0 + 0.25 * np.arange(9), 1.0 + 0.25 * np.arange(6)
    ref = RegularGridInterpolator((ys, xs), heights.astype(np.float64))
    xy = np.stack([rng.uniform(xs[0], xs[-1], 200), rng.uniform(ys[0], ys[-1], 200)], -1)
    z = dem.sample(torch.tensor(xy, device=device))
    assert z.device.type == device and z.dtype == torch.float32
    np.testing.assert_allclose(z.cpu().numpy(), ref(xy[:, ::-1]), atol=1e-5)
    grid = dem.xy()
    np.testing.assert_allclose(dem.sample(grid.reshape(-1, 2)).numpy(), heights.ravel(), atol=1e-6)
    outside = dem.sample(torch.tensor([[xs[0] - 0.01, ys[0]], [xs[0], ys[-1] + 0.01]]))
    assert torch.isnan(outside).all()
    with pytest.raises(ValueError, match="xy"):
        dem.sample(torch.zeros(3))


def test_numpy_and_torch_points_give_the_same_heights_in_the_heights_dtype():
    rng = np.random.default_rng(3)
    h64 = rng.normal(size=(7, 5))
    xy = rng.uniform(0.0, 0.4, (100, 2))
    for heights, np_dtype, torch_dtype in ((h64, np.float64, torch.float64),
                                           (h64.astype(np.float32), np.float32, torch.float32),
                                           (np.arange(35).reshape(7, 5), np.float64, torch.float64)):
        dem = Dem(heights, 0.0, 0.0, 0.1)
        a, t = dem.sample(xy), dem.sample(torch.from_numpy(xy.astype(np.float32)))
        assert isinstance(a, np.ndarray) and a.dtype == np_dtype
        assert isinstance(t, torch.Tensor) and t.dtype == torch_dtype
        np.testing.assert_allclose(t.numpy(), a, rtol=1e-6, atol=1e-5)  # float32 points: <3e-8 m off, slopes <50
        np.testing.assert_allclose(a, reference_heights(dem, xy), rtol=1e-6, atol=1e-6)


def test_a_plane_is_reproduced_exactly_and_nodes_sit_where_documented():
    a, b, c, s = 0.3, -0.2, 0.1, 0.2
    dem = Dem(torch.zeros(6, 8), x0=-1.0, y0=0.5, spacing=s)
    nodes = dem.xy()  # [6, 8, 2]
    assert dem.shape == (6, 8) and nodes.shape == (6, 8, 2) and nodes.dtype == torch.float64
    i, j = np.mgrid[0:6, 0:8]
    np.testing.assert_allclose(nodes[..., 0].numpy(), -1.0 + s * j, atol=1e-12)
    np.testing.assert_allclose(nodes[..., 1].numpy(), 0.5 + s * i, atol=1e-12)
    assert dem.extent == pytest.approx((-1.0, 0.5, -1.0 + 7 * s, 0.5 + 5 * s))
    plane = Dem(a * nodes[..., 0] + b * nodes[..., 1] + c, dem.x0, dem.y0, dem.spacing)
    xy = np.random.default_rng(4).uniform([-1.0, 0.5], [-1.0 + 7 * s, 0.5 + 5 * s], (300, 2))
    np.testing.assert_allclose(plane.sample(xy), a * xy[:, 0] + b * xy[:, 1] + c, rtol=0, atol=1e-12)


def test_an_unknown_node_makes_its_four_cells_unknown_and_bad_points_are_nan():
    rng = np.random.default_rng(5)
    heights = rng.normal(size=(6, 7))
    heights[2, 4] = np.nan
    dem = Dem(heights, 0.0, 0.0, 1.0)
    xy = rng.uniform([0, 0], [6, 5], (2000, 2))  # never exactly on a grid line
    z = dem.sample(xy)
    col, row = np.floor(xy[:, 0]), np.floor(xy[:, 1])  # the cell of each point
    touches = np.isin(row, [1, 2]) & np.isin(col, [3, 4])
    np.testing.assert_array_equal(np.isnan(z), touches)
    assert touches.sum() > 50
    np.testing.assert_allclose(z[~touches], reference_heights(dem, xy[~touches]), rtol=0, atol=1e-12)
    bad = np.array([[np.nan, 1.0], [1.0, np.inf], [-np.inf, 2.0], [1.5, 1.5]])
    for pts in (bad, torch.from_numpy(bad)):
        out = np.asarray(dem.sample(pts))
        assert np.isnan(out[:3]).all() and out[3] == pytest.approx(reference_heights(dem, bad[3:])[0])


def test_the_grid_does_not_alias_a_numpy_array():
    heights = np.zeros((3, 3))
    dem = Dem(heights, 0.0, 0.0, 1.0)
    heights[1, 1] = 5.0
    assert dem.sample(np.array([[1.0, 1.0]]))[0] == 0.0


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="heights"):
        Dem(np.ones(4), 0, 0, 0.1)
    with pytest.raises(ValueError, match="heights"):
        Dem(torch.ones(1, 5), 0, 0, 0.1)  # fewer than 2x2 nodes
    with pytest.raises(TypeError, match="heights"):
        Dem(np.ones((3, 3), bool), 0, 0, 0.1)
    with pytest.raises(TypeError, match="heights"):
        Dem([["a", "b"], ["c", "d"]], 0, 0, 0.1)
    with pytest.raises(ValueError, match="spacing"):
        Dem(np.ones((3, 3)), 0, 0, 0.0)
    with pytest.raises(ValueError, match="spacing"):
        Dem(np.ones((3, 3)), 0, 0, -0.5)
    with pytest.raises(ValueError, match="spacing"):
        Dem(np.ones((3, 3)), 0, 0, float("inf"))
    with pytest.raises(ValueError, match="x0"):
        Dem(np.ones((3, 3)), float("nan"), 0, 0.1)
    with pytest.raises(TypeError, match="y0"):
        Dem(np.ones((3, 3)), 0, "0", 0.1)
    dem = Dem(np.ones((3, 3)), 0, 0, 0.1)
    with pytest.raises(ValueError, match="xy"):
        dem.sample(np.ones((4, 3)))
    with pytest.raises(TypeError, match="xy"):
        dem.sample(np.array([["a", "b"]]))
