"""Training on the tiny spirals set: the loss falls, a run cut into pieces equals an uninterrupted one,
and the CLI writes a loadable model directory with its card, curves and test scores."""

import json

import pytest
import torch
from seg_helpers import tiny_model_kwargs

from warpsplat.cli import main
from warpsplat.perception.segmentation.augment import resize_batch, scaled_window
from warpsplat.perception.segmentation.data import load_split
from warpsplat.perception.segmentation.model import CARD_FILE, SegmentationModel
from warpsplat.perception.segmentation.scoring import score_split
from warpsplat.perception.segmentation.train import (CURVES_FILE, HISTORY_FILE, STATE_FILE, TrainConfig,
                                                     train_segmentation)
from warpsplat.checkpoint import load as load_checkpoint

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _config(**kw):
    base = dict(tiny_model_kwargs("manet"), epochs=2, batch_size=2, accumulation=2, warmup_epochs=1, seed=3)
    return TrainConfig(**{**base, **kw})


def test_a_few_steps_lower_the_loss(tiny_spirals, tmp_path):
    train = load_split(tiny_spirals, "train")
    assert train.images.shape == (6, 48, 64, 3) and train.labels.dtype == torch.uint8
    cfg = _config(epochs=6, lr=2e-3, augment=False, batch_size=3, accumulation=1, warmup_epochs=0)
    torch.manual_seed(cfg.seed)
    before = score_split(SegmentationModel(**tiny_model_kwargs("manet")), train)["loss"]
    r = train_segmentation(tiny_spirals, tmp_path / "run", cfg, progress=False)
    state = load_checkpoint(tmp_path / "run" / STATE_FILE)
    model = SegmentationModel(**tiny_model_kwargs("manet"))
    model.load_state_dict(state["model"])
    after = score_split(model, train)["loss"]
    assert r["complete"] and r["step"] == 12
    assert after < 0.9 * before, (before, after)
    assert r["history"][-1]["train_loss"] < r["history"][0]["train_loss"]


def test_a_resumed_run_equals_an_uninterrupted_one(tiny_spirals, tmp_path):
    cfg = _config()
    whole = train_segmentation(tiny_spirals, tmp_path / "whole", cfg, progress=False)
    assert whole["complete"] and whole["step"] == 4
    calls = 0
    while True:  # every call stops after one optimiser step: resumed mid-epoch and at epoch ends
        calls += 1
        part = train_segmentation(tiny_spirals, tmp_path / "parts", cfg, max_minutes=1e-9, progress=False)
        if part["complete"]:
            break
        assert part["step"] == calls
    assert calls == 4
    a, b = (load_checkpoint(tmp_path / d / STATE_FILE) for d in ("whole", "parts"))
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    timing = ("seconds", "images_per_s")
    strip = [{k: v for k, v in r.items() if k not in timing} for r in a["history"]]
    assert strip == [{k: v for k, v in r.items() if k not in timing} for r in b["history"]]
    assert all(r["images_per_s"] > 0 for r in a["history"] + b["history"])
    assert torch.equal(a["rng"], b["rng"])
    # a finished run does nothing more; other settings are refused, naming what differs
    again = train_segmentation(tiny_spirals, tmp_path / "parts", cfg, progress=False)
    assert again["complete"] and again["step"] == 4
    with pytest.raises(ValueError, match="lr"):
        train_segmentation(tiny_spirals, tmp_path / "parts", _config(lr=1e-3), progress=False)


