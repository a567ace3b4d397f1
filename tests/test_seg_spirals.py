"""The spirals set for training: simulated in worker processes or resumed after an interruption, it
is the same set, file for file."""

import dataclasses
import filecmp

import pytest

from warpsplat.sim import CameraConfig, spirals_preset
from warpsplat.sim import spirals as spirals_module
from warpsplat.sim.spirals import PROGRESS_FILE, simulate_spirals


def _cfg():
    return dataclasses.replace(spirals_preset("tiny"), camera=CameraConfig(width=32, height=24), scenes=(2, 1, 0),
                               frames_per_scene=2)


def _same_tree(a, b) -> bool:
    cmp = filecmp.dircmp(a, b)
    if cmp.left_only or cmp.right_only or cmp.diff_files or cmp.funny_files:
        return False
    return all(_same_tree(a / d, b / d) for d in cmp.common_dirs)


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    return simulate_spirals(_cfg(), tmp_path_factory.mktemp("serial") / "s", seed=5, progress=False, device="cpu")


def test_workers_write_the_same_set(serial, tmp_path):
    par = simulate_spirals(_cfg(), tmp_path / "p", seed=5, progress=False, device="cpu", workers=2)
    assert _same_tree(serial, par)
    with pytest.raises(ValueError, match="workers"):
        simulate_spirals(_cfg(), tmp_path / "q", workers=0)


def test_an_interrupted_set_resumes_to_the_same_set(serial, tmp_path, monkeypatch):
    real = spirals_module.simulate_scene
    calls = []

    def dies_on_the_second(*args, **kw):
        calls.append(args[2])
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kw)

    monkeypatch.setattr(spirals_module, "simulate_scene", dies_on_the_second)
    with pytest.raises(KeyboardInterrupt):
        simulate_spirals(_cfg(), tmp_path / "r", seed=5, progress=False, device="cpu")
    monkeypatch.setattr(spirals_module, "simulate_scene", real)
    assert (tmp_path / "r" / PROGRESS_FILE).is_file() and not (tmp_path / "r" / "meta.json").exists()
    with pytest.raises(ValueError, match="other settings"):
        simulate_spirals(_cfg(), tmp_path / "r", seed=6, progress=False, device="cpu", resume=True)
    done = simulate_spirals(_cfg(), tmp_path / "r", seed=5, progress=False, device="cpu", resume=True)
    assert _same_tree(serial, done) and not (done / PROGRESS_FILE).exists()


def test_the_cli_sets_the_spirals_radius_and_refuses_a_bad_one(tmp_path, capsys):
    import json

    import numpy as np

    from warpsplat.cli import main
    from warpsplat.dataset import SpiralsDataset

    args = ["simulate", "--dataset", "spirals", "--preset", "tiny", "--scenes", "1,0,0", "--frames-per-scene", "2",
            "--device", "cpu", "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "far"), "--radius", "30,3.5"]) == 0
    meta = json.loads((tmp_path / "far" / "meta.json").read_text())
    assert tuple(meta["config"]["radius"]) == (30.0, 3.5)
    first = SpiralsDataset(tmp_path / "far", "train")[0]  # the spiral starts 30 m out, looking at its target
    assert float(np.linalg.norm(first.c2w[:2, 3].numpy())) == pytest.approx(30.0, rel=0.1)
    for bad, said in (("30", "--radius must be two distances"), ("x,3", "--radius must be two distances"),
                      ("0,3", "radius must be two positive distances")):
        assert main([*args, "--out", str(tmp_path / "bad"), "--radius", bad]) == 1
        assert said in capsys.readouterr().err and not (tmp_path / "bad" / "meta.json").exists()
    assert main(["simulate", "--preset", "tiny", "--out", str(tmp_path / "t"), "--radius", "30,3.5"]) == 1
    assert "only for --dataset spirals" in capsys.readouterr().err
