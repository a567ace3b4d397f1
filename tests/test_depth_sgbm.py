"""Depth and semantic sources of the front-end: SGBM on a synthetic rectified pair with known depth,
the ground-truth sources, the registries, and bad inputs.

The stereo pair is built here (no simulator): a random-texture background plane whose disparity grows
linearly down the image (a tilted ground, ``d = fx B / Z``), a fronto-parallel box in front of it that
occludes part of the background in the right view, and a flat grey patch on the background. The right
image pixel ``(u, v)`` shows the left image's surface point at ``(u + d, v)``.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from warpsplat.camera import intrinsics
from warpsplat.constants import NUM_CLASSES
from warpsplat.frame import Frame
from warpsplat.perception.depth import (
    GroundTruthDepth,
    SGBMDepth,
    left_right_consistent,
    make_depth_estimator,
)
from warpsplat.perception.semantics import GroundTruthSemantics, make_semantic_source

H, W = 96, 160
FX, BASELINE = 120.0, 0.25  # fx * B = 30 px m
BOX = (100, 136, 24, 72)  # foreground box in the left image: columns [u0, u1), rows [v0, v1)
BOX_DEPTH = 0.8  # m -> disparity 37.5 px
FLAT = (40, 66, 74, 92)  # textureless patch on the background: columns [u0, u1), rows [v0, v1)


def _texture(rng, shape):
    """Smooth random texture (grey levels), smooth enough for linear resampling to stay faithful."""
    t = cv2.GaussianBlur(rng.uniform(0, 255, shape).astype(np.float32), (0, 0), 1.0)
    return np.clip((t - t.mean()) / t.std() * 40 + 128, 0, 255).astype(np.float32)


def synthetic_pair(seed=0, noise=1.0):
    """Left/right grey images, ground-truth left disparity and masks of the synthetic scene."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:H, 0:W].astype(np.float32)
    d_bg = 12.0 + 8.0 * (v + 0.5) / H  # [H, W], 12..20 px: depth 2.5..1.5 m
    d_box = FX * BASELINE / BOX_DEPTH
    bg, box = _texture(rng, (H, W + 64)), _texture(rng, (H, W + 64))
    bg[FLAT[2] : FLAT[3], FLAT[0] : FLAT[1]] = 128.0  # flat patch, attached to the background plane

    def in_box(x):
        return (x >= BOX[0]) & (x < BOX[1]) & (v >= BOX[2]) & (v < BOX[3])

    def look(tex, x):
        return cv2.remap(tex, x, v, cv2.INTER_LINEAR)

    box_left, box_right = in_box(u), in_box(u + d_box)
    left = np.where(box_left, look(box, u), look(bg, u))
    right = np.where(box_right, look(box, u + d_box), look(bg, u + d_bg))
    d_gt = np.where(box_left, d_box, d_bg)
    occluded = ~box_left & in_box(u - d_bg + d_box)  # background seen on the left, hidden by the box on the right
    out_of_view = u - d_gt < 0  # the match falls left of the right image
    flat = np.zeros((H, W), bool)
    flat[FLAT[2] : FLAT[3], FLAT[0] : FLAT[1]] = True
    to_u8 = lambda img: np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)  # noqa: E731
    return to_u8(left), to_u8(right), d_gt, occluded, out_of_view, flat


def make_frame(left, right, baseline=BASELINE, depth=None, labels=None):
    rgb = lambda g: torch.from_numpy(np.repeat(g[..., None], 3, axis=2)) if g is not None else None  # noqa: E731
    return Frame(
        index=3, rgb=rgb(left), c2w=torch.eye(4), K=intrinsics(FX, FX, W / 2, H / 2), right=rgb(right),
        baseline=baseline, depth=depth, labels=labels,
    )


@pytest.fixture(scope="module")
def sgbm_result():
    left, right, d_gt, occluded, out_of_view, flat = synthetic_pair()
    depth = SGBMDepth(min_depth=0.75)(make_frame(left, right)).numpy()  # search to 40 px -> 48
    return depth, d_gt, occluded, out_of_view, flat


def _near_depth_edge(d_gt, occluded, r=2):
    """Pixels within ``r`` px of a disparity jump or an occlusion (where block matching fattens edges)."""
    jump = occluded.copy()
    jump[:, 1:] |= np.abs(np.diff(d_gt, axis=1)) > 1
    jump[1:, :] |= np.abs(np.diff(d_gt, axis=0)) > 1
    return cv2.dilate(jump.astype(np.uint8), np.ones((2 * r + 1, 2 * r + 1), np.uint8)) > 0


def test_sgbm_recovers_known_depth(sgbm_result):
    depth, d_gt, occluded, out_of_view, flat = sgbm_result
    assert depth.dtype == np.float32 and depth.shape == (H, W)
    z_gt = FX * BASELINE / d_gt
    valid = np.isfinite(depth)
    interior = valid & ~_near_depth_edge(d_gt, occluded)
    rel = np.abs(depth - z_gt) / z_gt
    # Subpixel SGBM (1/16 px, parabola fit) is good to about half a pixel of disparity on clean
    # texture; to first order that is a relative depth error of 0.5 px / d (d = 12..37.5 px here).
    assert np.mean(rel[interior] <= 0.5 / d_gt[interior]) > 0.95
    assert np.median(rel[valid]) < 0.01
    # errors beyond 2 px of disparity happen only at the box's edges (foreground fattening)
    assert not (interior & (rel > 2.0 / d_gt)).any()
    # most pixels that can be matched at all get a value
    matchable = ~occluded & ~out_of_view & ~flat & ~_near_depth_edge(d_gt, occluded)
    assert valid[matchable].mean() > 0.9


