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


def test_the_cli_sets_the_spirals_distances_and_refuses_bad_ones(tmp_path, capsys):
    import json

    import numpy as np

    from warpsplat.cli import main
    from warpsplat.dataset import SpiralsDataset

    args = ["simulate", "--dataset", "spirals", "--preset", "tiny", "--scenes", "1,0,0", "--frames-per-scene", "2",
            "--device", "cpu", "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "far"), "--radius", "30,3.5", "--other-distance", "1.5,2.5"]) == 0
    meta = json.loads((tmp_path / "far" / "meta.json").read_text())
    assert tuple(meta["config"]["radius"]) == (30.0, 3.5) and tuple(meta["config"]["other_distance"]) == (1.5, 2.5)
    first = SpiralsDataset(tmp_path / "far", "train")[0]  # the spiral starts 30 m out, looking at its target
    assert float(np.linalg.norm(first.c2w[:2, 3].numpy())) == pytest.approx(30.0, rel=0.1)
    target, *others = json.loads((tmp_path / "far" / "train" / "scene_000" / "meta.json").read_text())["objects"]
    assert others and all(1.5 <= np.hypot(o["position"][0] - target["position"][0],
                                          o["position"][1] - target["position"][1]) <= 2.5 for o in others)
    for option, bad, said in (("--radius", "30", "--radius must be two distances"),
                              ("--radius", "x,3", "--radius must be two distances"),
                              ("--radius", "0,3", "radius must be two positive distances"),
                              ("--other-distance", "3", "--other-distance must be two distances"),
                              ("--other-distance", "5,2", "other_distance must be an interval")):
        assert main([*args, "--out", str(tmp_path / "bad"), option, bad]) == 1
        assert said in capsys.readouterr().err and not (tmp_path / "bad" / "meta.json").exists()
    assert main(["simulate", "--preset", "tiny", "--out", str(tmp_path / "t"), "--radius", "30,3.5"]) == 1
    assert "only for --dataset spirals" in capsys.readouterr().err
