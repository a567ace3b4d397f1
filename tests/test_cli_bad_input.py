"""Bad arguments of the merged commands: one line naming the argument and exit code 1 (a usage error: 2),
before any work or output folder; no traceback."""

from __future__ import annotations

import pytest

from warpsplat.cli import main


def _error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    return err.splitlines()[-1]


@pytest.mark.parametrize("source, option, kind, choices", [("--depth", "lidar", "depth", "mono:small, mono:DIR"),
                                                          ("--semantics", "manet2", "semantic", "gt, manet or model:DIR")])
def test_map_names_a_bad_source_with_its_own_message(tmp_path, capsys, source, option, kind, choices):
    with pytest.raises(SystemExit) as stop:
        main(["map", str(tmp_path), "--out", str(tmp_path / "run"), source, option])
    assert stop.value.code == 2
    line = _error(capsys)
    assert f"argument {source}: {kind} source must be one of " in line and choices in line and repr(option) in line
    assert "[" not in line  # the choices as words, not as a Python list


@pytest.mark.parametrize("source, option", [("--depth", "lidar"), ("--semantics", "manet2")])
def test_demo_names_a_source_its_grid_has_no_cells_of_with_the_ones_it_has(tmp_path, capsys, source, option):
    assert main(["demo", "--out", str(tmp_path / "demo"), "--preset", "tiny", source, option, "--no-progress"]) == 1
    line = _error(capsys)
    assert line.startswith(f"warpsplat demo: error: {source}: the demo's grid has cells of ") and "gt" in line and option in line
    assert "_sources" not in line and not (tmp_path / "demo").exists()


@pytest.mark.parametrize("option, value", [("--voxel-size", "0"), ("--max-depth", "-1"), ("--iterations-per-frame", "-1"),
                                           ("--checkpoint-every", "-1"), ("--live-every", "-2")])
def test_map_names_a_bad_mapper_setting_by_its_option(tiny_traverse, tmp_path, capsys, option, value):
    run = tmp_path / "run"
    assert main(["map", str(tiny_traverse), "--out", str(run), option, value, "--no-progress", "--device", "cpu"]) == 1
    assert _error(capsys).startswith(f"warpsplat map: error: {option} must be ") and not run.exists()


def test_map_with_a_missing_model_leaves_no_run_folder(tiny_traverse, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["map", str(tiny_traverse), "--out", str(run), "--depth", f"mono:{tmp_path / 'none'}",
                 "--no-progress", "--device", "cpu"]) == 1
    assert f"{tmp_path / 'none'}: no model folder there" in _error(capsys) and not run.exists()


@pytest.mark.parametrize("argv, unknown", [(["view", "run", "--no-progress"], "--no-progress"),
                                           (["import", "src", "--out", "o", "--format", "tum", "--device", "cpu"],
                                            "--device cpu")])
def test_an_option_a_command_does_not_take_is_named_with_the_commands_usage(capsys, argv, unknown):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"usage: warpsplat {argv[0]} ")
    assert err.strip().splitlines()[-1] == f"warpsplat {argv[0]}: error: unrecognized arguments: {unknown}"


@pytest.mark.parametrize("port", ["-1", "65536", "http"])
def test_view_refuses_a_bad_port_before_serving(tmp_path, capsys, port):
    with pytest.raises(SystemExit) as stop:
        main(["view", str(tmp_path), "--port", port])
    assert stop.value.code == 2 and "argument --port: must be a port number" in _error(capsys)


def test_view_refuses_a_device_that_is_not_there(tmp_path, capsys):
    assert main(["view", str(tmp_path), "--device", "tpu", "--seconds", "0"]) == 1
    assert "--device" in _error(capsys)


def test_make_depth_data_refuses_to_write_into_a_data_set(tiny_traverse, capsys):
    before = sorted(p.name for p in tiny_traverse.iterdir())
    assert main(["make-depth-data", "--out", str(tiny_traverse), "--preset", "tiny", "--no-progress"]) == 1
    assert _error(capsys).startswith("warpsplat make-depth-data: error: --out: ")
    assert sorted(p.name for p in tiny_traverse.iterdir()) == before


@pytest.mark.parametrize("command", [["train-stereo", "{d}", "--steps", "1"], ["train-mono", "{d}", "--steps", "1"],
                                     ["train-seg", "{d}", "--epochs", "1", "--warmup-epochs", "0"],
                                     ["train-seg-zoo", "{d}", "--archs", "manet", "--epochs", "1",
                                      "--warmup-epochs", "0"],
                                     ["make-depth-data", "--preset", "tiny"]])