def test_sgbm_gives_no_value_where_unsure(sgbm_result):
    depth, d_gt, occluded, out_of_view, flat = sgbm_result
    valid = np.isfinite(depth)
    assert occluded.sum() > 800 and out_of_view.sum() > 1000 and flat.sum() > 400  # the regions are real
    assert valid[occluded].mean() < 0.1  # the left-right check rejects what the right camera cannot see
    assert valid[out_of_view].mean() < 0.05
    r = 3  # the texture window (5 px) reaches 2 px into the patch; keep a 3 px margin
    inner_flat = np.zeros_like(flat)
    inner_flat[FLAT[2] + r : FLAT[3] - r, FLAT[0] + r : FLAT[1] - r] = True
    assert not valid[inner_flat].any()


def test_left_right_check_against_a_pixel_loop():
    rng = np.random.default_rng(1)
    d_left = rng.uniform(0, 8, (5, 12)).astype(np.float32)
    d_left[rng.random(d_left.shape) < 0.2] = np.nan
    d_right = rng.uniform(0, 8, (5, 12)).astype(np.float32)
    d_right[rng.random(d_right.shape) < 0.2] = np.nan
    got = left_right_consistent(d_left, d_right, 1.0)
    ref = np.zeros_like(got)
    for v in range(5):
        for u in range(12):
            d = d_left[v, u]
            if np.isnan(d):
                continue
            ur = int(np.rint(u - d))
            ref[v, u] = 0 <= ur < 12 and not np.isnan(d_right[v, ur]) and abs(d - d_right[v, ur]) <= 1.0
    np.testing.assert_array_equal(got, ref)
    assert 0 < got.sum() < got.size


def test_sgbm_bad_inputs_name_the_field():
    left, right, *_ = synthetic_pair(noise=0.0)
    sgbm = SGBMDepth()
    with pytest.raises(ValueError, match="right"):
        sgbm(make_frame(left, None))
    with pytest.raises(ValueError, match="baseline"):
        sgbm(make_frame(left, right, baseline=None))
    with pytest.raises(ValueError, match="baseline"):
        sgbm(make_frame(left, right, baseline=-0.1))
    with pytest.raises(TypeError, match="frame"):
        sgbm(left)
    with pytest.raises(ValueError, match="num_disparities"):
        SGBMDepth(num_disparities=40)
    with pytest.raises(ValueError, match="block_size"):
        SGBMDepth(block_size=4)


def test_ground_truth_depth_turns_no_value_into_nan():
    left, right, *_ = synthetic_pair(noise=0.0)
    depth = torch.full((H, W), 3.0)
    depth[0, 0], depth[0, 1], depth[0, 2], depth[0, 3] = 0.0, float("inf"), float("nan"), -1.0
    out = GroundTruthDepth()(make_frame(left, right, depth=depth))
    assert out.dtype == torch.float32 and torch.isnan(out[0, :4]).all()
    assert (out[0, 4:] == 3.0).all() and (out[1:] == 3.0).all()
    with pytest.raises(ValueError, match="depth"):
        GroundTruthDepth()(make_frame(left, right))


def test_ground_truth_semantics_one_hot():
    left, right, *_ = synthetic_pair(noise=0.0)
    labels = torch.from_numpy(np.random.default_rng(2).integers(0, NUM_CLASSES, (H, W)).astype(np.uint8))
    sem = GroundTruthSemantics()(make_frame(left, right, labels=labels))
    assert torch.equal(sem.labels, labels)
    assert sem.probs.shape == (H, W, NUM_CLASSES) and sem.probs.dtype == torch.float32
    assert torch.equal(sem.probs.argmax(-1), labels.long()) and (sem.probs.sum(-1) == 1).all()
    assert set(sem.probs.unique().tolist()) == {0.0, 1.0}
    with pytest.raises(ValueError, match="labels"):
        GroundTruthSemantics()(make_frame(left, right))
    with pytest.raises(ValueError, match="labels"):
        GroundTruthSemantics()(make_frame(left, right, labels=torch.full((H, W), NUM_CLASSES, dtype=torch.uint8)))


def test_registries():
    assert isinstance(make_depth_estimator("gt"), GroundTruthDepth)
    sgbm = make_depth_estimator("sgbm", block_size=7)
    assert isinstance(sgbm, SGBMDepth) and sgbm.block_size == 7
    assert isinstance(make_semantic_source("gt"), GroundTruthSemantics)
    with pytest.raises(ValueError, match="depth source"):
        make_depth_estimator("lidar")
    with pytest.raises(ValueError, match="semantic source must be one of"):
        make_semantic_source("segformer")
