"""Monocular depth: the sparse scale fit (RANSAC on synthetic data with outliers, triangulation against
known geometry, the whole estimator on a rendered traverse with an oracle network), the transformers
adapter on tiny randomly initialised Depth Anything / GLPN folders (no downloads), the small model's
training loss, and the failure paths."""

from __future__ import annotations

import dataclasses
import json
import warnings

import numpy as np
import pytest
import torch

from warpsplat.camera import look_at
from warpsplat.dataset import TraverseDataset
from warpsplat.eval.depth_metrics import depth_scores
from warpsplat.perception.depth import make_depth_estimator
from warpsplat.perception.mono.adapter import TransformersDepthModel
from warpsplat.perception.mono.estimator import MonoDepth
from warpsplat.perception.mono.hf import transformers
from warpsplat.perception.mono.scale_fit import fit_scale_offset, triangulate
from warpsplat.perception.mono.small_model import build_small_model, save_small_model, ssi_loss


def test_scale_fit_recovers_theta_and_gamma_with_30_percent_outliers():
    rng = np.random.default_rng(0)
    n, theta, gamma = 400, 3.7, 0.42
    d = rng.uniform(0.1, 1.0, n)
    target = theta * d + gamma
    target *= 1 + rng.normal(0, 1e-3, n)  # 0.1 % noise on the inliers
    out = rng.random(n) < 0.3
    target[out] = rng.uniform(0.0, 10.0, out.sum())
    fit = fit_scale_offset(d, target)
    assert fit.ok and abs(fit.theta / theta - 1) < 0.01 and abs(fit.gamma / gamma - 1) < 0.01
    assert 0.6 * n < fit.inliers < 0.75 * n


def test_scale_fit_fails_clearly_with_too_few_inliers():
    rng = np.random.default_rng(1)
    fit = fit_scale_offset(rng.uniform(0, 1, 8), rng.uniform(0, 1, 8))
    assert not fit.ok and np.isnan(fit.theta) and "need" in fit.reason
    noise = fit_scale_offset(rng.uniform(0, 1, 200), rng.uniform(1, 100, 200))  # no affine relation
    assert not noise.ok
    with pytest.raises(ValueError, match="same size"):
        fit_scale_offset(np.zeros(3), np.zeros(4))


def test_triangulation_against_known_points():
    rng = np.random.default_rng(2)
    K = torch.tensor([[100.0, 0, 64], [0, 100.0, 48], [0, 0, 1]])
    c2w0 = look_at((0.0, -1.0, 1.0), (0.0, 5.0, 0.0))
    c2w1 = look_at((0.3, 0.0, 1.1), (0.0, 5.0, 0.0))
    X = np.c_[rng.uniform(-2, 2, 50), rng.uniform(3, 8, 50), rng.uniform(-0.5, 0.5, 50)]

    def project(c2w):
        w2c = torch.linalg.inv(c2w.double()).numpy()
        x = (w2c[:3, :3] @ X.T + w2c[:3, 3:]).T
        return (K.double().numpy() @ x.T).T[:, :2] / x[:, 2:], x[:, 2]

    p0, _ = project(c2w0)
    p1, z1 = project(c2w1)
    z, ok = triangulate(p0, p1, K, c2w0, c2w1)
    assert ok.all()
    np.testing.assert_allclose(z, z1, rtol=1e-6)
    p1_bad = p1.copy()
    p1_bad[:5, 1] += 20  # off the epipolar line: reprojection error
    assert not triangulate(p0, p1_bad, K, c2w0, c2w1)[1][:5].any()


@pytest.fixture(scope="module")
def traverse(tmp_path_factory):
    """A 5-frame traverse at 192x144 (the tiny preset's path; ORB needs more than 64x48 pixels)."""
    from warpsplat.sim.presets import preset
    from warpsplat.sim.simulate import simulate

    cfg = preset("tiny")
    cfg = dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera, width=192, height=144),
                              ground_truth=dataclasses.replace(cfg.ground_truth, point_spacing=0.2))
    return TraverseDataset(simulate(cfg, tmp_path_factory.mktemp("tr") / "data", seed=0, progress=False))


class _Oracle:
    """A 'network' whose output is the frame's inverse depth under an unknown affine map."""

    inverse = True
    theta, gamma = 0.3, 0.05

    def __call__(self, rgb):
        return self.theta / self.frame.depth + self.gamma

    def num_parameters(self):
        return 0


def test_mono_estimator_is_metric_on_a_rendered_traverse(traverse, tmp_path):
    est = MonoDepth(_tiny_da(tmp_path), device="cpu")
    est.net = _Oracle()
    scores = []
    for i in range(len(traverse)):
        f = traverse[i]
        est.net.frame = f
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            d = est(f)
        if i == 0:  # no previous frame: NaN and a warning
            assert torch.isnan(d).all() and "no previous frame" in str(caught[0].message)
            continue
        assert est.last_fit.ok and not caught
        scores.append(depth_scores(d, f.depth))
    # The fit's samples come from 0.5 m of forward motion (little parallax near the focus of expansion),
    # so theta / gamma are only good to a few percent: AbsRel <= 0.1 per frame, median <= 0.05.
    assert all(s.abs_rel < 0.1 and s.delta1 > 0.9 and s.coverage > 0.99 for s in scores)
    assert np.median([s.abs_rel for s in scores]) < 0.05
    # a jump in the sequence (frame 3 after frame 1) is a new start, not a pair to triangulate
    est.reset()
    for i in (1, 3):
        est.net.frame = traverse[i]
        with pytest.warns(RuntimeWarning, match="no previous frame"):
            est(traverse[i])


