"""The top-down figure: its raster against a per-cell loop, and the ground truth read a chunk at a time
(never the whole cloud) drawing the same picture as one pass over all of it."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from chunk_helpers import record_chunk_reads

from warpsplat.constants import CLASS_COLORS, FIGURE_HEIGHT_BINS, SKY
from warpsplat.dataset import TraverseDataset
from warpsplat.eval import figures
from warpsplat.eval.ground_truth import ground_truth_chunks
from warpsplat.eval.surface_metrics import PointChunks


def _cloud(n: int = 600, seed: int = 0):
    rng = np.random.default_rng(seed)
    xyz = np.stack([rng.uniform(-1.0, 3.0, n), rng.uniform(0.0, 2.0, n), rng.normal(0.0, 0.3, n)], 1)
    return xyz, rng.integers(0, len(CLASS_COLORS), n)


def _reference_raster(xyz, labels, extent, cell, z_range, point_cells):
    """Plain loops: each cell's highest covering point, its class colour times the height shade."""
    xmin, ymin, xmax, ymax = extent
    nx, ny = int(np.ceil((xmax - xmin) / cell)), int(np.ceil((ymax - ymin) / cell))
    top = {}
    r = point_cells // 2
    for (x, y, z), lab in zip(xyz.tolist(), labels.tolist()):
        i0, j0 = int(np.floor((y - ymin) / cell)), int(np.floor((x - xmin) / cell))
        for i in range(i0 - r, i0 + r + 1):
            for j in range(j0 - r, j0 + r + 1):
                if 0 <= i < ny and 0 <= j < nx and ((i, j) not in top or z > top[i, j][0]):
                    top[i, j] = (z, lab)
    image = np.full((ny, nx, 3), figures.BACKGROUND)
    lo, hi = z_range
    for (i, j), (z, lab) in top.items():
        shade = 0.45 + 0.55 * min(max((z - lo) / (hi - lo), 0.0), 1.0)
        image[i, j] = np.asarray(CLASS_COLORS[lab], np.float64) / 255.0 * shade
    return image


@pytest.mark.parametrize("point_cells", [1, 3])
def test_top_down_raster_keeps_each_cells_highest_point(point_cells):
    xyz, labels = _cloud(n=80)
    extent, cell, z_range = (-0.5, 0.2, 2.5, 1.9), 0.1, (-0.4, 0.4)  # some points fall outside the extent
    got = figures.top_down_raster(xyz, labels, extent, cell, z_range, point_cells)
    want = _reference_raster(xyz, labels, extent, cell, z_range, point_cells)
    assert got.shape == want.shape == (17, 30, 3)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert (got == figures.BACKGROUND).all(-1).any() and not (got == figures.BACKGROUND).all(-1).all()


def test_empty_cells_look_unlike_any_height_of_any_class():
    """An empty cell (no ground-truth sample, nothing mapped) is not confused with low (dark) terrain:
    every class a map holds, at its darkest and lightest shade, differs from it by a clear margin."""
    for k, colour in enumerate(CLASS_COLORS):
        if k == SKY:  # never seen from above
            continue
        for shade in (figures.SHADE_LOW, 1.0):
            assert np.abs(np.asarray(colour) / 255.0 * shade - figures.BACKGROUND).max() > 0.3, (k, shade)


@pytest.mark.parametrize("point_cells", [1, 3])
def test_a_raster_filled_chunk_by_chunk_equals_one_pass(point_cells):
    xyz, labels = _cloud(seed=1)
    extent, cell, z_range = (-1.0, 0.0, 3.0, 2.0), 0.07, (-0.5, 0.5)
    chunked = figures.TopDownRaster(extent, cell, point_cells)
    for part, lab in PointChunks.from_array(xyz, labels, chunk_points=53):
        assert len(part) <= 53
        chunked.add(part, lab)
    np.testing.assert_array_equal(chunked.image(z_range), figures.top_down_raster(xyz, labels, extent, cell, z_range,
                                                                                  point_cells))


