"""Map products: the density DEM against a dense float64 brute force, and against the analytic heights,
slope, roughness and hazards of a plane, a slope and a box (a rock); keep-out; GeoTIFF and .npy round
trips; bad inputs named in the errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from warpsplat.constants import CLASS_NAMES, DEM_SURFACE, DEM_SURFACES, HUMAN, KEEP_OUT_RADIUS, LANDER, REGOLITH, ROCK, ROVER, SKY
from warpsplat.mapping.gaussian_map import GaussianMap
from warpsplat.products import Grid, HazardConfig, map_products, rasterize_gaussians, rasterize_points
from warpsplat.products.terrain import (HAZARD_KEEP_OUT, HAZARD_ROCK, HAZARD_STEEP, HAZARD_UNKNOWN, keep_out,
                                        supported_objects)
from warpsplat.products.writers import SURFACE_RULES, read_geotiff, write_geotiff, write_products
from warpsplat.reference import quat_to_rotmat

SPACING = 0.04  # m between the synthetic Gaussians
OPACITY = 0.95


def surface_gaussians(xy: np.ndarray, z: np.ndarray, tilt_x: float = 0.0, label: int = REGOLITH) -> dict:
    """Flat Gaussians (disks) lying in the plane of slope ``tilt_x = dz/dx`` through ``(xy, z)``."""
    n = len(xy)
    phi = -math.atan(tilt_x)  # rotation about y taking the local z axis to the plane's normal
    quats = torch.tensor([[math.cos(phi / 2), 0.0, math.sin(phi / 2), 0.0]] * n, dtype=torch.float64)
    sx = SPACING * math.sqrt(1 + tilt_x**2)  # the same footprint along x once projected
    return {"means": torch.from_numpy(np.column_stack([xy, z])), "quats": quats,
            "log_scales": torch.log(torch.tensor([[sx, SPACING, 1e-3]] * n, dtype=torch.float64)),
            "opacity_logits": torch.full((n,), math.log(OPACITY / (1 - OPACITY)), dtype=torch.float64),
            "labels": torch.full((n,), label)}


def lattice(x0, x1, y0, y1, step=SPACING):
    x, y = np.meshgrid(np.arange(x0, x1 + 1e-9, step), np.arange(y0, y1 + 1e-9, step))
    return np.column_stack([x.ravel(), y.ravel()])


def to_map(*parts) -> GaussianMap:
    cat = {k: torch.cat([p[k] for p in parts]) for k in parts[0]}
    gmap = GaussianMap(device="cpu", dtype=torch.float64)
    logits = torch.nn.functional.one_hot(cat["labels"], gmap.num_classes).to(torch.float64) * 5.0
    gmap.add(cat["means"], torch.full((len(logits), 3), 0.5, dtype=torch.float64), cat["log_scales"], logits,
             cat["opacity_logits"], cat["quats"])
    return gmap


def interior(grid: Grid, margin: float) -> np.ndarray:
    """Cells at least ``margin`` metres inside the grid.  # [ny, nx] bool"""
    c = grid.centres()
    x0, y0, x1, y1 = grid.extent
    return (c[..., 0] > x0 + margin) & (c[..., 0] < x1 - margin) & (c[..., 1] > y0 + margin) & (c[..., 1] < y1 - margin)


# -- against a dense brute force ---------------------------------------------------------------------