def test_train_seg_cli_writes_a_model_directory(tiny_spirals, tmp_path):
    out = tmp_path / "model"
    kw = tiny_model_kwargs("manet")
    code = main(["train-seg", str(tiny_spirals), "--out", str(out), "--arch", "manet", "--encoder", kw["encoder"],
                 "--decoder-channels", "16,16,8,8,8", "--epochs", "2", "--batch-size", "2", "--accumulation", "1",
                 "--warmup-epochs", "1", "--size", "48x32", "--crop", "32x32", "--no-progress"])
    assert code == 0
    card = json.loads((out / CARD_FILE).read_text())
    assert card["input_size"] == [48, 32] and card["training"]["preset"] == "tiny"
    assert "train-seg" in card["training"]["command"] and card["training"]["recipe"]["crop"] == [32, 32]
    assert 0 <= card["validation"]["mean_iou"] <= 1 and card["test"]["frames"] == 3 and card["test"]["size"] == [64, 48]
    history = json.loads((out / HISTORY_FILE).read_text())
    assert len(history["history"]) == 2 and history["best"]["epoch"] in (1, 2)
    assert (out / CURVES_FILE).read_bytes()[:8] == PNG_MAGIC
    model = SegmentationModel.load(out)
    test = load_split(tiny_spirals, "test")
    scores = score_split(model, test, native=True)
    assert scores["mean_iou"] == pytest.approx(card["test"]["mean_iou"])
    assert main(["train-seg", str(tiny_spirals), "--out", str(out), "--epochs", "0", "--no-progress"]) == 1


def test_init_starts_from_a_model_directory_with_a_fresh_optimiser(tiny_spirals, tmp_path):
    first = _config(epochs=1)
    train_segmentation(tiny_spirals, tmp_path / "first", first, progress=False)
    source = SegmentationModel.load(tmp_path / "first")  # fp16 weights of the best epoch
    cfg = _config(epochs=1, init=str(tmp_path / "first"), lr=1e-9, min_lr=0.0, warmup_epochs=0)
    again = train_segmentation(tiny_spirals, tmp_path / "again", cfg, progress=False)
    state = load_checkpoint(tmp_path / "again" / STATE_FILE)
    assert again["step"] == 2 and state["step"] == 2 and state["recipe"]["init"] == str(tmp_path / "first")
    theirs = {"net.network." + k: v for k, v in source.net.network.state_dict().items()}  # the loop's names
    for k, v in state["model"].items():  # lr 1e-9: two steps barely move the weights away from the source's
        if v.is_floating_point() and "running" not in k:
            assert torch.allclose(v, theirs[k], atol=1e-6), k
    fresh = train_segmentation(tiny_spirals, tmp_path / "fresh", _config(epochs=1, lr=1e-9, min_lr=0.0,
                                                                         warmup_epochs=0), progress=False)
    far = load_checkpoint(tmp_path / "fresh" / STATE_FILE)["model"]
    assert fresh["step"] == 2 and any(not torch.allclose(far[k], theirs[k], atol=1e-3) for k in far
                                      if far[k].is_floating_point())
    with pytest.raises(FileNotFoundError, match="nowhere"):
        train_segmentation(tiny_spirals, tmp_path / "bad", _config(init=str(tmp_path / "nowhere")), progress=False)
    other = dict(tiny_model_kwargs("manet"), arch_options={"decoder_channels": [16, 16, 8, 8, 4]})
    with pytest.raises(ValueError, match=r"--init: .* holds a manet/\S+ model of 6 classes \(decoder_channels "
                                         r"\[16, 16, 8, 8, 8\]\), not a manet/\S+ model of 6 classes "
                                         r"\(decoder_channels \[16, 16, 8, 8, 4\]\) as this training's --arch"):
        train_segmentation(tiny_spirals, tmp_path / "bad2", _config(**other, init=str(tmp_path / "first")),
                           progress=False)


