"""A command that fails leaves no empty --out folder behind (train-stereo, train-mono, make-depth-data
create theirs before the work that can fail), and says what it kept when Ctrl-C stops it."""

from __future__ import annotations

import pytest

from warpsplat.cli import main
from warpsplat.folders import no_empty_folder_left


@pytest.mark.parametrize("command", ["train-stereo", "train-mono"])
def test_training_stopped_before_its_first_checkpoint_leaves_no_model_folder(command, tiny_spirals, tmp_path,
                                                                              monkeypatch, capsys):
    import torch.utils.data

    def interrupted(self):
        raise KeyboardInterrupt  # Ctrl-C as the first batch loads

    monkeypatch.setattr(torch.utils.data.DataLoader, "__iter__", interrupted)
    model = tmp_path / "model"
    assert main([command, str(tiny_spirals), "--out", str(model), "--device", "cpu", "--workers", "0",
                 "--no-progress"]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert not model.exists()


def test_make_depth_data_stopped_before_any_set_leaves_no_folder(tmp_path, monkeypatch, capsys):
    import warpsplat.sim.spirals

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(warpsplat.sim.spirals, "simulate_spirals", interrupted)
    out = tmp_path / "depth_data"
    assert main(["make-depth-data", "--out", str(out), "--preset", "tiny", "--device", "cpu", "--no-progress"]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert not out.exists()


def test_a_folder_that_was_there_or_is_not_empty_stays(tmp_path):
    kept = tmp_path / "kept"
    kept.mkdir()
    with pytest.raises(RuntimeError), no_empty_folder_left(kept):
        raise RuntimeError("x")
    assert kept.is_dir()  # it was there before
    written = tmp_path / "written"
    with pytest.raises(RuntimeError), no_empty_folder_left(written):
        written.mkdir()
        (written / "part").write_text("resumable work")
        raise RuntimeError("x")
    assert (written / "part").is_file()  # what a failed command wrote is kept (it resumes from it)


def _interrupted(*args, **kwargs):
    raise KeyboardInterrupt  # Ctrl-C part way


def test_simulate_stopped_says_what_it_kept_and_how_to_go_on(tmp_path, monkeypatch, capsys):
    import importlib

    monkeypatch.setattr(importlib.import_module("warpsplat.sim.simulate"), "simulate", _interrupted)
    out = tmp_path / "data"
    assert main(["simulate", "--out", str(out), "--no-progress"]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"interrupted: what was written is kept in {out}: the same command with --resume goes on from it"]


@pytest.mark.parametrize("resume, said", [(False, "nothing of the evaluation is kept; with --resume each scored part"),
                                          (True, "the parts scored so far are kept in {parts}: the same command")])
def test_eval_stopped_says_what_it_kept_and_how_to_go_on(tiny_traverse, tmp_path, monkeypatch, capsys, resume, said):
    import warpsplat.eval.evaluate

    from test_cli_newcomer import FAST

    run = tmp_path / "run"
    assert main(["map", str(tiny_traverse), "--out", str(run), "--max-frames", "2", *FAST]) == 0
    capsys.readouterr()
    monkeypatch.setattr(warpsplat.eval.evaluate, "evaluate", _interrupted)
    assert main(["eval", str(run), "--no-progress"] + (["--resume"] if resume else [])) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and said.format(parts=run / "eval_parts") in err[0], err


def test_demo_stopped_says_what_it_kept_and_how_to_go_on(tmp_path, monkeypatch, capsys):
    import warpsplat.demo

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt("a cell was cut off")  # what a stage says it kept

    monkeypatch.setattr(warpsplat.demo, "run_demo", interrupted)
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--preset", "tiny", "--no-progress"]) == 130
    assert capsys.readouterr().err.strip().splitlines() == [
        f"interrupted: a cell was cut off; what was done is kept in {out}: run the same command again to resume it"]
