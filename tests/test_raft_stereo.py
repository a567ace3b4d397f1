"""RAFT-Stereo: shapes, the correlation lookup and convex upsampling against brute-force references, the
reference implementation's parameter layout, a fixed-seed forward, training steps that lower the loss
(and resume exactly), save / load, and the model-folder errors. Tiny configuration, 32x48 images."""

from __future__ import annotations

import functools
import json

import pytest
import torch
import torch.nn.functional as F

from warpsplat.cli import main
from warpsplat.perception.raft_stereo import io
from warpsplat.perception.raft_stereo.config import REFERENCE, REFERENCE_REALTIME, SMALL, TINY, RaftStereoConfig
from warpsplat.perception.raft_stereo.corr import CorrBlock1D
from warpsplat.perception.raft_stereo.model import RAFTStereo, load_reference_state_dict
from warpsplat.perception.raft_stereo.train import disparity_target, sequence_loss, stereo_loss
from warpsplat.perception.depth_training import TrainSettings, train

H, W = 32, 48


def _pair(seed=0, shift=3):
    """A random smooth texture and its copy shifted left by ``shift`` px (constant disparity).  # [1, 3, H, W] x2"""
    g = torch.Generator().manual_seed(seed)
    tex = F.avg_pool2d(torch.rand(1, 3, H, W + 16, generator=g), 3, 1, 1) * 255
    return tex[..., shift:shift + W].contiguous(), tex[..., :W].contiguous()