def test_train_seg_cli_class_weights_and_init_reach_the_card(tiny_spirals, tmp_path):
    kw = tiny_model_kwargs("manet")
    base = ["train-seg", str(tiny_spirals), "--arch", "manet", "--encoder", kw["encoder"], "--decoder-channels",
            "16,16,8,8,8", "--epochs", "1", "--batch-size", "3", "--accumulation", "1", "--warmup-epochs", "0",
            "--no-progress", "--no-test"]
    assert main(base + ["--out", str(tmp_path / "a"), "--class-weights", "1,3,1,1,1,1"]) == 0
    assert main(base + ["--out", str(tmp_path / "b"), "--init", str(tmp_path / "a")]) == 0
    a, b = (json.loads((tmp_path / d / CARD_FILE).read_text())["training"]["recipe"] for d in "ab")
    assert a["loss"]["class_weights"] == [1, 3, 1, 1, 1, 1] and "init" not in a
    assert b["init"] == str(tmp_path / "a") and "class_weights" not in b["loss"]
    with pytest.raises(SystemExit):
        main(base + ["--out", str(tmp_path / "c"), "--class-weights", "1,3"])
    assert main(base + ["--out", str(tmp_path / "d"), "--init", str(tmp_path / "nowhere")]) == 1


def test_scaled_window_cuts_crop_over_scale_and_resizes_by_scale():
    # a 1024x768 frame trained at 320x240 crops: scale 1 cuts the crop; 0.3125 the whole frame, resized to 320x240
    assert scaled_window((1024, 768), (320, 240), 1.0) == ((320, 240), (320, 240))
    assert scaled_window((1024, 768), (512, 384), 0.5) == ((1024, 768), (512, 384))
    assert scaled_window((1024, 768), (512, 384), 0.3125) == ((1024, 768), (320, 240))
    assert scaled_window((1024, 768), (256, 192), 0.5) == ((512, 384), (256, 192))


def test_resize_batch_averages_images_and_keeps_label_ids():
    images = torch.arange(2 * 3 * 4 * 4, dtype=torch.float32).view(2, 3, 4, 4)
    labels = torch.tensor([[0, 0, 5, 5], [0, 0, 5, 5], [2, 2, 1, 1], [2, 2, 1, 1]]).expand(2, 4, 4).contiguous()
    x, y = resize_batch(images, labels, (2, 2))
    assert x.shape == (2, 3, 2, 2) and y.shape == (2, 2, 2) and y.dtype == labels.dtype
    assert torch.allclose(x[0, 0, 0, 0], images[0, 0, :2, :2].mean())  # area: the mean of the 2x2 block
    assert y[0].tolist() == [[0, 5], [2, 1]]
    same = resize_batch(images, labels, (4, 4))
    assert same[0] is images and same[1] is labels


def test_training_at_several_scales_runs_and_a_resume_of_other_scales_is_refused(tiny_spirals, tmp_path, monkeypatch):
    seen = []
    original = SegmentationModel.forward
    monkeypatch.setattr(SegmentationModel, "forward", lambda self, x: seen.append(tuple(x.shape[-2:])) or original(self, x))
    cfg = _config(scales=(1.0, 0.5), crop=(48, 36), epochs=3)
    r = train_segmentation(tiny_spirals, tmp_path / "run", cfg, progress=False)
    assert r["complete"]
    # (H, W) of the passes: 48x36 crops at scale 1, the whole 64x48 frame halved at 0.5, whole frames to validate
    assert set(seen) == {(36, 48), (24, 32), (48, 64)}, seen
    assert json.loads((tmp_path / "run" / HISTORY_FILE).read_text())["config"]["scales"] == [1.0, 0.5]
    with pytest.raises(ValueError, match="scales"):
        train_segmentation(tiny_spirals, tmp_path / "run", _config(scales=(1.0,), crop=(48, 36), epochs=3),
                           progress=False)
    for bad in ((), (0.0,), (1.5,), (True,)):
        with pytest.raises(ValueError, match="--scales"):
            _config(scales=bad)


def test_train_seg_cli_refuses_bad_scales(tiny_spirals, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["train-seg", str(tiny_spirals), "--out", str(tmp_path / "m"), "--scales", "1,2"])
    assert "--scales" in capsys.readouterr().err


def test_training_uses_the_fast_layout_of_its_device():
    from warpsplat.perception.segmentation.model import conv_memory_format

    assert conv_memory_format("cuda") == torch.channels_last
    assert conv_memory_format(torch.device("cuda:1")) == torch.channels_last
    assert conv_memory_format("cpu") == torch.contiguous_format