def brute_force(g: dict, grid: Grid, num_classes: int, min_coverage: float):
    """Every cell against every Gaussian in float64 Python: the module docstring's definition."""
    mu, op = g["means"].numpy(), 1 / (1 + np.exp(-g["opacity_logits"].numpy()))
    R = quat_to_rotmat(g["quats"]).numpy()
    S = R * np.exp(g["log_scales"].numpy())[:, None, :]
    S = S @ S.transpose(0, 2, 1)
    c = grid.cell_size
    height = np.full(grid.shape, np.nan)
    classes = np.full(grid.shape, 255)
    for i in range(grid.ny):
        for j in range(grid.nx):
            p = np.array([grid.x0 + (j + 0.5) * c, grid.y0 + (i + 0.5) * c])
            hits = []
            for k in range(len(mu)):
                d = p - mu[k, :2]
                sxy = S[k, :2, :2] + 1e-6 * c * c * np.eye(2)
                cov = S[k, :2, :2] + 0.3 * c * c * np.eye(2)
                alpha = min(0.99, op[k] * math.exp(-0.5 * d @ np.linalg.solve(cov, d)))
                if alpha < 1 / 255:
                    continue
                # the regularised conditional, as documented (eps added to the diagonal)
                off = S[k, 2, :2] @ np.linalg.solve(sxy, d)
                pmax = 2 * math.log(max(op[k] * 255, 1.0))
                bound = (1.5 * math.sqrt(pmax) + 1) * math.sqrt(S[k, 2, 2])
                hits.append((mu[k, 2] + np.clip(off, -bound, bound), alpha, int(g["labels"][k])))
            hits.sort(key=lambda h: -h[0])
            T, wz, w, votes = 1.0, 0.0, 0.0, np.zeros(num_classes)
            for z, a, lab in hits:
                wz, w = wz + T * a * z, w + T * a
                votes[lab] += T * a
                T *= 1 - a
            if w >= min_coverage:
                height[i, j], classes[i, j] = wz / w, votes.argmax()
    return height, classes


def test_density_surface_matches_a_dense_brute_force(monkeypatch):
    rng = np.random.default_rng(3)
    n = 40
    axis = rng.normal(size=(n, 4))
    g = {"means": torch.from_numpy(np.column_stack([rng.uniform(0, 0.6, (n, 2)), rng.uniform(-0.1, 0.2, n)])),
         "quats": torch.from_numpy(axis), "log_scales": torch.from_numpy(np.log(rng.uniform(0.01, 0.08, (n, 3)))),
         "opacity_logits": torch.from_numpy(rng.normal(1.0, 1.5, n)), "labels": torch.from_numpy(rng.integers(0, 6, n))}
    grid = Grid(-0.05, -0.05, 0.05, 14, 13)
    got = rasterize_gaussians(g["means"], g["quats"], g["log_scales"], g["opacity_logits"], g["labels"], grid, 6, 0.3)
    ref_h, ref_c = brute_force(g, grid, 6, 0.3)
    assert np.isfinite(ref_h).sum() > 40 and np.isnan(ref_h).sum() > 5  # both kinds of cells are tested
    np.testing.assert_array_equal(np.isnan(got.height), np.isnan(ref_h))
    np.testing.assert_allclose(got.height, ref_h, rtol=0, atol=1e-10, equal_nan=True)
    np.testing.assert_array_equal(got.classes, ref_c)
    mu, lab = g["means"].numpy(), g["labels"].numpy()
    for i, j in np.ndindex(grid.shape):  # the Gaussians of the cell's class centred in the cell
        inside = (np.floor((mu[:, 0] - grid.x0) / grid.cell_size) == j) & (np.floor((mu[:, 1] - grid.y0) / grid.cell_size) == i)
        assert got.support[i, j] == np.sum(inside & (lab == ref_c[i, j])), (i, j)
    assert got.support.sum() > 5
    from warpsplat.products import surface

    monkeypatch.setattr(surface, "DEM_CHUNK_PAIRS", 60)  # many row bands: the same raster
    banded = rasterize_gaussians(g["means"], g["quats"], g["log_scales"], g["opacity_logits"], g["labels"], grid, 6, 0.3)
    np.testing.assert_allclose(banded.height, got.height, rtol=0, atol=1e-12)  # cumulative sums restart per band
    np.testing.assert_array_equal(banded.classes, got.classes)


# -- analytic scenes (the density surface: what it draws between and under the means) ------------------

