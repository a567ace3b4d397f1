"""What a new user meets first: every command's --help (each option with a help line and its default,
no reST markup), devices that do not exist, run folders that are not empty, a folder with no data
set, damaged frames (skipped and counted, or --strict), and Warp's CUDA-driver notice on CPU machines."""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import shutil
import subprocess
import sys
import warnings

import numpy as np
import pytest
import torch

from warpsplat._warp import NO_CUDA_DRIVER, available_devices, passed_on
from warpsplat.checkpoint import load as load_checkpoint
from warpsplat.cli import build_parser, main
from warpsplat.dataset import DatasetError, frame_file
from warpsplat.mapping.run import CHECKPOINT, DamagedFrameWarning, RunOptions, run_mapping
from warpsplat.mapping.config import MapperConfig

# a few seconds: one coarse voxel grid, no optimisation
FAST = ["--voxel-size", "0.5", "--iterations-per-frame", "0", "--final-iterations", "0", "--device", "cpu",
        "--no-progress"]
FAST_CONFIG = MapperConfig(voxel_size=0.5, iterations_per_frame=0, final_iterations=0)
MISSING_CUDA = "cuda:99"  # no machine has it


def _commands() -> dict[str, argparse.ArgumentParser]:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def test_every_option_of_every_command_has_help_and_shows_its_default():
    commands = _commands()
    assert {"simulate", "map", "eval", "demo"} <= set(commands)
    checked = 0
    for name, parser in commands.items():
        text = parser.format_help()
        assert "``" not in text and ":func:" not in text, name
        formatter = parser._get_formatter()
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            label = f"{name} {'/'.join(action.option_strings) or action.dest}"
            assert action.help and action.help.strip(), f"{label}: no help line"
            words = re.sub(r"\(?default[^)]*\)?", "", formatter._expand_help(action)).strip(" ;,")
            assert words, f"{label}: the help gives only the default"
            if action.option_strings and not action.required:
                shown = formatter._expand_help(action)
                assert "default" in shown, f"{label}: help does not give the default: {shown!r}"
                assert shown in " ".join(text.split()) or shown.split()[0] in text, label
                checked += 1
    assert checked >= 25


@pytest.mark.parametrize("command", ["train-stereo", "train-mono"])
def test_the_data_loader_takes_no_more_workers_than_cores_unless_told(command, monkeypatch):
    from warpsplat.perception.raft_stereo import cli as training_cli

    monkeypatch.setattr(training_cli, "usable_cores", lambda: 2)
    parse = build_parser(command).parse_args
    assert training_cli.settings_from_args(parse([command, "d", "--out", "o"])).num_workers == 2
    assert training_cli.settings_from_args(parse([command, "d", "--out", "o", "--workers", "3"])).num_workers == 3


