"""Rock recall by size and range (issue 28): the ground-truth rocks of synthetic frames (discs of rock of
known metric size at known depth), a model's recall per bin by hand, the tables, and the split's depth."""

import math

import numpy as np
import pytest
import torch

from warpsplat.constants import REGOLITH, ROCK, SKY
from warpsplat.perception.segmentation.bench import rock_distribution_table, rock_recall_table
from warpsplat.perception.segmentation.data import load_split
from warpsplat.perception.segmentation.rock_recall import RANGE_BINS, SIZE_BINS, RockRecall, rock_distribution
from warpsplat.perception.segmentation.rocks import frame_rocks, split_rocks

H, W, F = 60, 100, 100.0  # px, px, focal length px


def disc(cx, cy, r):
    """Pixels whose centres lie within r of (cx, cy).  # [H, W] bool"""
    y, x = np.mgrid[0:H, 0:W] + 0.5
    return (x - cx) ** 2 + (y - cy) ** 2 <= r * r


# (centre x, centre y, radius px, depth m): diameter about 2 r z / F
DISCS = {"A": (15, 15, 6, 1.5),    # 0.18 m at 1.5 m: 10-20 cm, < 5 m
         "B": (40, 12, 4, 8.0),    # 0.64 m at 8 m: >= 20 cm, 5-10 m
         "C": (60, 10, 3, 12.0),   # 0.72 m at 12 m: >= 20 cm, >= 10 m
         "D": (80, 10, 2, 2.0),    # 0.08 m at 2 m: < 10 cm, < 5 m
         "G": (20, 40, 8, 3.0)}    # 0.48 m at 3 m: >= 20 cm, < 5 m


def scene():
    """Labels [H, W], depth [H, W] and the masks of the discs A, B, C, D, G, the pair P (far) / Q (near)
    overlapping with a depth step of 1 m at 3 m, and E cut by the left border."""
    labels = np.full((H, W), REGOLITH, np.uint8)
    labels[:3, 90:] = SKY
    depth = np.full((H, W), 20.0, np.float32)
    depth[:3, 90:] = np.inf
    masks = {}
    for name, (cx, cy, r, z) in DISCS.items():
        masks[name] = disc(cx, cy, r)
    far, near = disc(60, 40, 5), disc(66, 40, 5)
    masks["P"], masks["Q"] = far & ~near, near  # Q hides part of P
    masks["E"] = disc(0, 50, 3)  # half outside the image
    z = {**{k: v[3] for k, v in DISCS.items()}, "P": 4.0, "Q": 3.0, "E": 2.0}
    for name, m in masks.items():
        labels[m], depth[m] = ROCK, z[name]
    return labels, depth, masks, z


def by_mask(rocks, masks):
    """The rock whose pixels are each mask's, by name."""
    out = {}
    for name, m in masks.items():
        ids = set(rocks.rock[np.isin(rocks.pixels, np.flatnonzero(m))].tolist())
        assert len(ids) == 1 and (rocks.rock == ids.pop()).sum() == m.sum(), name
        out[name] = int(rocks.rock[np.searchsorted(rocks.pixels, np.flatnonzero(m)[0])])
    return out


def test_discs_give_their_rocks_diameters_and_ranges():
    labels, depth, masks, z = scene()
    rocks = frame_rocks(labels, depth, F, F)
    assert len(rocks) == 8  # P and Q touch, but 1 m apart in depth: two rocks
    ids = by_mask(rocks, masks)
    for name, m in masks.items():
        n, i = int(m.sum()), ids[name]
        assert rocks.diameter[i] == pytest.approx(math.sqrt(4 * n / math.pi) * z[name] / F)
        assert rocks.range[i] == pytest.approx(z[name])
        assert rocks.border[i] == (name == "E")
    for name, (_, _, r, zz) in DISCS.items():  # the metric size drawn, to the digital disc's area
        assert rocks.diameter[ids[name]] == pytest.approx(2 * r * zz / F, rel=0.07)
    merged = frame_rocks(labels, depth, F, F, jump=0.5)  # a 33 % step within the tolerance: one rock
    assert len(merged) == 7


def test_range_is_the_median_depth_and_area_sums_each_pixel():
    labels = np.zeros((4, 6), np.uint8)
    depth = np.ones((4, 6), np.float32)
    labels[1:3, 1:4] = ROCK  # 6 pixels
    depth[1:3, 1:4] = [[2.0, 2.1, 2.2], [2.0, 2.1, 2.25]]  # steps <= 12.5 %: connected
    rocks = frame_rocks(labels, depth, 50.0, 40.0)
    assert len(rocks) == 1 and rocks.range[0] == pytest.approx(2.1)
    area = (2 * 2.0 ** 2 + 2 * 2.1 ** 2 + 2.2 ** 2 + 2.25 ** 2) / (50.0 * 40.0)
    assert rocks.diameter[0] == pytest.approx(math.sqrt(4 * area / math.pi), rel=1e-6)
    assert not rocks.border[0]


