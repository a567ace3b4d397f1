"""`warpsplat demo` resumes every stage: a map and an evaluation cut off part way, then run again,
give the scores of an uninterrupted run (tiny preset, ground-truth depth only)."""

from __future__ import annotations

import json
import shutil

import pytest

from warpsplat.demo import DATASET_FOLDER, STAGES_FILE, demo_config, run_demo
from warpsplat.eval import ablation, evaluate
from warpsplat.eval.evaluate import PART_SECONDS_FILE, PARTS_FOLDER, RESULTS_FILE
from warpsplat.sim.simulate import simulate

CONFIG = demo_config(iterations_per_frame=1, final_iterations=2)


class Killed(RuntimeError):
    pass


def _demo(out):
    return run_demo(out, preset="tiny", device="cpu", depth_sources=["gt"], config=CONFIG, holdout_every=2,
                    mapped_every=2, progress=False, workers=1)  # in-process: the kill is monkeypatched


def _comparable(x):
    """The scores without what differs between two runs by nature: times, speeds, paths."""
    if isinstance(x, dict):
        return {k: _comparable(v) for k, v in x.items()
                if not any(w in k for w in ("second", "fps", "timings")) and k not in ("run", "dataset")}
    if isinstance(x, list):
        return [_comparable(v) for v in x]
    return x


def test_a_cut_off_map_and_evaluation_resume_to_the_uninterrupted_scores(tmp_path, monkeypatch):
    data = simulate("tiny", tmp_path / "data", seed=0, progress=False, device="cpu")
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    for out in (whole, cut):
        shutil.copytree(data, out / DATASET_FOLDER)
    _demo(whole)

    cells = [e["name"] for e in json.loads((whole / "ablation.json").read_text())["cells"] if e["available"]]
    mapping = ablation.run_mapping
    first = []

    def killed_map(dataset_dir, run_dir, options):  # checkpoint every frame, then die after 2 frames
        options.checkpoint_every, options.stop_after = 1, 2
        first.append(run_dir)
        mapping(dataset_dir, run_dir, options)
        raise Killed("map")

    monkeypatch.setattr(ablation, "run_mapping", killed_map)
    with pytest.raises(Killed):
        _demo(cut)
    RUN = first[0].relative_to(cut)
    assert (cut / RUN / "checkpoint.pt").is_file() and not (cut / RUN / "timings.json").exists()
    monkeypatch.setattr(ablation, "run_mapping", mapping)

    def killed_density(*args, **kwargs):
        raise Killed("eval")

    monkeypatch.setattr(evaluate, "density_surface", killed_density)
    with pytest.raises(Killed):
        _demo(cut)
    parts = sorted(p.name for p in (cut / RUN / PARTS_FOLDER).iterdir())
    assert parts == ["seconds.json", "surface_3dgs.json", "surface_point_cloud.json", "views.json"]
    kept = json.loads((cut / RUN / PARTS_FOLDER / PART_SECONDS_FILE).read_text())
    assert sorted(kept) == ["surface_3dgs", "surface_point_cloud", "views"] and all(v > 0 for v in kept.values())
    assert not (cut / RUN / RESULTS_FILE).exists()
    monkeypatch.undo()

    scored = []
    surface = evaluate.score_surface
    monkeypatch.setattr(evaluate, "score_surface", lambda *a, **k: scored.append(1) or surface(*a, **k))
    _demo(cut)
    # the first cell's density surface only, then every other cell's three surfaces (never scored yet)
    assert len(scored) == 1 + 3 * (len(cells) - 1)
    for name in cells:
        want = json.loads((whole / "runs" / name / RESULTS_FILE).read_text())
        got = json.loads((cut / "runs" / name / RESULTS_FILE).read_text())
        assert _comparable(got) == _comparable(want), name
    # each part's seconds: those scored before the cut keep theirs, the rest are timed now
    seconds = json.loads((cut / RUN / RESULTS_FILE).read_text())["eval_seconds"]
    assert {k: seconds[k] for k in kept} == kept
    assert set(seconds) == {"views", "surface_3dgs", "surface_point_cloud", "density_surface", "dems", "perception"}
    stages = json.loads((cut / STAGES_FILE).read_text())
    assert stages[f"map {RUN.name}"]["runs"] == 2 and stages[f"map {RUN.name}"]["done"]
    assert stages[f"eval {RUN.name}"]["runs"] == 2 and stages[f"eval {RUN.name}"]["done"]
    assert "| **all stages** |" in (cut / "report.md").read_text()

    before = (cut / RUN / RESULTS_FILE).stat().st_mtime_ns
    _demo(cut)  # all done: nothing is mapped or scored again
    assert (cut / RUN / RESULTS_FILE).stat().st_mtime_ns == before


def test_a_first_call_cut_off_mid_evaluation_keeps_the_parts_it_scored(tmp_path, monkeypatch):
    simulate("tiny", tmp_path / "out" / DATASET_FOLDER, seed=0, progress=False, device="cpu")

    def killed_density(*args, **kwargs):
        raise Killed("eval")

    monkeypatch.setattr(evaluate, "density_surface", killed_density)
    with pytest.raises(Killed):
        _demo(tmp_path / "out")  # no earlier call: nothing to resume, the map made afresh
    runs = [p for p in (tmp_path / "out" / "runs").iterdir() if (p / PARTS_FOLDER).is_dir()]
    assert len(runs) == 1
    parts = sorted(p.name for p in (runs[0] / PARTS_FOLDER).iterdir())
    assert parts == ["seconds.json", "surface_3dgs.json", "surface_point_cloud.json", "views.json"]