def test_a_training_refuses_an_out_folder_of_something_else(tiny_spirals, tmp_path, capsys, command):
    run = tmp_path / "run"  # what a newcomer may pass by mistake: a mapping run folder
    run.mkdir()
    (run / "run.json").write_text("{}")
    argv = [a.format(d=tiny_spirals) for a in command] + ["--out", str(run), "--device", "cpu", "--no-progress"]
    assert main(argv + (["--workers", "0"] if command[0] in ("train-stereo", "train-mono") else [])) == 1
    assert _error(capsys).startswith(f"warpsplat {command[0]}: error: --out: {run} ")
    assert [p.name for p in run.iterdir()] == ["run.json"]


@pytest.mark.parametrize("command", [["train-seg", "{d}", "--out", "{o}"], ["train-seg-zoo", "{d}", "--out", "{o}"],
                                     ["train-stereo", "{d}", "--out", "{o}"], ["train-mono", "{d}", "--out", "{o}"],
                                     ["bench-depth", "{d}", "--out", "{o}"], ["bench-seg", "{d}", "--models", "manet",
                                                                              "--out", "{o}"],
                                     ["view", "{d}"], ["export", "{d}", "--dem", "{o}"]])
def test_a_missing_dataset_or_run_folder_is_one_line(tmp_path, capsys, command):
    missing, out = tmp_path / "missing", tmp_path / "out"
    argv = [a.format(d=missing, o=out) for a in command]
    assert main(argv) == 1
    line = _error(capsys)
    assert line.startswith(f"warpsplat {command[0]}: error:") and str(missing) in line


def test_resume_refuses_another_depth_source(tiny_traverse, tmp_path, capsys):
    from warpsplat.mapping.config import MapperConfig
    from warpsplat.mapping.run import RunOptions, run_mapping

    run = tmp_path / "run"
    config = MapperConfig(voxel_size=0.4, iterations_per_frame=1, final_iterations=1)
    opts = RunOptions(checkpoint_every=1, stop_after=1, progress=False, config=config)
    assert run_mapping(tiny_traverse, run, opts) == {"stopped_after": 1}
    before = (run / "checkpoint.pt").read_bytes()
    assert main(["map", str(tiny_traverse), "--out", str(run), "--resume", "--depth", "sgbm", "--no-progress",
                 "--device", "cpu", "--voxel-size", "0.4"]) == 1
    line = _error(capsys)
    assert line.startswith("warpsplat map: error: --resume: ") and "--depth gt (now sgbm)" in line
    assert (run / "checkpoint.pt").read_bytes() == before


@pytest.mark.parametrize("fmt", ["rosbag", "kitti", "tum"])
def test_import_of_a_missing_recording_says_so_before_asking_for_options(tmp_path, capsys, fmt):
    missing = tmp_path / "missing.bag"
    assert main(["import", str(missing), "--out", str(tmp_path / "out"), "--format", fmt, "--no-progress"]) == 1
    assert _error(capsys) == f"warpsplat import: error: {missing}: no such file or folder"
    assert not (tmp_path / "out").exists()


def test_train_seg_names_the_warm_up_longer_than_the_training_by_its_options(tiny_spirals, tmp_path, capsys):
    out = tmp_path / "model"
    assert main(["train-seg", str(tiny_spirals), "--out", str(out), "--epochs", "2", "--warmup-epochs", "3",
                 "--device", "cpu", "--no-progress"]) == 1
    line = _error(capsys)
    assert "--warmup-epochs" in line and "--epochs" in line and "weight_decay" not in line and not out.exists()


@pytest.mark.parametrize("command, kind", [(["train-stereo", "{d}", "--steps", "1", "--workers", "0"], "raft-stereo"),
                                           (["train-mono", "{d}", "--steps", "1", "--workers", "0"], "mono-depth"),
                                           (["train-seg", "{d}", "--epochs", "1", "--warmup-epochs", "0"],
                                            "segmentation")])
def test_a_training_refuses_a_model_folder_of_another_kind(tiny_spirals, tmp_path, capsys, command, kind):
    """A model folder of another kind is not trained over (its weights were replaced and its card relabelled)."""
    import json

    from warpsplat.perception.model_card import CARD_FORMAT, CARD_VERSION

    model = tmp_path / "model"
    model.mkdir()
    held = "mono-depth" if kind == "segmentation" else "segmentation"
    (model / "card.json").write_text(json.dumps({"format": CARD_FORMAT, "version": CARD_VERSION, "kind": held}))
    argv = [a.format(d=tiny_spirals) for a in command] + ["--out", str(model), "--device", "cpu", "--no-progress"]
    assert main(argv) == 1
    assert _error(capsys) == (f"warpsplat {command[0]}: error: --out: {model} holds a {held} model (card.json), "
                              f"not a {kind} one; use another --out")
    assert [p.name for p in model.iterdir()] == ["card.json"]