def test_recall_per_bin_drops_for_a_missed_disc():
    labels, depth, masks, z = scene()
    rocks = split_rocks(labels[None], depth[None], np.array([[F, F]]))
    pred = labels.copy()
    pred[masks["B"]] = REGOLITH  # B missed
    half = masks["A"] & (np.mgrid[0:H, 0:W][1] < 15)  # A's left half missed
    pred[half] = REGOLITH
    acc = RockRecall(rocks)
    acc.update(0, torch.from_numpy(pred)[None])
    out = acc.compute()
    cells = {(c["size"], c["range"]): c for c in out["rock_recall"]}
    assert len(cells) == len(SIZE_BINS) * len(RANGE_BINS) == 9
    n = {k: int(m.sum()) for k, m in masks.items()}
    # 10-20 cm: A only (P: about 56 px at 4 m, 0.34 m; Q: 0.30 m; E: a half disc at 2 m, 0.08 m)
    a = cells[("10-20 cm", "< 5 m")]
    assert (a["rocks"], a["cut"], a["pixels"]) == (1, 0, n["A"])
    assert a["recall"] == pytest.approx((n["A"] - half.sum()) / n["A"])
    assert cells[(">= 20 cm", "5-10 m")]["recall"] == 0.0 and cells[(">= 20 cm", "5-10 m")]["rocks"] == 1
    assert cells[(">= 20 cm", ">= 10 m")]["recall"] == 1.0
    assert cells[(">= 20 cm", "< 5 m")]["rocks"] == 3 and cells[(">= 20 cm", "< 5 m")]["recall"] == 1.0
    assert cells[("< 10 cm", "< 5 m")]["rocks"] == 2 and cells[("< 10 cm", "< 5 m")]["cut"] == 1
    assert cells[("< 10 cm", "5-10 m")]["recall"] is None and cells[("< 10 cm", "5-10 m")]["rocks"] == 0
    hazard = out["rock_hazard"]  # >= 20 cm within 10 m: G, P, Q (hit) and B (missed)
    assert hazard["rocks"] == 4
    assert hazard["recall"] == pytest.approx((n["G"] + n["P"] + n["Q"]) / (n["G"] + n["P"] + n["Q"] + n["B"]))


def test_recall_over_batches_of_frames():
    labels, depth, masks, _ = scene()
    labels2, depth2 = np.fliplr(labels).copy(), np.fliplr(depth).copy()
    rocks = split_rocks(np.stack([labels, labels2]), np.stack([depth, depth2]), np.full((2, 2), F))
    assert len(rocks) == 16 and rocks.border.sum() == 2
    pred = torch.from_numpy(np.stack([labels, labels2]))
    pred[1][torch.from_numpy(np.fliplr(masks["B"]).copy())] = REGOLITH  # B missed in the second frame only
    whole, batched = RockRecall(rocks), RockRecall(rocks)
    whole.update(0, pred)
    batched.update(0, pred[:1])
    batched.update(1, pred[1:])
    assert np.array_equal(whole.hits, batched.hits)
    cell = next(c for c in whole.compute()["rock_recall"] if (c["size"], c["range"]) == (">= 20 cm", "5-10 m"))
    assert cell["rocks"] == 2 and cell["recall"] == 0.5
    with pytest.raises(ValueError, match="pred"):
        whole.update(0, pred[:, :10])


def test_distribution_and_tables():
    labels, depth, _, _ = scene()
    dist = rock_distribution(frame_rocks(labels, depth, F, F))
    # < 10 cm: D, E (cut); 10-20 cm: A; >= 20 cm: G, P, Q within 5 m, B at 8 m, C at 12 m
    assert dist["rocks"] == [[2, 0, 0], [1, 0, 0], [3, 1, 1]] and dist["cut"] == [[1, 0, 0], [0, 0, 0], [0, 0, 0]]
    assert dist["per_size"] == [2, 1, 5] and dist["per_range"] == [6, 1, 1] and dist["total"] == 8
    table = rock_distribution_table(dist).splitlines()
    assert table[2] == "| < 10 cm | 2 (1 cut) | 0 (0 cut) | 0 (0 cut) | 2 |"
    assert table[-3] == "| all | 6 | 1 | 1 | 8 (1 cut) |"
    assert dist["hazard"] == {"rocks": 4, "cut": 0}  # G, P, Q, B
    assert table[-1] == "Hazard rocks (>= 20 cm within 10 m): 4 (0 cut)."
    cells = [{"recall": 0.01 * i} for i in range(9)]
    rows = [{"model": "m", "rock_recall": cells, "rock_hazard": {"recall": 0.955}}, {"model": "untrained"}]
    lines = rock_recall_table(rows).splitlines()
    assert lines[0].startswith("| model | < 10 cm, < 5 m | < 10 cm, 5-10 m |") and "hazard (>= 20 cm, < 10 m)" in lines[0]
    assert lines[2] == "| m | 0.0 | 1.0 | 2.0 | 3.0 | 4.0 | 5.0 | 6.0 | 7.0 | 8.0 | 95.5 |"
    assert lines[3] == "| untrained |" + " — |" * 10


def test_load_split_reads_depth_on_request(tiny_spirals):
    from warpsplat.dataset import SpiralsDataset

    plain = load_split(tiny_spirals, "test")
    assert plain.depth is None and plain.focal is None
    split = load_split(tiny_spirals, "test", depth=True)
    seq = SpiralsDataset(tiny_spirals, "test").sequences[0]
    assert torch.equal(split.depth[1], seq.depth(1)) and torch.equal(split.labels, plain.labels)
    assert split.focal[0].tolist() == pytest.approx([float(seq.K[0, 0]), float(seq.K[1, 1])])
    half = load_split(tiny_spirals, "test", size=(32, 24), depth=True)
    assert half.depth.shape == (len(split), 24, 32) and half.focal[0].tolist() == pytest.approx(
        [float(seq.K[0, 0]) / 2, float(seq.K[1, 1]) / 2])
    assert torch.equal(half.depth[0], seq.depth(0)[::2, ::2]) or torch.equal(half.depth[0], seq.depth(0)[1::2, 1::2])