@pytest.mark.parametrize("z0", [0.0, 0.37])
def test_plane_gives_its_height_zero_slope_roughness_and_no_hazard(z0):
    xy = lattice(-1, 1, -1, 1)
    gmap = to_map(surface_gaussians(xy, np.full(len(xy), z0)))
    p = map_products(gmap, cell_size=0.05, extent=(-0.8, -0.8, 0.8, 0.8), surface="density")
    assert p.grid.shape == (32, 32)
    assert np.isfinite(p.elevation).all()
    np.testing.assert_allclose(p.elevation, z0, atol=1e-12)
    np.testing.assert_allclose(p.slope, 0, atol=1e-6)
    inner = interior(p.grid, 0.15)
    np.testing.assert_allclose(p.roughness[inner], 0, atol=1e-6)
    np.testing.assert_allclose(p.obstacle, 0, atol=1e-12)
    assert (p.hazard == 0).all() and p.traversable.all()
    assert (p.classes == REGOLITH).all()


@pytest.mark.parametrize("degrees,steep", [(10.0, False), (30.0, True)])
def test_slope_gives_the_analytic_heights_and_angle(degrees, steep):
    t = math.tan(math.radians(degrees))
    xy = lattice(-1, 1, -1, 1)
    gmap = to_map(surface_gaussians(xy, t * xy[:, 0] + 0.1, tilt_x=t))
    p = map_products(gmap, cell_size=0.05, extent=(-0.8, -0.8, 0.8, 0.8), surface="density")
    centres = p.grid.centres()
    np.testing.assert_allclose(p.elevation, t * centres[..., 0] + 0.1, atol=2e-4)
    np.testing.assert_allclose(p.slope, degrees, atol=0.3)
    inner = interior(p.grid, 0.15)
    assert np.nanmax(p.roughness[inner]) < 2e-4
    far = interior(p.grid, 0.55)  # the opening is exact for a plane once its disk lies in the grid
    assert np.abs(p.obstacle[far]).max() < 2e-3
    assert ((p.hazard[far] & HAZARD_STEEP) > 0).all() == steep
    assert not (p.hazard[far] & HAZARD_ROCK).any()


def test_box_is_a_rock_hazard_with_its_height():
    h = 0.3
    ground = lattice(-1.2, 1.2, -1.2, 1.2)
    top = lattice(-0.24, 0.24, -0.24, 0.24)
    gmap = to_map(surface_gaussians(ground, np.zeros(len(ground))),
                  surface_gaussians(top, np.full(len(top), h), label=ROCK))
    p = map_products(gmap, cell_size=0.05, extent=(-1.0, -1.0, 1.0, 1.0), config=HazardConfig(rock_height=0.1), surface="density")
    c = p.grid.centres()
    r = np.abs(c).max(-1)  # Chebyshev distance from the box centre
    on_top, off = r < 0.15, r > 0.45
    np.testing.assert_allclose(p.elevation[on_top], h, atol=1e-6)
    np.testing.assert_allclose(p.elevation[off], 0.0, atol=1e-6)
    np.testing.assert_allclose(p.obstacle[on_top], h, atol=1e-6)
    assert (p.hazard[on_top] & HAZARD_ROCK).all() and (p.classes[on_top] == ROCK).all()
    assert not p.hazard[off].any() and (p.classes[off] == REGOLITH).all()
    np.testing.assert_allclose(p.slope[on_top], 0, atol=1e-3)
    edge = (r > 0.2) & (r < 0.3)
    assert (p.hazard[edge] & HAZARD_STEEP).any()  # the box's sides are steep


