"""StereoBM (``"bm"``) on the synthetic rectified pair of test_depth_sgbm (known depth, an occluding box,
a flat patch), through the trust filters it shares with SGBM; the shared filters and bad inputs."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from test_depth_sgbm import BASELINE, FLAT, FX, H, W, _near_depth_edge, make_frame, synthetic_pair
from warpsplat.perception.block_matching import BMDepth, SGBMDepth
from warpsplat.perception.depth import make_depth_estimator
from warpsplat.perception.stereo_filters import left_right_consistent


@pytest.fixture(scope="module")
def bm_result():
    left, right, d_gt, occluded, out_of_view, flat = synthetic_pair()
    est = BMDepth(min_depth=0.75)
    return est(make_frame(left, right)).numpy(), d_gt, occluded, out_of_view, flat, est.block_size


def test_bm_recovers_known_depth(bm_result):
    depth, d_gt, occluded, out_of_view, flat, block = bm_result
    assert depth.dtype == np.float32 and depth.shape == (H, W)
    z_gt = FX * BASELINE / d_gt
    valid = np.isfinite(depth)
    edge = _near_depth_edge(d_gt, occluded, r=block // 2)  # BM's 9 px blocks fatten edges by up to half a block
    interior = valid & ~edge
    rel = np.abs(depth - z_gt) / z_gt
    # BM interpolates the SAD minimum to 1/16 px: on clean texture within half a pixel of disparity
    assert np.mean(rel[interior] <= 0.5 / d_gt[interior]) > 0.95
    assert np.median(rel[valid]) < 0.01
    assert (interior & (rel > 2.0 / d_gt)).sum() <= 0.001 * interior.sum()
    # BM has no smoothness term, so uniqueness and speckle filters reject more than SGBM's (> 0.9): > 0.75
    matchable = ~occluded & ~out_of_view & ~flat & ~edge
    assert valid[matchable].mean() > 0.75


def test_bm_gives_no_value_where_unsure(bm_result):
    depth, d_gt, occluded, out_of_view, flat, block = bm_result
    valid = np.isfinite(depth)
    assert valid[occluded].mean() < 0.1
    assert valid[out_of_view].mean() < 0.05
    r = block // 2 + 1  # the texture window reaches block // 2 px into the patch
    inner_flat = np.zeros_like(flat)
    inner_flat[FLAT[2] + r : FLAT[3] - r, FLAT[0] + r : FLAT[1] - r] = True
    assert inner_flat.sum() > 100 and not valid[inner_flat].any()


def test_bm_and_sgbm_share_the_filters():
    """Both run the same trust pipeline: with the filters off (no texture minimum, huge left-right
    tolerance) more pixels keep a value than with them on, for each matcher."""
    left, right, *_ = synthetic_pair()
    frame = make_frame(left, right)
    for cls in (BMDepth, SGBMDepth):
        on = np.isfinite(cls(min_depth=0.75)(frame).numpy()).sum()
        off = np.isfinite(cls(min_depth=0.75, min_texture=0.0, lr_max_diff=1e6)(frame).numpy()).sum()
        assert off > on > 0


def test_left_right_check_torch_equals_numpy():
    rng = np.random.default_rng(3)
    dl = rng.uniform(0, 6, (4, 10)).astype(np.float32)
    dr = rng.uniform(0, 6, (4, 10)).astype(np.float32)
    dl[rng.random(dl.shape) < 0.2] = np.nan
    got = left_right_consistent(torch.from_numpy(dl), torch.from_numpy(dr), 0.7)
    assert isinstance(got, torch.Tensor)
    np.testing.assert_array_equal(got.numpy(), left_right_consistent(dl, dr, 0.7))


def test_bm_bad_inputs_name_the_argument():
    left, right, *_ = synthetic_pair(noise=0.0)
    bm = make_depth_estimator("bm")
    assert isinstance(bm, BMDepth)
    with pytest.raises(ValueError, match="right"):
        bm(make_frame(left, None))
    with pytest.raises(ValueError, match="right"):
        bm(make_frame(left, right[:, :-8]))  # mismatched sizes
    grey = make_frame(left, right)
    grey.rgb = torch.from_numpy(left)  # a grey [H, W] image instead of RGB
    with pytest.raises(ValueError, match="rgb"):
        bm(grey)
    with pytest.raises(ValueError, match="baseline"):
        bm(make_frame(left, right, baseline=0.0))
    with pytest.raises(ValueError, match="block_size"):
        BMDepth(block_size=3)  # StereoBM needs >= 5
