"""Model directories: save/load round trips, and errors that name the bad file or argument."""

import json

import pytest
import torch
from seg_helpers import tiny_model_kwargs

from warpsplat.perception.segmentation.model import CARD_FILE, WEIGHTS_FILE, SegmentationModel


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    m = SegmentationModel(**tiny_model_kwargs("manet")).eval()
    for p in m.parameters():  # non-trivial weights, so a mix-up shows
        p.data.add_(0.05 * torch.randn_like(p))
    return m


def _images(n=2, H=37, W=45, seed=0):
    return torch.randint(0, 256, (n, H, W, 3), dtype=torch.uint8, generator=torch.Generator().manual_seed(seed))


def test_float32_save_and_load_give_identical_outputs(model, tmp_path):
    model.save(tmp_path / "m", dtype=torch.float32, note="x")
    loaded = SegmentationModel.load(tmp_path / "m")
    x = _images()
    assert torch.equal(loaded.probabilities(x), model.probabilities(x))
    card = json.loads((tmp_path / "m" / CARD_FILE).read_text())
    assert card["arch"] == "manet" and card["classes"][1] == "rock" and card["note"] == "x"
    assert card["weights"]["dtype"] == "float32" and card["normalisation"]["mean"][0] == pytest.approx(0.485)


def test_float16_weights_load_as_the_rounded_model(model, tmp_path):
    model.save(tmp_path / "m16")
    loaded = SegmentationModel.load(tmp_path / "m16")
    rounded = SegmentationModel(**tiny_model_kwargs("manet")).eval()
    rounded.net.network.load_state_dict({k: v.half().float() if v.is_floating_point() else v
                                         for k, v in model.net.network.state_dict().items()})
    x = _images(seed=1)
    assert torch.equal(loaded.probabilities(x), rounded.probabilities(x))
    size32 = sum(p.numel() for p in model.parameters()) * 4
    assert (tmp_path / "m16" / WEIGHTS_FILE).stat().st_size < 0.6 * size32


def test_probabilities_sum_to_one_and_keep_the_size(model):
    p = model.probabilities(_images(3, 29, 31))
    assert p.shape == (3, 29, 31, 6) and p.dtype == torch.float32
    torch.testing.assert_close(p.sum(-1), torch.ones(3, 29, 31))
    single = model.probabilities(_images(1, 29, 31)[0])
    assert single.shape == (1, 29, 31, 6)


def test_input_size_resizes_in_and_out(model, tmp_path):
    model.save(tmp_path / "m")
    card = json.loads((tmp_path / "m" / CARD_FILE).read_text())
    card["input_size"] = [32, 24]
    (tmp_path / "m" / CARD_FILE).write_text(json.dumps(card))
    small = SegmentationModel.load(tmp_path / "m")
    assert small.input_size == (32, 24)
    x = _images(1, 48, 64)
    p = small.probabilities(x)
    assert p.shape == (1, 48, 64, 6)
    ref = torch.nn.functional.interpolate(x.permute(0, 3, 1, 2).float() / 255, size=(24, 32), mode="bilinear",
                                          align_corners=False, antialias=True)
    with torch.no_grad():
        logits = torch.nn.functional.interpolate(small(ref), size=(48, 64), mode="bilinear", align_corners=False)
    torch.testing.assert_close(p, logits.softmax(1).permute(0, 2, 3, 1))


def test_bad_images_name_the_argument(model):
    with pytest.raises(ValueError, match="images.*grey"):
        model.probabilities(torch.zeros(20, 20, dtype=torch.uint8))
    with pytest.raises(ValueError, match="images.*grey"):
        model.probabilities(torch.zeros(1, 20, 20, 1, dtype=torch.uint8))
    with pytest.raises(ValueError, match="images.*3 channels"):
        model.probabilities(torch.zeros(1, 20, 20, 4, dtype=torch.uint8))
    bad = torch.rand(1, 20, 20, 3)
    bad[0, 3, 4, 1] = float("nan")
    with pytest.raises(ValueError, match="images.*NaN"):
        model.probabilities(bad)
    with pytest.raises(TypeError, match="images"):
        model.probabilities(torch.zeros(1, 20, 20, 3, dtype=torch.int32))
    with pytest.raises(TypeError, match="images"):
        model.probabilities([[0, 1, 2]])