def test_keep_out_surrounds_the_lander_and_unknown_cells_are_flagged():
    ground = lattice(-1.5, 1.5, -1.5, 1.5)
    lander = lattice(0.4, 0.7, 0.4, 0.7)  # 64 Gaussians over about 0.1 m^2: enough support
    gmap = to_map(surface_gaussians(ground, np.zeros(len(ground))),
                  surface_gaussians(lander, np.full(len(lander), 0.05), label=LANDER))
    p = map_products(gmap, cell_size=0.05, extent=(-1.5, -1.5, 2.0, 2.0), config=HazardConfig(keep_out_radius=0.5), surface="density")
    c = p.grid.centres()
    lander_cells = p.classes == LANDER
    assert lander_cells.any()
    lc = c[lander_cells]
    dist = np.sqrt(((c[:, :, None, :] - lc[None, None]) ** 2).sum(-1)).min(-1)
    keep = (p.hazard & HAZARD_KEEP_OUT) > 0
    np.testing.assert_array_equal(keep[dist < 0.5 - 0.05], True)
    np.testing.assert_array_equal(keep[dist > 0.5 + 0.05], False)
    unknown = np.isnan(p.elevation)
    assert unknown.any()  # the extent reaches past the map
    np.testing.assert_array_equal((p.hazard & HAZARD_UNKNOWN) > 0, unknown)


def test_stray_object_gaussians_make_no_keep_out_zone_but_a_real_object_does():
    """A map labelled as MANet / SGBM maps can be: a few stray Gaussians labelled lander, rover or
    astronaut on the ground (alone, and a small cluster) beside a real rover."""
    ground = lattice(-3.0, 3.0, -3.0, 3.0)
    rover = lattice(1.0, 1.6, 1.0, 1.6)  # 16 x 16 Gaussians, 0.4 m^2
    strays = [surface_gaussians(np.array([[-2.0, -2.0]]), np.array([0.05]), label=LANDER),
              surface_gaussians(np.array([[-2.0, 1.5]]), np.array([0.05]), label=HUMAN),
              surface_gaussians(lattice(1.5, 1.54, -2.0, -1.96), np.full(4, 0.05), label=ROVER)]  # 4 together
    gmap = to_map(surface_gaussians(ground, np.zeros(len(ground))),
                  surface_gaussians(rover, np.full(len(rover), 0.3), label=ROVER), *strays)
    p = map_products(gmap, cell_size=0.05, extent=(-3.0, -3.0, 3.0, 3.0), surface="density")
    c = p.grid.centres()
    keep = (p.hazard & HAZARD_KEEP_OUT) > 0
    for stray in strays:  # each stray still colours its cells (the support rule drops it, not the raster)
        xy = stray["means"][:, :2].numpy().mean(0)
        near = np.linalg.norm(c - xy, axis=-1) < 0.06
        assert np.isin(p.classes[near], (LANDER, HUMAN, ROVER)).any()
        assert not keep[np.linalg.norm(c - xy, axis=-1) < 0.5].any()
    rover_cells = p.classes == ROVER
    dist = np.linalg.norm(c[:, :, None, :] - c[rover_cells & (np.abs(c - 1.3).max(-1) < 0.4)][None, None],
                          axis=-1).min(-1)  # to the real rover's cells
    np.testing.assert_array_equal(keep[dist < KEEP_OUT_RADIUS - 0.05], True)
    np.testing.assert_array_equal(keep[dist > KEEP_OUT_RADIUS + 0.05], False)
    assert p.config.keep_out_min_gaussians > 4  # the four-Gaussian cluster is below the support


def test_supported_objects_need_both_the_gaussians_and_the_area():
    c = 0.1  # 0.01 m^2 a cell
    classes = np.zeros((12, 12), np.uint8)
    classes[1:3, 1:4] = LANDER  # 6 cells, 0.06 m^2
    classes[6:9, 6:8] = ROVER  # 6 cells (with the human's: 8) touching diagonally: one object
    classes[9, 8:10] = HUMAN
    classes[1, 10] = ROCK  # not an object class
    support = np.zeros((12, 12), np.int64)
    support[1, 1] = 9  # the lander: 9 Gaussians
    support[7, 7], support[9, 9] = 5, 4  # the rover and the astronaut: 9 together
    support[1, 10] = 100
    got = supported_objects(classes, support, c, min_elements=9, min_area=0.06)
    np.testing.assert_array_equal(got, np.isin(classes, (LANDER, ROVER, HUMAN)))
    assert not supported_objects(classes, support, c, min_elements=10, min_area=0.06).any()
    got = supported_objects(classes, support, c, min_elements=9, min_area=0.07)  # the lander is too small
    np.testing.assert_array_equal(got, np.isin(classes, (ROVER, HUMAN)))
    assert not keep_out(classes, support, c, 0.3, min_elements=10, min_area=0.06).any()


