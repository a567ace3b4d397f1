"""What 'warpsplat map' refuses before it writes anything (a run that would map no frame, --resume with
other settings), what it says when Ctrl-C stops it and when it resumes, and what export says about a folder
that is not empty."""

from __future__ import annotations

import json

import numpy as np
import torch
import pytest

from warpsplat.cli import main
from warpsplat.mapping.run import CHECKPOINT, frames_to_map

from test_cli_newcomer import FAST


@pytest.mark.parametrize("options, named", [(["--holdout-every", "1"], "--holdout-every 1"),
                                             (["--max-frames", "0"], "--max-frames"),
                                             (["--holdout-every", "-2"], "--holdout-every")])
def test_a_run_that_would_map_no_frame_is_refused_and_writes_nothing(options, named, tiny_traverse, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["map", str(tiny_traverse), "--out", str(run), *options, *FAST]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and named in err[0], err
    assert not run.exists()


def test_frames_to_map_holds_out_every_nth_and_keeps_the_rest():
    assert frames_to_map(10, 0, None) == list(range(10))
    assert frames_to_map(10, 5, None) == [0, 1, 2, 3, 5, 6, 7, 8]
    assert frames_to_map(10, 2, 3) == [0, 2]
    assert frames_to_map(1, 2, None) == [0]


def test_resume_with_other_settings_is_refused_naming_each_setting(tiny_traverse, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["map", str(tiny_traverse), "--out", str(run), "--max-frames", "2", *FAST]) == 0
    before = {p.name: p.stat().st_mtime_ns for p in run.iterdir()}
    capsys.readouterr()
    assert FAST[:6] == ["--voxel-size", "0.5", "--iterations-per-frame", "0", "--final-iterations", "0"]
    other = ["--voxel-size", "0.4", "--iterations-per-frame", "0", "--final-iterations", "3", *FAST[6:]]
    assert main(["map", str(tiny_traverse), "--out", str(run), "--resume", *other]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "--voxel-size 0.5 (now 0.4)" in err[0] and "--final-iterations 0 (now 3)" in err[0]
    assert "--iterations-per-frame" not in err[0]  # the same as before: not named
    assert {p.name: p.stat().st_mtime_ns for p in run.iterdir()} == before  # nothing in RUN changed


@pytest.mark.parametrize("other, named", [(["--holdout-every", "2"], "--holdout-every 0 (now 2)"),
                                          (["--max-depth", "10"], "--max-depth 20.0 (now 10.0)")])
def test_resume_of_a_cut_off_run_with_another_setting_names_it_once(other, named, tiny_traverse, tmp_path, capsys):
    from warpsplat.mapping.config import MapperConfig
    from warpsplat.mapping.run import RunOptions, run_mapping

    run = tmp_path / "run"
    config = MapperConfig(voxel_size=0.5, iterations_per_frame=0, final_iterations=0)
    assert run_mapping(tiny_traverse, run, RunOptions(checkpoint_every=1, stop_after=2, progress=False,
                                                      config=config)) == {"stopped_after": 2}
    before = (run / CHECKPOINT).read_bytes()
    assert main(["map", str(tiny_traverse), "--out", str(run), "--resume", *FAST, *other]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and named in err[0] and err[0].count(named.split()[0]) == 1, err
    assert "loss." not in err[0]  # an inner name of the same option is not named beside it
    assert (run / CHECKPOINT).read_bytes() == before


def test_resume_with_other_sources_and_settings_names_every_one(tiny_traverse, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["map", str(tiny_traverse), "--out", str(run), "--max-frames", "2", *FAST]) == 0
    before = (run / CHECKPOINT).read_bytes()
    capsys.readouterr()
    other = ["--depth", "sgbm", "--semantics", "model:elsewhere", "--holdout-every", "3"]
    assert main(["map", str(tiny_traverse), "--out", str(run), "--resume", "--max-frames", "2", *FAST, *other]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    for named in ("--depth gt (now sgbm)", "--semantics gt (now model:elsewhere)", "--holdout-every 0 (now 3)"):
        assert named in err[0], err[0]
    assert "disparity_sigma" not in err[0]  # what --depth sets for exact depth is not named beside it
    assert (run / CHECKPOINT).read_bytes() == before


def test_resume_without_the_semantics_a_run_was_mapped_with_names_them(tiny_traverse, tmp_path, capsys):
    # a recording without labels, mapped with --semantics manet: a resume without it names the run's source,
    # not the data set's missing labels (the default source, gt, reads labels)
    import shutil

    import torch

    from warpsplat.mapping.config import MapperConfig
    from warpsplat.mapping.run import RunOptions, run_mapping

    data, run = tmp_path / "data", tmp_path / "run"
    shutil.copytree(tiny_traverse, data)
    meta = json.loads((data / "meta.json").read_text())
    (data / "meta.json").write_text(json.dumps({**meta, "frame_folders": ["left", "right", "depth"]}))
    config = MapperConfig(voxel_size=0.5, iterations_per_frame=0, final_iterations=0)
    with pytest.raises(ValueError, match="no ground-truth labels"):  # what the data set lacks, for a fresh run
        run_mapping(data, tmp_path / "fresh", RunOptions(progress=False, config=config))
    # the checkpoint of a run mapped with manet (mapped here with gt labels, then marked: only its record counts)
    run_mapping(tiny_traverse, run, RunOptions(checkpoint_every=1, stop_after=2, progress=False, config=config))
    state = torch.load(run / CHECKPOINT, weights_only=False)
    torch.save({**state, "sources": {**state["sources"], "semantics": "manet"}}, run / CHECKPOINT)
    assert main(["map", str(data), "--out", str(run), "--resume", *FAST]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--semantics manet (now gt)" in err[0] and "labels" not in err[0], err


def test_resume_of_a_finished_run_says_so_and_refuses_more_frames(tiny_traverse, tmp_path, capsys):
    run = tmp_path / "run"
    argv = ["map", str(tiny_traverse), "--out", str(run), *FAST]
    assert main(argv + ["--max-frames", "2"]) == 0
    capsys.readouterr()
    timings = json.loads((run / "timings.json").read_text())
    assert main(argv + ["--max-frames", "2", "--resume"]) == 0
    out = capsys.readouterr().out
    assert "holds a finished run (2 frames mapped, up to frame 1): nothing left to map" in out
    # its last line says the run was kept, with its own time, not that it was mapped now
    assert out.strip().splitlines()[-1].startswith("kept the finished run of 2 frames: ")
    assert f"mapped earlier in {timings['total_seconds']:.1f} s -> {run}" in out
    again = json.loads((run / "timings.json").read_text())  # the files written again keep the run's own times
    assert {k: again[k] for k in ("total_seconds", "traverse_seconds", "frames_this_session")} == \
        {k: timings[k] for k in ("total_seconds", "traverse_seconds", "frames_this_session")}
    before = (run / CHECKPOINT).read_bytes()
    assert main(argv + ["--resume"]) == 1  # all 5 frames now: the finished map had its final pass
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "finished run" in err[0] and "--overwrite" in err[0], err
    assert (run / CHECKPOINT).read_bytes() == before


def _interrupt_at_frame(monkeypatch, index: int):
    """Ctrl-C while the depth of frame ``index`` is computed."""
    import warpsplat.mapping.run as run_module

    real = run_module.make_depth_estimator

    def make(name, **options):
        estimate = real(name, **options)

        def depth(frame):
            if frame.index == index:
                raise KeyboardInterrupt
            return estimate(frame)

        return depth

    monkeypatch.setattr(run_module, "make_depth_estimator", make)


def test_ctrl_c_says_which_checkpoint_is_in_the_run_and_resume_says_where_it_goes_on(tiny_traverse, tmp_path,
                                                                                      capsys, monkeypatch):
    run = tmp_path / "run"
    argv = ["map", str(tiny_traverse), "--out", str(run), "--checkpoint-every", "2", *FAST]
    with monkeypatch.context() as patch:
        _interrupt_at_frame(patch, 3)
        assert main(argv) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("interrupted: ") and str(run / CHECKPOINT) in err[0]
    assert "up to frame 1 (2 frames mapped); the same command with --resume continues from it" in err[0]
    assert "demo" not in err[0]  # only what applies to 'warpsplat map'
    assert main(argv + ["--resume"]) == 0
    out = capsys.readouterr().out
    assert "2 frames mapped, up to frame 1; going on from frame 2" in out
    assert json.loads((run / "timings.json").read_text())["frames_mapped"] == 5


def test_ctrl_c_before_the_first_checkpoint_says_there_is_none(tiny_traverse, tmp_path, capsys, monkeypatch):
    run = tmp_path / "run"
    _interrupt_at_frame(monkeypatch, 0)
    assert main(["map", str(tiny_traverse), "--out", str(run), *FAST]) == 130
    err = capsys.readouterr().err
    assert "no checkpoint" in err and "--resume starts the run again" in err and "demo" not in err
    assert not (run / CHECKPOINT).exists()


def test_export_refuses_a_folder_that_is_not_empty_unless_overwrite(tiny_traverse, tmp_path, capsys):
    run, dem = tmp_path / "run", tmp_path / "dem"
    assert main(["map", str(tiny_traverse), "--out", str(run), "--max-frames", "2", *FAST]) == 0
    export = ["export", str(run), "--dem", str(dem), "--cell-size", "0.2", "--no-progress"]
    assert main(export) == 0
    elevation = np.load(dem / "elevation.npy")
    (dem / "notes.txt").write_text("mine")
    capsys.readouterr()
    assert main(export[:5] + ["0.25", "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert f"--dem: {dem} is not empty" in err and "--overwrite" in err
    assert np.array_equal(np.load(dem / "elevation.npy"), elevation, equal_nan=True)  # the earlier export is untouched
    assert main(export[:5] + ["0.25", "--no-progress", "--overwrite"]) == 0
    assert np.load(dem / "elevation.npy").shape != elevation.shape  # replaced by the 25 cm export
    assert (dem / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dem", "run"]  # no staging folder left


def test_export_of_an_empty_map_says_so_in_words_and_writes_nothing(tmp_path, capsys):
    from warpsplat.mapping.gaussian_map import GaussianMap

    GaussianMap(device="cpu").export_ply(tmp_path / "empty.ply")
    assert main(["export", str(tmp_path / "empty.ply"), "--dem", str(tmp_path / "dem"), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "holds no Gaussians" in err and "gmap" not in err and "means" not in err
    assert not (tmp_path / "dem").exists()


def test_a_run_whose_frames_give_no_depth_in_range_says_its_map_is_empty_and_so_do_its_readers(tiny_traverse,
                                                                                             tmp_path, capsys):
    import warnings

    run = tmp_path / "run"
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        assert main(["map", str(tiny_traverse), "--out", str(run), *FAST, "--max-depth", "0.1"]) == 0
    assert [str(w.message) for w in said] == [f"{run}: the map is empty: no frame gave a depth within --max-depth "
                                              "0.1 m of its camera"]
    capsys.readouterr()
    for command in (["eval", str(run), "--no-figures"], ["export", str(run), "--dem", str(tmp_path / "dem")],
                    ["view", str(run), "--seconds", "0"]):
        assert main(command + (["--no-progress"] if command[0] != "view" else [])) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "the map holds no Gaussians (its frames gave no depth within the mapping range" in err[0]
    assert not (tmp_path / "dem").exists()


@pytest.mark.parametrize("depth", ["gt", "sgbm"])
def test_a_checkpoint_saved_before_seed_fusion_resumes_with_the_sources_noise_and_unknown_variances(
        depth, tiny_traverse, tmp_path):
    from warpsplat.checkpoint import load, save_atomic
    from warpsplat.constants import STEREO_DISPARITY_SIGMA, UNKNOWN_DEPTH_VARIANCE
    from warpsplat.mapping.config import MapperConfig
    from warpsplat.mapping.run import RunOptions, run_mapping

    run = tmp_path / "run"
    opts = RunOptions(depth_source=depth, checkpoint_every=1, stop_after=2, progress=False,
                      config=MapperConfig(voxel_size=0.5, iterations_per_frame=0, final_iterations=0))
    assert run_mapping(tiny_traverse, run, opts) == {"stopped_after": 2}
    state = load(run / CHECKPOINT)
    del state["mapper"]["config"]["fusion"], state["mapper"]["fusion"]  # as such a checkpoint was written
    save_atomic(state, run / CHECKPOINT)
    seen = {}
    real_add = __import__("warpsplat.mapping.mapper", fromlist=["Mapper"]).Mapper.add_frame

    def spy(self, frame, *args, **kwargs):  # the resumed mapper, as it maps its next frame
        seen.setdefault("noise", self.config.fusion.disparity_sigma)
        seen.setdefault("variance", self.fusion.variance.clone())
        return real_add(self, frame, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("warpsplat.mapping.mapper.Mapper.add_frame", spy)
        summary = run_mapping(tiny_traverse, run, RunOptions(**{**opts.__dict__, "stop_after": None, "resume": True}))
    assert summary["frames_mapped"] > 0
    assert seen["noise"] == (0.0 if depth == "gt" else STEREO_DISPARITY_SIGMA)
    assert torch.equal(seen["variance"], torch.full_like(seen["variance"], UNKNOWN_DEPTH_VARIANCE))
