"""`warpsplat demo --preset paper-slice`, test-sized: the tiny-slice preset runs the same job (slice
simulation, cells in two worker processes, breakdown, report beside the paper's Table 5), and its
scores equal those of the same cells mapped one after another in this process."""

from __future__ import annotations

import json

import pytest

from warpsplat.demo import STAGES_FILE, preset_defaults, run_demo, slice_config
from warpsplat.eval.evaluate import PARTS_FOLDER, RESULTS_FILE
from warpsplat.mapping.config import MapperConfig
from test_demo_resume import _comparable

CONFIG = slice_config(final_iterations=2)


def _run(out, workers, report=None):
    return run_demo(out, preset="tiny-slice", device="cpu", depth_sources=["gt"], config=CONFIG, holdout_every=2,
                    mapped_every=1, progress=False, workers=workers, report_path=report)


@pytest.mark.slow
def test_tiny_slice_job_in_two_workers_equals_one_process(tmp_path):
    doc = tmp_path / "docs" / "paper_slice.md"
    report = _run(tmp_path / "two", 2, doc)
    assert report == doc
    text = doc.read_text()
    for heading in ("## Table 5: ours beside the seed paper's", "## Issue 29's targets: map fidelity",
                    "## Issue 18's targets on the slice", "## Where 3DGS loses to the point cloud, and why (measured)", "## Summary (the paper's Table 3)"):
        assert heading in text
    assert "| 3DGS | ground truth (gt) | ground truth (gt) |" in text and "/ 4.7 |" in text
    figures = sorted(p.name for p in (doc.parent / "images" / "paper_slice").iterdir())
    kinds = {p.split("_", 2)[-1] for p in figures}  # each cell's: the breakdown drawn by range too
    assert figures and kinds == {"top_down.png", "depth_errors.png", "range_precision.png"}
    assert "](images/paper_slice/" in text

    stages = json.loads((tmp_path / "two" / STAGES_FILE).read_text())
    cells = [e["name"] for e in json.loads((tmp_path / "two" / "ablation.json").read_text())["cells"]
             if e["available"]]
    assert len(cells) >= 2  # ground-truth depth x (ground-truth labels, the shipped model when there)
    for name in cells:
        for stage in (f"map {name}", f"eval {name}"):  # timed in the workers, merged into the job's log
            assert stages[stage]["done"] and stages[stage]["runs"] == 1 and stages[stage]["cpu_seconds"] > 0
        assert (tmp_path / "two" / "runs" / name / PARTS_FOLDER / "breakdown.json").is_file()
        assert not (tmp_path / "two" / "runs" / name / "stages.json").exists()

    _run(tmp_path / "one", 1)
    for name in cells:
        got, want = (json.loads((tmp_path / w / "runs" / name / RESULTS_FILE).read_text()) for w in ("two", "one"))
        assert _comparable(got) == _comparable(want), name
        got, want = (json.loads((tmp_path / w / "runs" / name / PARTS_FOLDER / "breakdown.json").read_text())
                     for w in ("two", "one"))
        assert got == want


def test_slice_presets_map_with_the_mappers_defaults_but_the_iterations():
    d = preset_defaults("paper-slice")
    base = MapperConfig().to_dict()
    got = d["config"].to_dict()
    assert {k for k in base if base[k] != got[k]} == {"iterations_per_frame", "final_iterations"}
    assert d["depth_sources"] == ["gt", "sgbm"] and d["workers"] == 2
    assert preset_defaults("tiny-slice") == d


@pytest.mark.parametrize("args, named", [(["--workers", "0"], "--workers"),
                                         (["--semantics", "nosuch"], "--semantics: the demo")])
def test_demo_refuses_bad_workers_and_sources_before_any_work(tmp_path, capsys, args, named):
    from warpsplat.cli import main

    out = tmp_path / "out"
    assert main(["demo", "--preset", "tiny-slice", "--out", str(out), "--no-progress", *args]) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert named in err and "Traceback" not in err
    assert not out.exists()


@pytest.mark.slow
def test_any_traverse_can_be_broken_down_on_request(tmp_path):
    from warpsplat.cli import main

    out = tmp_path / "out"
    assert main(["demo", "--preset", "tiny", "--out", str(out), "--depth", "gt", "--semantics", "gt", "--breakdown",
                 "--no-progress"]) == 0
    text = (out / "report.md").read_text()
    assert "## Where 3DGS loses to the point cloud, and why (measured)" in text
    assert "### ground truth (gt) depth, ground truth (gt) segmentation" in text and "By range of the nearest" in text
    assert "## Issue 18's targets" not in text  # the slices' and the paper's own sections are theirs
    assert (out / "runs" / "depth-gt_seg-gt" / PARTS_FOLDER / "breakdown.json").is_file()


@pytest.mark.slow
def test_the_demo_maps_with_the_active_region_on_request(tmp_path):
    from warpsplat.cli import main

    out = tmp_path / "out"
    assert main(["demo", "--preset", "tiny", "--out", str(out), "--depth", "gt", "--semantics", "gt", "--active-region",
                 "--no-progress"]) == 0
    run = json.loads((out / "runs" / "depth-gt_seg-gt" / "run.json").read_text())
    settings = json.loads((out / "demo_settings.json").read_text())
    assert run["config"]["active_region"] is True and settings["config"]["active_region"] is True
    others = {k: v for k, v in settings["config"].items() if k != "active_region"}  # (run.json: the source's noise)
    assert others == {k: v for k, v in preset_defaults("tiny")["config"].to_dict().items() if k != "active_region"}
    assert "the active region on" in (out / "report.md").read_text()