class _CountingOracle(_Oracle):
    """The oracle, counting the frames it is run on."""

    def __init__(self):
        self.seen = []

    def __call__(self, rgb):
        self.seen.append(self.frame.index)
        return super().__call__(rgb)


def test_mono_network_runs_once_per_frame_and_only_where_a_fit_can_use_it(traverse, tmp_path):
    est = MonoDepth(_tiny_da(tmp_path), device="cpu")
    est.net = _CountingOracle()

    def depth(f):
        est.net.frame = f
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return est(f)

    for i in range(len(traverse)):
        depth(traverse[i])
    assert est.net.seen == list(range(1, len(traverse)))  # the first frame has no fit: not run on it
    # a blank frame has no keypoints to triangulate: no fit, so no network
    est.reset()
    depth(traverse[0])
    blank = traverse[1]
    blank.rgb = torch.zeros_like(blank.rgb)
    d = depth(blank)
    assert torch.isnan(d).all() and est.last_fit.samples == 0 and "triangulated keypoints" in est.last_fit.reason
    assert est.net.seen == list(range(1, len(traverse)))
    depth(traverse[2])  # after a blank frame: nothing to match with, not run either
    depth(traverse[3])
    assert est.net.seen == [*range(1, len(traverse)), 3] and est.last_fit.ok


def _tiny_da(tmp_path):
    path = tmp_path / "da_tiny"
    if not path.is_dir():
        save_small_model(build_small_model("tiny"), path, {"note": "random"})
    return path


def test_adapter_on_tiny_random_depth_anything_dpt_and_glpn(tmp_path):
    T = transformers()
    da = TransformersDepthModel(_tiny_da(tmp_path))
    assert da.inverse and da.multiple == 14 and da.num_parameters() > 0
    rgb = torch.randint(0, 256, (30, 40, 3), dtype=torch.uint8)
    out = da(rgb)
    assert out.shape == (30, 40) and out.dtype == torch.float32 and torch.isfinite(out).all()
    assert da.input_size(30, 40) == (28, 42)
    torch.manual_seed(0)
    glpn = T.GLPNForDepthEstimation(T.GLPNConfig(num_encoder_blocks=4, depths=[1, 1, 1, 1], hidden_sizes=[8, 16, 24, 32],
                                                 num_attention_heads=[1, 1, 1, 1], decoder_hidden_size=16))
    glpn.save_pretrained(str(tmp_path / "glpn"))
    g = TransformersDepthModel(tmp_path / "glpn")
    assert not g.inverse and g.multiple == 32
    assert g(rgb).shape == (30, 40)
    dpt = T.DPTForDepthEstimation(T.DPTConfig(hidden_size=32, num_hidden_layers=4, num_attention_heads=2,
                                              intermediate_size=64, image_size=64, patch_size=16,
                                              backbone_out_indices=[0, 1, 2, 3], neck_hidden_sizes=[8, 16, 24, 32],
                                              fusion_hidden_size=16))
    dpt.save_pretrained(str(tmp_path / "dpt"))
    d = TransformersDepthModel(tmp_path / "dpt")
    assert d.inverse and d.multiple == 32 and d(rgb).shape == (30, 40)
    card = json.loads((tmp_path / "da_tiny" / "card.json").read_text())
    assert card["kind"] == "mono-depth" and card["weights"]["dtype"] == "float16"


def test_mono_registered_and_bad_inputs(tmp_path, traverse):
    est = make_depth_estimator(f"mono:{_tiny_da(tmp_path)}", device="cpu")
    assert isinstance(est, MonoDepth) and est.num_parameters() > 0
    with pytest.warns(RuntimeWarning):
        assert est(traverse[0]).shape == (144, 192)
    with pytest.raises(FileNotFoundError, match="no model folder there"):
        make_depth_estimator(f"mono:{tmp_path / 'missing'}")
    with pytest.raises(ValueError, match="depth source"):
        make_depth_estimator("mono:")
    grey = traverse[1]
    grey.rgb = grey.rgb[..., 0]
    with pytest.raises(ValueError, match="rgb"):
        est(grey)
    with pytest.raises(ValueError, match="min_depth"):
        MonoDepth(_tiny_da(tmp_path), min_depth=30.0)


def test_ssi_loss_is_scale_and_shift_invariant_and_trains():
    g = torch.Generator().manual_seed(0)
    target = torch.rand(2, 6, 7, generator=g)
    valid = torch.rand(2, 6, 7, generator=g) > 0.2
    assert float(ssi_loss(3.0 * target + 0.7, target, valid)) < 1e-5
    assert float(ssi_loss(torch.rand(2, 6, 7, generator=g), target, valid)) > 0.1
    # a few steps on one batch lower the loss of the tiny model
    torch.manual_seed(0)
    model = build_small_model("tiny")
    x = torch.rand(2, 3, 28, 42, generator=g)
    depth = 1.0 + torch.linspace(0, 4, 28).view(1, 28, 1).expand(2, 28, 42)
    opt = torch.optim.Adam(model.parameters(), 1e-3)
    losses = []
    for _ in range(8):
        pred = model(pixel_values=x).predicted_depth
        loss = ssi_loss(torch.nn.functional.interpolate(pred[:, None], (28, 42))[:, 0], 1 / depth, torch.ones_like(depth, dtype=torch.bool))
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.7 * losses[0]
