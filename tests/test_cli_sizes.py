"""Every command-line option that takes an image size reads it as WxH (width x height) through one
parser, and hands it to its library in the order that library uses."""

from __future__ import annotations

import argparse

import pytest

from warpsplat.cli import build_parser, format_size, image_size, main


@pytest.mark.parametrize("text, size", [("512x384", (512, 384)), ("1024X768", (1024, 768)), (" 64x48 ", (64, 48)),
                                        ("1x2", (1, 2))])
def test_image_size_reads_width_then_height(text, size):
    assert image_size(text) == size
    assert image_size(format_size(size)) == size


@pytest.mark.parametrize("text", ["512", "512x", "x384", "0x384", "512x0", "-5x4", "axb", "1x2x3", "512,384",
                                  "512 384", "5.5x4", ""])
def test_image_size_refuses_anything_else_saying_what_it_wants(text):
    with pytest.raises(argparse.ArgumentTypeError, match=r"expected WxH .*e\.g\. 512x384, got") as err:
        image_size(text)
    assert repr(text) in str(err.value)


def _parse(argv: list):
    return build_parser(argv[0]).parse_args(argv)


@pytest.mark.parametrize("command", ["train-stereo", "train-mono"])
def test_depth_training_crop_is_wxh_on_the_command_line_and_hw_in_the_settings(command):
    from warpsplat.perception.raft_stereo.cli import settings_from_args

    args = _parse([command, "data", "--out", "m", "--crop", "512x256"])
    assert args.crop == (512, 256)
    assert settings_from_args(args).crop == (256, 512)  # TrainSettings.crop is (h, w)


def test_depth_training_crop_defaults_are_the_settings_own():
    from warpsplat.perception.mono.cli import DEFAULTS
    from warpsplat.perception.raft_stereo.cli import settings_from_args
    from warpsplat.perception.depth_training import TrainSettings

    for command, defaults in [("train-stereo", TrainSettings()), ("train-mono", DEFAULTS)]:
        assert settings_from_args(_parse([command, "data", "--out", "m"])).crop == defaults.crop


def test_make_depth_data_size_reaches_the_camera_as_width_and_height(monkeypatch):
    import numpy as np

    from warpsplat.perception import depth_data
    from warpsplat.sim.presets import spirals_preset

    calls = []
    monkeypatch.setattr(depth_data, "make_depth_data", lambda *a, **k: calls.append(a) or [])
    args = _parse(["make-depth-data", "--out", "d", "--size", "96x64"])
    assert args.func(args) == 0
    size = calls[0][5]  # make_depth_data(out, preset, spirals, traverses, seed, size, ...)
    assert size == (96, 64)
    cfg = depth_data._randomised(spirals_preset("tiny"), np.random.default_rng(0), size)
    assert (cfg.camera.width, cfg.camera.height) == (96, 64)


def test_segmentation_sizes_are_wxh_as_the_trainer_takes_them():
    from warpsplat.constants import SEG_BENCH_SIZE
    from warpsplat.perception.segmentation.cli import _config

    args = _parse(["train-seg", "data", "--out", "m", "--size", "96x64", "--crop", "48x32"])
    cfg = _config(args, "manet", "mobilenet_v2")
    assert (cfg.size, cfg.crop) == ((96, 64), (48, 32))  # TrainConfig takes (W, H)
    assert _parse(["bench-seg", "data", "--fps-size", "64x48"]).fps_size == (64, 48)
    assert _parse(["bench-seg", "data"]).fps_size == tuple(SEG_BENCH_SIZE)


@pytest.mark.parametrize("argv", [["train-stereo", "data", "--out", "m", "--crop", "256", "512"],
                                  ["train-mono", "data", "--out", "m", "--crop", "252x"],
                                  ["make-depth-data", "--out", "d", "--size", "1024", "768"],
                                  ["train-seg", "data", "--out", "m", "--crop", "0x32"],
                                  ["bench-seg", "data", "--fps-size", "64*48"]])
def test_a_size_written_otherwise_is_a_one_line_usage_error_naming_the_option(argv, capsys):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]
    option = next(a for a in argv if a in ("--crop", "--size", "--fps-size"))
    assert f"argument {option}: expected WxH" in line and "e.g. 512x384" in line
