"""benchmarks/profile_mapper.py at a tiny size: every section is timed and the JSON holds the table's numbers."""

import importlib.util
import json
from pathlib import Path


def test_the_mapper_profile_runs_and_writes_its_sections(tmp_path, capsys):
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "profile_mapper.py"
    spec = importlib.util.spec_from_file_location("profile_mapper", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = tmp_path / "profile.json"
    assert module.main(["--device", "cpu", "--gaussians", "600", "--width", "64", "--height", "48",
                        "--iterations", "4", "--warmup", "1", "--term-repeats", "1", "--prune-every", "2",
                        "--out", str(out)]) == 0
    result = json.loads(out.read_text())["result"]
    assert result["gaussians"] == 600 and result["timed_iterations"] == 4
    sections = result["step"]["sections"]
    assert {name: s["calls"] for name, s in sections.items()} == {
        "keyframes": 4, "render": 4, "loss": 8, "backward": 4, "adam": 4, "prune": 2}
    assert {"ssim forward", "ssim backward", "semantic backward"} <= set(result["terms"])
    reads = result["syncs"]["host_reads_per_iteration"]
    assert reads["bin_gaussians"] == 1.0
    assert not {"loss_terms", "semantic_nll_loss", "check_class_ids", "prepare_target"} & set(reads), reads
    assert "plain loop" in capsys.readouterr().out