def test_point_raster_is_the_mean_height_per_cell():
    rng = np.random.default_rng(0)
    xyz = rng.uniform(0, 1, (500, 3))
    labels = rng.integers(0, 6, 500)
    grid = Grid(0.0, 0.0, 0.25, 4, 4)
    r = rasterize_points(xyz, labels, grid, 6)
    for i in range(4):
        for j in range(4):
            inside = (np.floor(xyz[:, 0] / 0.25) == j) & (np.floor(xyz[:, 1] / 0.25) == i)
            assert r.height[i, j] == pytest.approx(xyz[inside, 2].mean(), rel=1e-12)
            assert r.classes[i, j] == np.bincount(labels[inside], minlength=6).argmax()
            assert r.support[i, j] == np.bincount(labels[inside], minlength=6).max()


def test_point_raster_weighs_each_height():
    # two points in one cell at 1.0 m and 2.0 m, weights 3 and 1: (3 * 1 + 1 * 2) / 4 = 1.25 m
    xyz = np.array([[0.1, 0.1, 1.0], [0.2, 0.2, 2.0], [0.6, 0.1, 5.0]])
    grid = Grid(0.0, 0.0, 0.5, 2, 1)
    r = rasterize_points(xyz, np.zeros(3, int), grid, 1, weights=np.array([3.0, 1.0, 7.0]))
    assert r.height[0, 0] == pytest.approx(1.25, rel=1e-12) and r.height[0, 1] == pytest.approx(5.0)
    assert np.array_equal(rasterize_points(xyz, np.zeros(3, int), grid, 1).height,
                          rasterize_points(xyz, np.zeros(3, int), grid, 1, weights=np.ones(3)).height)
    with pytest.raises(ValueError, match="weights"):
        rasterize_points(xyz, np.zeros(3, int), grid, 1, weights=np.array([1.0, 0.0, 1.0]))


def test_depth_weights_favour_the_confident_and_treat_exact_seeds_alike():
    from warpsplat.constants import DEM_VARIANCE_FLOOR
    from warpsplat.products.surface import depth_weights

    w = depth_weights(np.array([0.0, 0.0, DEM_VARIANCE_FLOOR, 99 * DEM_VARIANCE_FLOOR]))
    assert w[0] == w[1] == pytest.approx(1 / DEM_VARIANCE_FLOOR)
    assert w[0] / w[2] == pytest.approx(2.0) and w[0] / w[3] == pytest.approx(100.0)
    with pytest.raises(ValueError, match="variance"):
        depth_weights(np.array([-1.0]))


def test_map_products_weigh_the_means_by_their_depth_variance():
    # one cell, a fused Gaussian at 0.10 m (1 cm sigma) and a single-view one at 0.40 m (20 cm sigma)
    g = surface_gaussians(np.array([[0.02, 0.02], [0.03, 0.03]]), np.array([0.10, 0.40]))
    gmap = GaussianMap(num_classes=6)
    gmap.add(g["means"], torch.full((2, 3), 0.5), g["log_scales"], torch.zeros(2, 6), g["opacity_logits"], g["quats"])
    grid = Grid(0.0, 0.0, 0.05, 1, 1)
    variance = np.array([0.01**2, 0.2**2])
    plain = map_products(gmap, grid=grid, surface="means").elevation[0, 0]
    weighted = map_products(gmap, grid=grid, surface="means", variance=variance).elevation[0, 0]
    w = 1 / (variance + 1e-4)
    assert plain == pytest.approx(0.25, abs=1e-6)
    assert weighted == pytest.approx((w * [0.10, 0.40]).sum() / w.sum(), abs=1e-6)


# -- files -----------------------------------------------------------------------------------------