@pytest.mark.parametrize("tail", [1, 5])  # normal heights, and cubed ones (sparse tails: gaps between samples)
def test_height_percentiles_from_chunks_match_numpy_within_a_bin(tail):
    xyz, labels = _cloud(n=5000, seed=2)
    xyz[:, 2] = xyz[:, 2] ** tail
    lo, hi = xyz[:, 2].min(), xyz[:, 2].max()
    one = figures.HeightHistogram(lo, hi).add(xyz[:, 2]).percentiles((2, 50, 98))
    many = figures.HeightHistogram(lo, hi)
    for part, _ in PointChunks.from_array(xyz, labels, chunk_points=333):
        many.add(part[:, 2])
    assert one == many.percentiles((2, 50, 98))  # integer bin counts: the same however the samples are split
    np.testing.assert_allclose(one, np.percentile(xyz[:, 2], [2, 50, 98]), rtol=0,
                               atol=(hi - lo) / FIGURE_HEIGHT_BINS)
    assert figures.HeightHistogram(1.0, 1.0).add(xyz[:, 2]).percentiles() == (1.0, 1.0)  # flat

def test_the_top_down_figure_reads_the_ground_truth_a_chunk_at_a_time(tiny_traverse, tmp_path, monkeypatch):
    ds = TraverseDataset(tiny_traverse)
    cols = ds.gt_point_columns()
    whole = (np.stack([cols[k] for k in "xyz"], 1), np.asarray(cols["label"]))  # [M, 3], [M]
    chunks = ground_truth_chunks(ds)
    chunks.chunk_points = len(chunks) // 5 + 1
    sizes = record_chunk_reads(monkeypatch)
    cams = ds.c2w[:, :2, 3].numpy()
    rec = [("reconstruction", whole[0][::7], whole[1][::7])]
    spacing = 1.5 * float(ds.meta["gt_points"]["spacing"])
    figures.top_down_figure(tmp_path / "chunked.png", chunks, rec, cams, cams[1::2], "tiny", spacing)
    assert len(sizes) == 5 * 2 and max(sizes) <= chunks.chunk_points  # two passes (bounds; raster) of 5 chunks
    figures.top_down_figure(tmp_path / "whole.png", whole, rec, cams, cams[1::2], "tiny", spacing)
    chunked, one_pass = (cv2.imread(str(tmp_path / f"{n}.png")) for n in ("chunked", "whole"))
    assert chunked is not None and chunked.shape == one_pass.shape
    np.testing.assert_array_equal(chunked, one_pass)


@pytest.mark.parametrize("sky", [False, True])
def test_the_top_down_legend_lists_sky_only_where_a_map_holds_it(tmp_path, monkeypatch, sky):
    """The ground truth holds no sky, nor does a map of ground-truth labels; a model's labels can leave
    mapped Gaussians most likely sky, drawn in the sky's colour, and then the legend names it."""
    from warpsplat.constants import CLASS_NAMES

    xyz, labels = _cloud()
    gt_labels = np.where(labels == SKY, 0, labels)
    mapped = labels if sky else gt_labels
    assert (SKY in mapped) == sky
    figs = []
    monkeypatch.setattr(figures, "save_figure", lambda fig, path: figs.append(fig) or path)
    figures.top_down_figure(tmp_path / "t.png", (xyz, gt_labels), [("map", xyz, mapped)], xyz[:3, :2])
    entries = [t.get_text() for t in figs[0].legends[0].get_texts()]
    assert (CLASS_NAMES[SKY] in entries) == sky
    assert set(CLASS_NAMES) - {CLASS_NAMES[SKY]} <= set(entries)


def test_the_depth_error_bar_shows_that_larger_errors_saturate(tmp_path, monkeypatch):
    """Errors beyond the error scale's top take its colour: the bar ends in an arrow (extend "max")."""
    from warpsplat.constants import FIGURE_DEPTH_ERROR_MAX

    gt = np.full((6, 8), 5.0)
    pred = gt + np.linspace(0.0, 3 * FIGURE_DEPTH_ERROR_MAX, gt.size).reshape(gt.shape)
    figs = []
    monkeypatch.setattr(figures, "save_figure", lambda fig, path, dpi=None: figs.append(fig) or path)
    figures.depth_error_figure(tmp_path / "d.png", [("view 0", gt, {"3DGS": pred})], 20.0, "t")
    bars = {im.colorbar.ax.get_xlabel(): im.colorbar for ax in figs[0].axes for im in ax.get_images()
            if im.colorbar is not None}
    assert bars["|depth error| [m]"].extend == "max" and bars["depth [m]"].extend == "neither"