def test_help_text_wraps_and_reads_as_plain_text(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["map", "--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert "--max-frames" in out and "(default: all)" in out and "(default: 5)" in out
    assert "``" not in out


def _argv_naming_only_new_paths(command: str, parser: argparse.ArgumentParser, root) -> list[str]:
    """``command`` with each positional and each required option given a path under ``root`` that is
    not there yet (whatever the command would read or write)."""
    argv = [command]
    for action in parser._actions:
        if not action.option_strings:
            argv.append(str(root / f"in_{action.dest}"))
        elif action.required:
            argv += [action.option_strings[0], str(root / f"out_{action.dest}")]
    return argv


MISSING_DEVICES = [MISSING_CUDA] + ([] if torch.cuda.is_available() else ["cuda"])
NO_DEVICE = {"import"}  # converts files on the CPU only: it takes no --device


def test_only_the_file_converters_take_no_device():
    assert {c for c, p in _commands().items() if "--device" not in p._option_string_actions} == NO_DEVICE


@pytest.mark.parametrize("device", MISSING_DEVICES)
@pytest.mark.parametrize("command", sorted(set(_commands()) - NO_DEVICE))
def test_a_device_that_is_not_there_is_one_line_naming_the_devices_and_leaves_nothing(command, device, tmp_path,
                                                                                      capsys, monkeypatch):
    parser = _commands()[command]
    assert "--device" in parser._option_string_actions, f"{command} has no --device"
    monkeypatch.chdir(tmp_path)  # default output folders (bench-depth's depth_bench, demo's runs/demo) land here
    assert main(_argv_naming_only_new_paths(command, parser, tmp_path) + ["--device", device]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert device in err[0] and "not available" in err[0] and err[0].startswith(f"warpsplat {command}: error: --device")
    assert ", ".join(available_devices()) in err[0]
    assert list(tmp_path.iterdir()) == []


def test_map_refuses_a_run_folder_that_is_not_empty_and_overwrite_replaces_only_the_run(tmp_path, capsys,
                                                                                       tiny_traverse):
    run = tmp_path / "run"
    run.mkdir()
    (run / "notes.txt").write_text("mine")
    assert main(["map", str(tiny_traverse), "--out", str(run), *FAST]) == 1
    err = capsys.readouterr().err
    assert "not empty" in err and "--resume" in err and "--overwrite" in err
    assert sorted(p.name for p in run.iterdir()) == ["notes.txt"]

    assert main(["map", str(tiny_traverse), "--out", str(run), "--overwrite", "--max-frames", "2", *FAST]) == 0
    first = json.loads((run / "timings.json").read_text())
    assert first["frames_mapped"] == 2
    (run / "renders" / "stale.png").write_bytes(b"x")
    assert main(["map", str(tiny_traverse), "--out", str(run), "--overwrite", "--max-frames", "1", *FAST]) == 0
    assert json.loads((run / "timings.json").read_text())["frames_mapped"] == 1
    assert not (run / "renders" / "stale.png").exists()  # the old run's files went
    assert (run / "notes.txt").read_text() == "mine"  # and nothing else


def test_map_on_a_folder_without_a_data_set_says_how_to_make_one(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["map", str(tmp_path / "empty"), "--out", str(tmp_path / "run"), *FAST]) == 1
    err = capsys.readouterr().err
    assert "meta.json" in err and "warpsplat simulate" in err
    assert not (tmp_path / "run").exists()


def test_a_data_set_and_a_run_given_for_each_other_are_named_for_what_they_are(tiny_traverse, tmp_path, capsys):
    before = sorted(p.name for p in tiny_traverse.iterdir())
    for overwrite in ([], ["--overwrite"]):  # --out DATA: refused, --overwrite or not
        assert main(["map", str(tiny_traverse), "--out", str(tiny_traverse), *overwrite, *FAST]) == 1
        assert capsys.readouterr().err.strip() == (f"warpsplat map: error: --out: {tiny_traverse} is a data set folder "
                                                   "(meta.json); a run goes into a folder of its own")
    assert sorted(p.name for p in tiny_traverse.iterdir()) == before
    for command in (["eval", str(tiny_traverse)], ["export", str(tiny_traverse), "--dem", str(tmp_path / "dem")],
                    ["view", str(tiny_traverse)]):  # a data set given for RUN
        assert main(command) == 1
        assert f"{tiny_traverse} is a data set, not a run: map it first ('warpsplat map {tiny_traverse} --out RUN')" \
            in capsys.readouterr().err
    run = tmp_path / "run"
    assert main(["map", str(tiny_traverse), "--out", str(run), "--max-frames", "1", *FAST]) == 0
    assert capsys.readouterr().out.startswith("mapped 1 frame: ")
    assert main(["map", str(run), "--out", str(tmp_path / "run2"), *FAST]) == 1  # a run given for DATA
    assert f"{run} is a mapping run, not a data set (its data set: {tiny_traverse})" in capsys.readouterr().err
    kept = sorted(p.name for p in run.iterdir())
    for overwrite in ([], ["--overwrite"]):  # a data set written into a run folder: refused, --overwrite or not
        assert main(["simulate", "--preset", "tiny", "--out", str(run), *overwrite, "--no-progress"]) == 1
        assert capsys.readouterr().err.strip() == (f"warpsplat simulate: error: --out: {run} is a mapping run folder "
                                                   "(run.json); a data set goes into a folder of its own")
    from warpsplat.importers.writer import check_out

    with pytest.raises(ValueError, match="is a mapping run folder"):
        check_out(run, overwrite=True)
    assert sorted(p.name for p in run.iterdir()) == kept


def test_simulate_names_the_resume_and_overwrite_flags_only(tmp_path, capsys):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "x").write_text("")
    assert main(["simulate", "--out", str(tmp_path / "out"), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "--overwrite" in err and "--resume" in err and "overwrite=True" not in err


@pytest.mark.parametrize("argv, said", [
    (["--preset", "tiny", "--seed", "0"], "holds the complete traverse data set 'tiny' (seed 0) already: nothing to resume"),
    (["--preset", "tiny", "--seed", "1"], "holds a traverse of other settings: --seed 0 (now 1)"),
    (["--preset", "tiny", "--dataset", "spirals"], "holds a data set of another kind, not a spirals set"),
    (["--preset", "tiny", "--out", "{other}"], "is not empty (it holds no interrupted traverse simulation for --resume")])
def test_simulate_resume_says_what_the_folder_holds(tiny_traverse, tmp_path, capsys, argv, said):
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    before = sorted(p.name for p in tiny_traverse.iterdir())
    argv = ["simulate", "--out", str(tiny_traverse), *[a.format(other=other) for a in argv], "--resume", "--no-progress"]
    assert main(argv) == (0 if "nothing to resume" in said else 1)
    captured = capsys.readouterr()
    assert said in (captured.out if "nothing to resume" in said else captured.err.strip().splitlines()[-1])
    assert sorted(p.name for p in tiny_traverse.iterdir()) == before
    assert [p.name for p in other.iterdir()] == ["notes.txt"]


def _damaged_copy(src, dst):
    """The tiny traverse with frame 1's left PNG truncated and frame 3's depth of the wrong shape."""
    shutil.copytree(src, dst)
    png = dst / frame_file("left", 1)
    png.write_bytes(png.read_bytes()[:100])
    depth = dst / frame_file("depth", 3)
    np.save(depth, np.ones((7, 5), np.float32))
    return dst, png, depth


def test_damaged_frames_are_skipped_with_a_warning_naming_the_file_and_counted(tmp_path, tiny_traverse):
    data, png, depth = _damaged_copy(tiny_traverse, tmp_path / "data")
    run = tmp_path / "run"
    with pytest.warns(DamagedFrameWarning) as record:
        summary = run_mapping(data, run, RunOptions(progress=False, config=FAST_CONFIG))
    messages = [str(w.message) for w in record if w.category is DamagedFrameWarning]
    assert len(messages) == 2 and str(png) in messages[0] and str(depth) in messages[1]
    assert summary["frames_mapped"] == 3 and [s["frame"] for s in summary["skipped_frames"]] == [1, 3]
    settings = json.loads((run / "run.json").read_text())
    assert [(s["frame"], s["file"]) for s in settings["skipped_frames"]] == [(1, str(png)), (3, str(depth))]
    assert sorted(r["frame"] for r in load_checkpoint(run / CHECKPOINT)["mapper"]["frame_log"]) == [0, 2, 4]


def test_a_damaged_held_out_frame_is_skipped_too(tmp_path, tiny_traverse):
    data, _, _ = _damaged_copy(tiny_traverse, tmp_path / "data")
    with pytest.warns(DamagedFrameWarning):
        summary = run_mapping(data, tmp_path / "run", RunOptions(progress=False, config=FAST_CONFIG, holdout_every=2))
    assert summary["held_out_frames"] == [] and [s["frame"] for s in summary["skipped_frames"]] == [1, 3]
    assert summary["frames_mapped"] == 3


def test_strict_stops_at_the_first_damaged_frame_and_keeps_a_checkpoint(tmp_path, tiny_traverse, capsys):
    data, png, _ = _damaged_copy(tiny_traverse, tmp_path / "data")
    run = tmp_path / "run"
    with pytest.raises(DatasetError) as err:
        run_mapping(data, run, RunOptions(progress=False, config=FAST_CONFIG, strict=True))
    assert err.value.path == png
    state = load_checkpoint(run / CHECKPOINT)
    assert state["mapper"]["last_frame_index"] == 0 and state["mapper"]["frames_added"] == 1
    assert main(["map", str(data), "--out", str(tmp_path / "run2"), "--strict", *FAST]) == 1
    assert str(png) in capsys.readouterr().err


def test_the_cli_prints_a_skipped_frame_as_one_warning_line(tmp_path, tiny_traverse, capsys):
    data, png, _ = _damaged_copy(tiny_traverse, tmp_path / "data")
    with warnings.catch_warnings():
        # what the interpreter does outside pytest (which records warnings instead): show each through
        # warnings.formatwarning on stderr
        warnings.simplefilter("always")
        warnings.showwarning = lambda m, c, f, n, file=None, line=None: sys.stderr.write(
            warnings.formatwarning(m, c, f, n, line))
        assert main(["map", str(data), "--out", str(tmp_path / "run"), *FAST]) == 0
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.startswith("warning: skipping damaged frame")]
    assert len(lines) == 2 and str(png) in lines[0]
    assert "skipped 2 damaged frame(s)" in captured.out


def test_warp_init_says_nothing_about_cuda_unless_asked():
    notice = f"Warp CUDA warning: {NO_CUDA_DRIVER}. GPU execution will not be available.\n"
    assert passed_on(notice + "Warp something else\n") == "Warp something else\n"
    code = "import warpsplat._warp as w; w.init(); import warp as wp; print(wp.get_device('cpu'))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          env={k: v for k, v in __import__("os").environ.items() if k != "WARPSPLAT_VERBOSE"})
    assert proc.returncode == 0, proc.stderr
    assert "CUDA" not in proc.stderr and "cpu" in proc.stdout


def test_a_resumed_run_keeps_the_frames_it_skipped_before(tmp_path, tiny_traverse):
    data, _, _ = _damaged_copy(tiny_traverse, tmp_path / "data")
    run = tmp_path / "run"
    opts = RunOptions(progress=False, config=FAST_CONFIG, checkpoint_every=1)
    with pytest.warns(DamagedFrameWarning):
        assert run_mapping(data, run, dataclasses.replace(opts, stop_after=2)) == {"stopped_after": 2}
    assert [k["frame"] for k in load_checkpoint(run / CHECKPOINT)["skipped_frames"]] == [1]
    with pytest.warns(DamagedFrameWarning):
        summary = run_mapping(data, run, dataclasses.replace(opts, resume=True))
    assert [k["frame"] for k in summary["skipped_frames"]] == [1, 3]
    assert [k["frame"] for k in json.loads((run / "run.json").read_text())["skipped_frames"]] == [1, 3]
    assert summary["frames_mapped"] == 3


def test_each_command_is_added_by_the_module_the_table_names_and_only_it_is_imported():
    """``warpsplat <command>`` builds the parser from that command's module alone (SUBCOMMANDS), so
    the table must match what the modules add; and a fresh interpreter that builds the ``map`` parser
    has not imported the simulator (trimesh) or the evaluation (SciPy)."""
    from warpsplat.cli import SUBCOMMANDS

    assert set(_commands()) == set(SUBCOMMANDS)
    for command in SUBCOMMANDS:
        sub = next(a for a in build_parser(command)._actions if isinstance(a, argparse._SubParsersAction))
        assert command in sub.choices, command
    code = ("import sys; from warpsplat.cli import build_parser; build_parser('map'); "
            "print(sorted(m for m in ('warpsplat.sim.simulate', 'warpsplat.eval', 'trimesh', 'scipy.spatial') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out