def test_missing_corrupt_truncated_or_mismatched_directories_name_the_file(model, tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere"):
        SegmentationModel.load(tmp_path / "nowhere")
    d = model.save(tmp_path / "m")
    weights, card = d / WEIGHTS_FILE, d / CARD_FILE
    data = weights.read_bytes()
    weights.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=f"{WEIGHTS_FILE}.*truncated"):
        SegmentationModel.load(d)
    weights.write_bytes(data[:100] + bytes([data[100] ^ 1]) + data[101:])
    with pytest.raises(ValueError, match=f"{WEIGHTS_FILE}.*corrupt"):
        SegmentationModel.load(d)
    weights.unlink()
    with pytest.raises(FileNotFoundError, match=WEIGHTS_FILE):
        SegmentationModel.load(d)
    weights.write_bytes(data)
    text = card.read_text()
    card.write_text(text[: len(text) // 2])
    with pytest.raises(ValueError, match=CARD_FILE):
        SegmentationModel.load(d)
    doc = json.loads(text)
    card.write_text(json.dumps({**doc, "arch": "unet"}))  # the card says another architecture
    with pytest.raises(ValueError, match=f"{WEIGHTS_FILE}.*do not match"):
        SegmentationModel.load(d)
    card.write_text(json.dumps({**doc, "format": "something-else"}))
    with pytest.raises(ValueError, match=f"{CARD_FILE}.*format"):
        SegmentationModel.load(d)
    card.unlink()
    with pytest.raises(FileNotFoundError, match=CARD_FILE):
        SegmentationModel.load(d)


def test_probabilities_agree_on_every_device(model, device):
    import copy

    x = _images(2, 33, 47, seed=4)
    on_device = copy.deepcopy(model).to(device).probabilities(x.to(device)).cpu()
    tol = 0.0 if device.type == "cpu" else 5e-2  # CUDA runs in bf16 autocast (8 significant bits)
    torch.testing.assert_close(on_device, model.probabilities(x), atol=tol, rtol=0)


def _with_attention_energies_beyond_fp16(model):
    """A copy of the MANet whose attention block (PABBlock: energies = center . top, over positions)
    has energies past fp16's 65504, as the MANet trained 14 minutes on an H100 had (88k)."""
    import copy

    from segmentation_models_pytorch.decoders.manet.decoder import PABBlock

    big = copy.deepcopy(model)
    pab = next(m for m in big.modules() if isinstance(m, PABBlock))
    for conv in (pab.top_conv, pab.center_conv):
        conv.weight.data.mul_(2000.0)
    x = _images(1, 64, 64, seed=5).permute(0, 3, 1, 2).float() / 255
    energies = {}
    hook = pab.register_forward_hook(lambda m, inp, out: energies.update(
        max=float(torch.matmul(m.center_conv(inp[0]).flatten(2).transpose(1, 2), m.top_conv(inp[0]).flatten(2))
                  .abs().max())))
    with torch.no_grad():
        big(x)
    hook.remove()
    assert energies["max"] > 2 * torch.finfo(torch.float16).max
    return big, x


def test_the_autocast_dtype_holds_attention_energies_that_overflow_fp16(model):
    from warpsplat.perception.segmentation.model import AUTOCAST_DTYPE

    big, x = _with_attention_energies_beyond_fp16(model)
    with torch.no_grad():
        with torch.autocast("cpu", dtype=torch.float16):
            fp16 = big(x).float()
        with torch.autocast("cpu", dtype=AUTOCAST_DTYPE):
            ours = big(x).float()
    assert not torch.isfinite(fp16).all()  # what fp16 inference gave on the GPU: NaN, then any label
    assert torch.isfinite(ours).all() and AUTOCAST_DTYPE == torch.bfloat16


def test_non_finite_logits_under_autocast_are_recomputed_in_float32(model, monkeypatch):
    """Whatever the autocast dtype, a batch whose logits overflow is recomputed in float32, with a
    warning (run on the CPU by making fp16 autocast the rule there, as it was on CUDA)."""
    from warpsplat.perception.segmentation import model as model_module

    big, _ = _with_attention_energies_beyond_fp16(model)
    images = _images(1, 64, 64, seed=5)
    want = big.probabilities(images)  # the CPU: float32, no autocast
    monkeypatch.setattr(model_module, "AUTOCAST_DTYPE", torch.float16)
    monkeypatch.setattr(model_module, "autocast_enabled", lambda device, enabled=True: enabled)
    with pytest.warns(RuntimeWarning, match="non-finite logits under torch.float16 autocast"):
        got = big.probabilities(images)
    assert torch.equal(got, want)


def test_probabilities_in_the_channels_last_layout_agree(model, monkeypatch):
    """On CUDA the network runs channels_last (its weights moved there at the first call); run so on
    the CPU, the probabilities are the contiguous layout's to float32 rounding."""
    import copy

    from warpsplat.perception.segmentation import model as model_module

    x = _images(2, 40, 56, seed=6)
    want = model.probabilities(x)
    m = copy.deepcopy(model)
    monkeypatch.setattr(model_module, "conv_memory_format", lambda device: torch.channels_last)
    got = m.probabilities(x)
    conv = next(p for p in m.parameters() if p.dim() == 4)
    assert conv.is_contiguous(memory_format=torch.channels_last) and not conv.is_contiguous()
    torch.testing.assert_close(got, want, atol=1e-5, rtol=0)
