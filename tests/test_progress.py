"""Progress bars count as 100,000 (not 1e+5), and a task's label names its bars and lines (a demo's worker:
its cell); every long phase of a job has a bar or a line: 'warpsplat map' shows the traverse, the final
iterations and the writing of the run's files."""

from __future__ import annotations

import re

from warpsplat.cli import main
from warpsplat.progress import bar, count, labelled, named, phase


def test_a_label_names_the_bars_started_under_it():
    with labelled("depth-gt_seg-manet"):
        b = bar(total=3, desc="mapping")
        assert b.desc == "depth-gt_seg-manet: mapping"
        b.close()
        with labelled("inner"):
            assert named("x") == "inner: x"
    assert named("mapping") == "mapping"  # the label ends with its block
    assert count(100000) == "100,000" and count(7.0) == "7"


def test_map_counts_its_gaussians_with_thousands_separators(tiny_traverse, tmp_path, capsys):
    argv = ["map", str(tiny_traverse), "--out", str(tmp_path / "run"), "--voxel-size", "0.2",
            "--iterations-per-frame", "0", "--final-iterations", "0", "--device", "cpu", "--max-frames", "2"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    gaussians = re.findall(r"gaussians=(.+?), loss=", captured.err)  # the postfix: fps=..., gaussians=..., loss=...
    assert gaussians and all(re.fullmatch(r"\d{1,3}(,\d{3})*", g) for g in gaussians), gaussians
    assert int(gaussians[-1].replace(",", "")) >= 1000  # a count that shows the separator
    assert re.search(r"mapped 2 frames: \d{1,3},\d{3} Gaussians \(\d{1,3}(,\d{3})* baseline points\)", captured.out)


def test_a_demo_cells_bars_name_the_cell(tiny_traverse, tmp_path, capsys):
    from warpsplat.demo import demo_config
    from warpsplat.eval.ablation import _map_and_score, ablation_grid

    cell = next(c for c in ablation_grid() if c.available and c.depth_source == "gt" and c.semantic_source == "gt")
    _map_and_score(cell, tiny_traverse, tmp_path / "run", demo_config(iterations_per_frame=0, final_iterations=0),
                   "cpu", 2, True, 2, False, None)
    lines = capsys.readouterr().err.replace("\r", "\n").splitlines()
    bars = {line.split("|")[0].rsplit(":", 1)[0].strip() for line in lines if "%|" in line}  # "DESC: 40%|..."
    assert bars and all(b.startswith(f"{cell.name}: ") for b in bars), bars
    assert f"{cell.name}: mapping" in bars and any("scoring" in b for b in bars)


def test_a_phase_line_is_named_by_its_label_and_shown_with_progress_only(capsys):
    with labelled("depth-gt_seg-manet"):
        phase("making its figures")
        phase("not shown", enabled=False)
    phase("writing the report")
    assert capsys.readouterr().err.splitlines() == ["depth-gt_seg-manet: making its figures", "writing the report"]


def test_map_shows_the_final_iterations_and_the_writing_of_its_files(tiny_traverse, tmp_path, capsys):
    argv = ["map", str(tiny_traverse), "--out", str(tmp_path / "run"), "--voxel-size", "0.5",
            "--iterations-per-frame", "0", "--final-iterations", "2", "--device", "cpu", "--max-frames", "2"]
    assert main(argv) == 0
    err = capsys.readouterr().err
    for desc in ("mapping", "final iterations", "writing the run"):
        assert re.search(rf"{desc}: 100%", err), f"no finished '{desc}' bar in: {err[-1500:]}"
    assert "held-out renders" in err  # the writing bar names the step it is at