def test_geotiff_round_trip_and_georeference(tmp_path):
    rng = np.random.default_rng(1)
    grid = Grid(-3.25, 12.5, 0.05, 7, 5)
    layer = rng.normal(size=grid.shape).astype(np.float32)
    layer[1, 2] = np.nan
    write_geotiff(tmp_path / "a.tif", layer, grid)
    back, g2 = read_geotiff(tmp_path / "a.tif")
    assert back.dtype == np.float32 and g2 == grid
    np.testing.assert_array_equal(back, layer)
    import tifffile

    with tifffile.TiffFile(tmp_path / "a.tif") as tif:  # north up: the first GeoTIFF row is the last grid row
        np.testing.assert_array_equal(tif.pages[0].asarray()[0], layer[-1])
        assert tif.pages[0].tags[33922].value[4] == pytest.approx(12.5 + 5 * 0.05)
    flags = rng.integers(0, 16, grid.shape).astype(np.uint8)
    write_geotiff(tmp_path / "b.tif", flags, grid)
    np.testing.assert_array_equal(read_geotiff(tmp_path / "b.tif")[0], flags)


def test_write_products_writes_every_layer_and_the_sidecar(tmp_path):
    xy = lattice(-0.5, 0.5, -0.5, 0.5)
    p = map_products(to_map(surface_gaussians(xy, np.full(len(xy), 0.2))), cell_size=0.1)
    written = write_products(tmp_path, p, source="test")
    meta = json.loads((tmp_path / "dem.json").read_text())
    assert Grid.from_dict(meta["grid"]) == p.grid
    for name, layer in p.layers().items():
        a = np.load(tmp_path / f"{name}.npy")
        assert a.dtype == (np.float32 if meta["layers"][name]["dtype"] == "float32" else np.uint8)
        np.testing.assert_array_equal(a, layer.astype(a.dtype))
        np.testing.assert_array_equal(read_geotiff(tmp_path / f"{name}.tif")[0], a)
    import matplotlib.image

    from warpsplat.products.pictures import LAYER_NAMES

    for name in (*LAYER_NAMES, "overview"):
        assert matplotlib.image.imread(written[f"{name}.png"]).shape[1] > 500  # figures, not one pixel a cell


def _texts_inside(fig) -> None:
    """What ``fig`` draws (titles, axis labels, ticks, legends, colour bars) lies on its canvas: none clipped."""
    fig.canvas.draw()
    drawn, canvas = fig.get_tightbbox(fig.canvas.get_renderer()), fig.bbox_inches  # inches
    tol = 0.01
    assert (canvas.x0 - tol <= drawn.x0 and drawn.x1 <= canvas.x1 + tol and canvas.y0 - tol <= drawn.y0
            and drawn.y1 <= canvas.y1 + tol), (drawn, canvas)


def _map_axes(fig):
    return [ax for ax in fig.axes if ax.get_xlabel() == "x east [m]"]


def _picture_products(object_label: int = LANDER):
    ground = lattice(-1.5, 1.5, -1.0, 1.0)
    ground = ground[np.hypot(ground[:, 0] + 0.6, ground[:, 1]) > 0.35]  # a hole in the map: unknown cells
    lander = lattice(0.5, 1.0, -0.3, 0.3)  # 1.5 m above the gently tilted ground
    gmap = to_map(surface_gaussians(ground, 0.05 * ground[:, 0]),
                  surface_gaussians(lander, np.full(len(lander), 1.5), label=object_label))
    return map_products(gmap, cell_size=0.05, surface="density")  # the lander's top, not its mean with the ground below