def test_shapes_train_and_test_mode():
    torch.manual_seed(0)
    model = RAFTStereo(TINY).eval()
    left, right = _pair()
    preds = model(left, right, iters=3)
    assert len(preds) == 3 and all(p.shape == (1, 1, H, W) for p in preds)
    low, up = model(left, right, iters=2, test_mode=True)
    assert low.shape == (1, 2, H // 4, W // 4) and up.shape == (1, 1, H, W)
    assert (low[:, 1] == 0).all()  # the field stays on the epipolar line
    d = model.disparity(left[..., :30, :45], right[..., :30, :45], iters=2)  # not a multiple of 8: padded
    assert d.shape == (1, 30, 45) and d.dtype == torch.float32 and torch.isfinite(d).all()


def test_fixed_seed_forward_is_reproducible_and_batch_independent():
    left, right = _pair(1)
    outs = []
    for _ in range(2):
        torch.manual_seed(123)
        outs.append(RAFTStereo(TINY).eval().disparity(left, right, iters=3))
    torch.testing.assert_close(outs[0], outs[1], rtol=0, atol=0)
    torch.manual_seed(123)
    model = RAFTStereo(TINY).eval()
    l2, r2 = _pair(2)
    both = model.disparity(torch.cat([left, l2]), torch.cat([right, r2]), iters=3)  # eval BN: per sample
    torch.testing.assert_close(both[:1], outs[0], rtol=1e-4, atol=1e-4)


def test_correlation_lookup_against_grid_sample():
    """The gather lookup equals bilinear sampling (zero padding) of the pooled all-pairs volume."""
    g = torch.Generator().manual_seed(4)
    B, D, h, w, levels, r = 2, 8, 3, 10, 3, 2
    f1, f2 = torch.randn(B, D, h, w, generator=g), torch.randn(B, D, h, w, generator=g)
    coords = torch.rand(B, 2, h, w, generator=g) * (w + 4) - 2
    got = CorrBlock1D(f1, f2, levels, r)(coords)
    corr = torch.einsum("bdhu,bdhv->bhuv", f1.double(), f2.double()) / D ** 0.5  # [B, h, w, w2]
    vol = corr.reshape(B * h * w, 1, 1, w)
    ref = []
    for lvl in range(levels):
        w2 = vol.shape[-1]
        x = coords[:, 0].permute(0, 1, 2).reshape(-1, 1).double() / 2 ** lvl + torch.arange(-r, r + 1).double()
        grid = torch.stack([2 * x / (w2 - 1) - 1, torch.zeros_like(x)], -1).view(-1, 1, 2 * r + 1, 2)
        ref.append(F.grid_sample(vol, grid, align_corners=True, padding_mode="zeros").view(B, h, w, -1))
        vol = F.avg_pool2d(vol, [1, 2], stride=[1, 2])
    ref = torch.cat(ref, -1).permute(0, 3, 1, 2)
    torch.testing.assert_close(got.double(), ref, rtol=1e-5, atol=1e-5)


def test_convex_upsampling_against_a_loop():
    g = torch.Generator().manual_seed(5)
    model = RAFTStereo(TINY)
    f, h, w = TINY.factor, 3, 4
    flow, mask = torch.randn(1, 2, h, w, generator=g), torch.randn(1, 9 * f * f, h, w, generator=g)
    got = model.upsample_flow(flow, mask)
    m = torch.softmax(mask.view(9, f, f, h, w), dim=0)
    pad = F.pad(f * flow[0], [1, 1, 1, 1])
    ref = torch.zeros(2, f * h, f * w)
    for y in range(h):
        for x in range(w):
            nb = pad[:, y:y + 3, x:x + 3].reshape(2, 9)  # row-major 3x3 neighbourhood
            for a in range(f):
                for b in range(f):
                    ref[:, y * f + a, x * f + b] = (nb * m[:, a, b, y, x]).sum(-1)
    torch.testing.assert_close(got[0], ref, rtol=1e-5, atol=1e-5)


# the reference's names and shapes (princeton-vl/RAFT-Stereo, default model: 3 GRU levels of 128, n_downsample 2)
REFERENCE_KEYS = {
    "fnet.conv1.weight": (64, 3, 7, 7),
    "fnet.layer2.0.downsample.0.weight": (96, 64, 1, 1),
    "fnet.conv2.weight": (256, 128, 1, 1),
    "cnet.layer1.0.conv1.weight": (64, 64, 3, 3),
    "cnet.layer2.0.norm1.running_mean": (96,),
    "cnet.layer5.1.conv2.weight": (128, 128, 3, 3),
    "cnet.outputs08.0.0.conv1.weight": (128, 128, 3, 3),
    "cnet.outputs08.1.1.weight": (128, 128, 3, 3),
    "cnet.outputs16.0.1.bias": (128,),
    "cnet.outputs32.1.weight": (128, 128, 3, 3),
    "context_zqr_convs.0.weight": (384, 128, 3, 3),
    "context_zqr_convs.2.bias": (384,),
    "update_block.encoder.convc1.weight": (64, 36, 1, 1),
    "update_block.encoder.convf1.weight": (64, 2, 7, 7),
    "update_block.encoder.conv.weight": (126, 128, 3, 3),
    "update_block.gru08.convz.weight": (128, 384, 3, 3),
    "update_block.gru16.convr.weight": (128, 384, 3, 3),
    "update_block.gru32.convq.weight": (128, 256, 3, 3),
    "update_block.flow_head.conv1.weight": (256, 128, 3, 3),
    "update_block.flow_head.conv2.weight": (2, 256, 3, 3),
    "update_block.mask.0.weight": (256, 128, 3, 3),
    "update_block.mask.2.weight": (144, 256, 1, 1),
}


def test_reference_layout_and_checkpoint_loading():
    sd = RAFTStereo(REFERENCE).state_dict()
    for k, shape in REFERENCE_KEYS.items():
        assert tuple(sd[k].shape) == shape, k
    assert not any(k.startswith("conv2.") for k in sd)  # separate fnet, no shared-backbone head
    # a DataParallel checkpoint of the realtime layout (shared backbone, 2 GRU levels, 1/8) loads;
    # the modules the reference builds for 3 levels are dropped, anything else must match
    rt = RAFTStereo(REFERENCE_REALTIME)
    full = {f"module.{k}": v for k, v in rt.state_dict().items()}
    full["module.cnet.layer5.0.conv1.weight"] = torch.zeros(128, 128, 3, 3)
    full["module.update_block.gru32.convz.weight"] = torch.zeros(128, 256, 3, 3)
    target = RAFTStereo(REFERENCE_REALTIME)
    load_reference_state_dict(target, full)
    for k, v in rt.state_dict().items():
        assert torch.equal(target.state_dict()[k], v)
    full["module.update_block.flow_head.conv1.weight"] = torch.zeros(3, 3)
    with pytest.raises(RuntimeError):
        load_reference_state_dict(target, full)


def test_default_configuration_fits_the_size_budget():
    n = sum(p.numel() for p in RAFTStereo(SMALL).parameters())
    assert 2 * n <= 20e6  # fp16 bytes
    assert SMALL.shared_backbone and SMALL.n_gru_layers == 2


def test_sequence_loss_weights():
    d = torch.full((1, 2, 2), 2.0)
    valid = torch.tensor([[[True, True], [True, False]]])
    preds = [torch.full((1, 1, 2, 2), -1.0), torch.full((1, 1, 2, 2), -1.5)]  # fields are minus disparity
    assert sequence_loss(preds, d, valid, gamma=0.9) == pytest.approx(0.9 * 1.0 + 0.5)
    disp, ok = disparity_target(torch.tensor([[[2.0, float("inf")], [0.0, 4.0]]]), torch.tensor([10.0]), torch.tensor([0.2]))
    torch.testing.assert_close(disp, torch.tensor([[[1.0, 0.0], [0.0, 0.5]]]))
    assert ok.tolist() == [[[True, True], [False, True]]]


class _Pairs(torch.utils.data.Dataset):
    """Shifted random textures with their known depth (disparity 2..5 px)."""

    def __len__(self):
        return 8

    def __getitem__(self, k):
        shift = 2 + k % 4
        left, right = _pair(k, shift)
        fx, b = 40.0, 0.25
        return {"left": left[0].to(torch.uint8), "right": right[0].to(torch.uint8),
                "depth": torch.full((H, W), fx * b / shift), "fx": torch.tensor(fx), "baseline": torch.tensor(b)}


def _train(out, steps, stop_after=None, augment="camera"):
    """The training loop on ``_Pairs`` with ``train-stereo``'s default augmentation (a real camera's)."""
    torch.manual_seed(0)
    model = RAFTStereo(TINY)
    s = TrainSettings(steps=steps, batch_size=2, lr=1e-3, crop=None, num_workers=0, checkpoint_every=100)
    loss = functools.partial(stereo_loss, augment=augment)
    summary = train(out, model, _Pairs(), loss, lambda m, p, c: io.save(m, p, c), None, s, "cpu",
                    {"kind": "raft-stereo"}, progress=False, stop_after=stop_after)
    return model, summary


def test_camera_augmented_training_lowers_the_loss_and_resumes_exactly(tmp_path):
    """One test where two trained alike (issue 32: the suite's heaviest): the loss falls under the camera
    augmentation, and a run stopped and resumed gives the uninterrupted run's weights, augmentation included."""
    model, summary = _train(tmp_path / "a", 12)
    losses = [v for _, v in json.loads((tmp_path / "a" / "losses.json").read_text())]
    assert summary["complete"] and len(losses) == 12
    assert sum(losses[-4:]) / 4 < 0.8 * sum(losses[:4]) / 4
    assert (tmp_path / "a" / "losses.png").stat().st_size > 1000
    # stopped after 5 steps, then resumed: the same weights as the uninterrupted run (CPU is deterministic)
    _, first = _train(tmp_path / "b", 12, stop_after=5)
    assert not first["complete"] and first["steps_done"] == 5
    card = json.loads((tmp_path / "b" / "card.json").read_text())
    assert card["training"]["complete"] is False
    resumed, second = _train(tmp_path / "b", 12)
    assert second["complete"] and second["steps_done"] == 12
    for k, v in model.state_dict().items():
        torch.testing.assert_close(resumed.state_dict()[k], v, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="augment"):
        stereo_loss(model, _Pairs()[0], torch.Generator(), False, augment="strong")


def test_save_load_identical_outputs(tmp_path):
    torch.manual_seed(7)
    model = RAFTStereo(TINY).eval()
    for p in model.state_dict().values():  # weights are stored in fp16: round them first
        if p.is_floating_point():
            p.copy_(p.half().float())
    io.save(model, tmp_path / "m", {"note": "test"})
    loaded, card = io.load(tmp_path / "m")
    assert card["kind"] == "raft-stereo" and card["note"] == "test" and RaftStereoConfig.from_dict(card["config"]) == TINY
    left, right = _pair(3)
    torch.testing.assert_close(loaded.disparity(left, right, iters=3), model.disparity(left, right, iters=3),
                               rtol=0, atol=0)


def test_model_folder_errors_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no model folder there"):
        io.load(tmp_path / "missing")
    torch.manual_seed(0)
    io.save(RAFTStereo(TINY), tmp_path / "m")
    (tmp_path / "m" / "weights.pt").write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="weights.pt"):
        io.load(tmp_path / "m")
    (tmp_path / "m" / "card.json").write_text("{")
    with pytest.raises(ValueError, match="card.json"):
        io.load(tmp_path / "m")
    (tmp_path / "m" / "card.json").unlink()
    with pytest.raises(FileNotFoundError, match="card.json"):
        io.load(tmp_path / "m")
    with pytest.raises(ValueError, match="n_gru_layers"):
        RaftStereoConfig(n_gru_layers=4)


def test_train_stereo_init_continues_from_a_model_folder(tiny_spirals, tmp_path):
    base = ["train-stereo", str(tiny_spirals), "--preset", "tiny", "--steps", "2", "--batch-size", "2",
            "--crop", "64x48", "--workers", "0", "--device", "cpu", "--no-progress"]
    assert main(base + ["--out", str(tmp_path / "a"), "--seed", "1"]) == 0  # another seed: another initialisation
    first, _ = io.load(tmp_path / "a")
    assert main(base + ["--out", str(tmp_path / "b"), "--init", str(tmp_path / "a"), "--lr", "1e-9",
                        "--augment", "none"]) == 0
    again, card = io.load(tmp_path / "b")
    assert card["training"]["init"] == str(tmp_path / "a") and "'none'" in card["training"]["augmentation"]
    theirs = first.state_dict()
    for k, v in again.state_dict().items():  # lr 1e-9: the run starts from the folder's weights and stays
        if v.is_floating_point() and "running" not in k:
            torch.testing.assert_close(v, theirs[k], rtol=0, atol=2e-3)
    assert main(base + ["--out", str(tmp_path / "c"), "--init", str(tmp_path / "nowhere")]) == 1
