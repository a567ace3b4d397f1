"""Shared pictures: class colours against a per-pixel lookup of CLASS_COLORS, the depth colour map's
no-depth colour, and a contact sheet read back from its PNG (size from figsize x dpi, label colours)."""

from __future__ import annotations

import cv2
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import to_rgba

from warpsplat.constants import CLASS_COLORS, NO_MAP_COLOR, REGOLITH, ROCK
from warpsplat.viz import colour_labels, contact_sheet, depth_colormap


def test_colour_labels_looks_up_each_class_and_clips_unknown_ids():
    rng = np.random.default_rng(0)
    labels = rng.integers(-3, len(CLASS_COLORS) + 3, (7, 9))
    out = colour_labels(labels)
    assert out.shape == (7, 9, 3) and out.dtype == np.uint8
    for (i, j), c in np.ndenumerate(labels):
        assert tuple(out[i, j]) == tuple(CLASS_COLORS[min(max(c, 0), len(CLASS_COLORS) - 1)])
    assert (labels < 0).any() and (labels >= len(CLASS_COLORS)).any()  # both clipped sides occur


def test_depth_colormap_paints_missing_depth_in_the_given_colour_only():
    black, grey = depth_colormap(), depth_colormap(bad="0.6")
    assert black(np.nan) == to_rgba("black") and grey(np.nan) == to_rgba("0.6")
    values = np.linspace(0.0, 1.0, 11)
    np.testing.assert_array_equal(black(values), grey(values))  # finite depths do not depend on it
    assert len({tuple(c) for c in black(values)}) == 11  # and they are told apart


def test_contact_sheet_writes_a_png_with_the_label_colours(tmp_path):
    rng = np.random.default_rng(1)
    h, w = 24, 32
    rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    depth = rng.uniform(0.5, 10.0, (h, w))
    depth[:4] = np.inf  # sky
    labels = np.full((h, w), ROCK)
    open_figures = len(plt.get_fignums())
    path = contact_sheet(tmp_path / "sheet.png", [("frame 0", rgb, depth, labels)], "title", max_depth=10.0)
    assert len(plt.get_fignums()) == open_figures  # saved and closed
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)[..., ::-1]  # RGB
    assert image.shape[:2] == (round((2.5 + 0.9) * 110), round(10.5 * 110))  # figsize x dpi
    count = {c: int((image == np.asarray(CLASS_COLORS[c], np.uint8)).all(axis=-1).sum()) for c in (ROCK, REGOLITH)}
    # the label panel is all rock; the legend holds one small patch of each class
    assert count[ROCK] > 2000 and count[ROCK] > 10 * count[REGOLITH]
    assert _count(image, NO_MAP_COLOR) == 0  # ground truth has no "no map here" pixels


def _count(image: np.ndarray, colour) -> int:
    return int((image == np.asarray(colour, np.uint8)).all(axis=-1).sum())


def test_a_rendered_row_paints_no_map_pixels_in_their_own_colour_in_every_panel(tmp_path):
    h, w = 24, 32
    rgb = np.zeros((h, w, 3), np.uint8)  # a render's background is black, like the ground truth's sky
    depth = np.full((h, w), 5.0)
    labels = np.full((h, w), ROCK)
    empty = np.zeros((h, w), bool)
    empty[:, : w // 2] = True  # the left half of the view shows no map
    depth[empty] = np.inf
    image = cv2.imread(str(contact_sheet(tmp_path / "r.png", [("view", rgb, depth, labels, empty)], "t")))[..., ::-1]
    no_map, rock = _count(image, NO_MAP_COLOR), _count(image, CLASS_COLORS[ROCK])
    # three panels half covered against one label panel half rock (plus a legend patch each)
    assert 2.0 * rock < no_map < 4.0 * rock, (no_map, rock)