def test_every_layer_figure_has_axes_a_key_and_hatched_unknown_cells():
    import matplotlib.pyplot as plt

    from warpsplat.products.pictures import LAYER_NAMES, UNKNOWN_HATCH, layer_figure

    p = _picture_products()
    assert np.isnan(p.elevation).any() and np.isfinite(p.elevation).any()
    unknown = {name: np.isnan(getattr(p, name)) for name in ("elevation", "slope", "roughness", "obstacle")}
    unknown.update(classes=p.classes == 255, hazard=(p.hazard & HAZARD_UNKNOWN) > 0)
    for name in LAYER_NAMES:
        fig = layer_figure(p, name)
        (ax,) = _map_axes(fig)
        assert ax.get_ylabel() == "y north [m]" and ax.get_title()
        keys = [a for a in fig.axes if a is not ax]  # a colour bar's axes, or the legend
        assert keys or ax.get_legend() is not None, name
        if ax.get_legend() is not None:
            assert "unknown" in [t.get_text() for t in ax.get_legend().get_texts()]
        assert ax.patch.get_hatch() == UNKNOWN_HATCH  # what a transparent (unknown) cell shows
        image = ax.get_images()[0]
        data = image.get_array()
        rgba = data if data.ndim == 3 else image.to_rgba(data)  # [ny, nx, 4]
        np.testing.assert_array_equal(rgba[..., 3] == 0, unknown[name], err_msg=name)
        _texts_inside(fig)
        plt.close(fig)


@pytest.mark.parametrize("object_label,drawn", [(LANDER, [REGOLITH, LANDER]), (SKY, [REGOLITH])])
def test_the_class_legend_lists_the_classes_the_picture_draws(object_label, drawn):
    """The majority-class picture's legend names each class it draws and the unknown pattern. Gaussians
    whose logits favour sky (a model's labels, views that disagree) take their best surface class
    (gaussian_map.surface_class; here regolith, the others tie): a map draws no sky."""
    import matplotlib.pyplot as plt

    from warpsplat.products.pictures import layer_figure

    fig = layer_figure(_picture_products(object_label), "classes")
    (ax,) = _map_axes(fig)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [CLASS_NAMES[c] for c in drawn] + ["unknown"]
    plt.close(fig)


def test_elevation_scale_spans_the_terrain_not_the_lander():
    import matplotlib.pyplot as plt

    from warpsplat.products.pictures import layer_figure

    p = _picture_products()
    fig = layer_figure(p, "elevation")
    lo, hi = _map_axes(fig)[0].get_images()[0].get_clim()
    terrain = p.elevation[(p.classes == REGOLITH) & np.isfinite(p.elevation)]
    assert (lo, hi) == pytest.approx(tuple(np.percentile(terrain, [2, 98])))
    assert hi < 0.5 and np.nanmax(p.elevation) > 1.4  # the lander (1.5 m) saturates, the terrain has the colours
    plt.close(fig)


