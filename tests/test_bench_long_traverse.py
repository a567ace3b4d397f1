"""benchmarks/bench_long_traverse.py on the tiny traverse: a row a frame, the tenths' summary, JSON and figure."""

import json

import pytest

from benchmark_scripts import load_script


def test_the_long_traverse_benchmark_writes_its_rows_summary_and_figure(tiny_traverse, tmp_path, capsys):
    bench = load_script("bench_long_traverse")
    out, figure = tmp_path / "long.json", tmp_path / "long.png"
    summary = bench.main(["--data", str(tiny_traverse), "--iterations-per-frame", "2", "--out", str(out),
                          "--mmap-threshold", "0",  # glibc is process-wide: the test process keeps its own
                          "--figure", str(figure)])
    result = json.loads(out.read_text())
    rows = result["frames"]
    assert len(rows) == 5 and figure.stat().st_size > 0
    assert [r["iterations"] for r in rows] == [2] * 5
    assert all(b["distance_m"] > a["distance_m"] for a, b in zip(rows, rows[1:]))  # the camera moves
    assert all(0 < r["active_rows"] <= r["gaussians"] for r in rows) and rows[-1]["region_chunks"] > 0
    assert all(r["map_bytes"] > 0 and 0 < r["voxel_load"] <= 0.5 for r in rows)
    # the tenths: one frame each on 5 frames (frame 1 and frame 4)
    assert summary["gaussians"]["first_tenth"] == rows[1]["gaussians"]
    assert summary["gaussians"]["last_tenth"] == rows[-1]["gaussians"]
    assert summary["frame_s"]["ratio"] == pytest.approx(rows[-1]["frame_s"] / rows[1]["frame_s"])
    assert result["summary"] == summary and result["mode"] == "active region" and result["mmap_threshold"] is None
    assert "last / first" in capsys.readouterr().out
    # another run's JSON drawn beside it (the README figure: the dense mapper on a prefix)
    label, other = bench.compared(out)
    assert label == "active region" and other == rows
    bench.plot(rows, tmp_path / "both.png", "t", (label, other))
    assert (tmp_path / "both.png").stat().st_size > figure.stat().st_size * 0.5


def test_the_summary_is_recomputed_from_an_earlier_run(tiny_traverse, tmp_path):
    bench = load_script("bench_long_traverse")
    out = tmp_path / "long.json"
    bench.main(["--data", str(tiny_traverse), "--iterations-per-frame", "1", "--out", str(out),
                "--mmap-threshold", "0"])
    doc = json.loads(out.read_text())
    rows = doc["frames"]
    # 4 frames after frame 0: each falls in its own tenth of the frames, the others are empty and left out
    assert [t["tenth"] for t in doc["by_tenth"]] == [3, 5, 8, 10]
    assert doc["by_tenth"][0]["active_rows"] == rows[1]["active_rows"]
    per_row = 1e6 * rows[-1]["frame_cpu_s"] / rows[-1]["active_rows"]
    assert doc["summary"]["frame_cpu_us_per_active_row"]["last_tenth"] == pytest.approx(per_row)
    del doc["summary"], doc["by_tenth"]
    out.write_text(json.dumps(doc))
    summary = bench.main(["--summarize", str(out)])
    again = json.loads(out.read_text())
    assert again["summary"] == summary and again["frames"] == rows and len(again["by_tenth"]) == 4