def test_dem_error_figure_labels_both_panels_within_the_canvas(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    from warpsplat.products import pictures

    p = _picture_products()
    figs = []
    monkeypatch.setattr(pictures, "save_figure", lambda fig, path: figs.append(fig) or path)
    pictures.dem_error_figure(tmp_path / "e.png", np.where(np.isnan(p.elevation), np.nan, 0.01), p, "title")
    axes = _map_axes(figs[0])
    assert len(axes) == 2 and all(ax.get_ylabel() == "y north [m]" for ax in axes)
    assert "unknown" in [t.get_text() for t in axes[1].get_legend().get_texts()]
    _texts_inside(figs[0])
    plt.close(figs[0])


# -- bad inputs --------------------------------------------------------------------------------------

def test_bad_inputs_name_the_argument():
    xy = lattice(-0.2, 0.2, -0.2, 0.2)
    gmap = to_map(surface_gaussians(xy, np.zeros(len(xy))))
    for bad in (0, -0.05, float("nan")):
        with pytest.raises(ValueError, match="cell_size"):
            map_products(gmap, cell_size=bad)
    with pytest.raises(TypeError, match="cell_size"):
        map_products(gmap, cell_size="5cm")
    with pytest.raises(ValueError, match="holds no Gaussians"):
        map_products(GaussianMap(), cell_size=0.05)
    with pytest.raises(ValueError, match="rock_height"):
        HazardConfig(rock_height=0)
    with pytest.raises(ValueError, match="keep_out_min_gaussians"):
        HazardConfig(keep_out_min_gaussians=0)
    with pytest.raises(ValueError, match="extent"):
        map_products(gmap, extent=(1.0, 0.0, 0.0, 1.0))


# -- which surface the elevation is read from ------------------------------------------------------

def test_means_then_density_takes_the_means_where_a_cell_holds_one_and_the_density_elsewhere(tmp_path):
    # a plane at 0.1 m sampled every 4 cm, and one bump: a Gaussian 5 cm up in the middle of a 10 cm cell
    xy = lattice(-1, 1, -1, 1, step=0.08)
    gmap = to_map(surface_gaussians(xy, np.full(len(xy), 0.1)),
                  surface_gaussians(np.array([[0.025, 0.025]]), np.array([0.15]), label=ROCK))
    grid = Grid(-0.6, -0.6, 0.05, 24, 24)
    means = map_products(gmap, grid=grid, surface="means")
    density = map_products(gmap, grid=grid, surface="density")
    both = map_products(gmap, grid=grid)  # the export's default
    assert both.surface == DEM_SURFACE == "means+density" and means.surface == "means"
    has_mean = np.isfinite(means.elevation)
    assert 0.1 < has_mean.mean() < 0.9  # 8 cm spacing, 5 cm cells: some cells hold no mean
    np.testing.assert_array_equal(both.elevation[has_mean], means.elevation[has_mean])
    np.testing.assert_array_equal(both.elevation[~has_mean], density.elevation[~has_mean])
    np.testing.assert_array_equal(both.classes[has_mean], means.classes[has_mean])
    np.testing.assert_array_equal(both.coverage, density.coverage)  # the composited opacity, everywhere
    bump = grid.cell_of(np.array([[0.025, 0.025]]))[0][0]
    assert both.elevation.reshape(-1)[bump] == pytest.approx((0.1 + 0.15) / 2)  # the mean of the two means there
    assert np.isfinite(both.elevation).sum() >= np.isfinite(density.elevation).sum()
    side = write_products(tmp_path / "dem", both)["dem.json"]
    card = json.loads(side.read_text())
    assert set(SURFACE_RULES) == set(DEM_SURFACES)
    assert card["surface"] == "means+density" and "means" in card["surface_rule"] and "density" in card["surface_rule"]
    with pytest.raises(ValueError, match="surface must be one of means\\+density, means, density"):
        map_products(gmap, grid=grid, surface="mesh")


# -- the evaluation's DEM path ---------------------------------------------------------------------

def test_eval_dem_error_and_lac_use_the_product_rasters():
    from warpsplat.dem import Dem
    from warpsplat.eval.surface_metrics import dem_error, lac_grid, lac_map_score, lac_score_of_raster

    ys, xs = np.mgrid[0:21, 0:31] * 0.1
    dem = Dem(0.2 * xs - 0.1 * ys, 0.0, 0.0, 0.1)  # a tilted plane, exact under bilinear sampling
    grid = Grid(0.5, 0.4, 0.05, 20, 12)
    c = grid.centres()
    height = 0.2 * c[..., 0] - 0.1 * c[..., 1] + 0.02
    height[3, 4] = np.nan
    err, summary = dem_error(height, grid, dem)
    assert np.isnan(err[3, 4]) and summary["n_cells"] == grid.nx * grid.ny - 1
    assert summary["mean_abs_error"] == pytest.approx(0.02, abs=1e-12) and summary["rmse"] == pytest.approx(0.02, abs=1e-12)
    rng = np.random.default_rng(5)
    rec = np.column_stack([rng.uniform(0, 3, 4000), rng.uniform(0, 2, 4000), np.zeros(4000)])
    rec[:, 2] = 0.2 * rec[:, 0] - 0.1 * rec[:, 1] + rng.normal(0, 0.15, 4000)
    cells = lac_grid(dem)
    by_points = lac_map_score(rec, dem)
    by_raster = lac_score_of_raster(rasterize_points(rec, np.zeros(4000, int), cells, 1).height, cells, dem)
    assert by_points == by_raster and 0 < by_points.score < 1
