"""benchmarks/bench_train_throughput.py on the CPU at toy sizes: a row per model and memory layout, each
a positive images/s, in the JSON the training campaign sizes its runs by."""

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_train_throughput  # noqa: E402

MODELS = ROOT / "warpsplat" / "perception" / "models"


def test_throughput_rows_for_both_models(tmp_path):
    out = tmp_path / "t.json"
    code = bench_train_throughput.main(["--seg-model", str(MODELS / "manet"), "--raft-model", str(MODELS / "raft-stereo"),
                                        "--seg-batch", "1", "--seg-crop", "64x48", "--raft-batch", "1",
                                        "--raft-crop", "64x32", "--steps", "1", "--warmup", "1", "--device", "cpu",
                                        "--out", str(out)])
    assert code == 0
    rows = json.loads(out.read_text())["rows"]
    assert [(r["model"], r["memory_format"]) for r in rows] == [
        ("segmentation", "contiguous"), ("segmentation", "channels_last"), ("raft-stereo", "contiguous")]
    assert all(r["images_per_s"] > 0 and r["precision"] == "fp32" for r in rows)
    assert rows[0]["crop"] == "64x48" and rows[2]["crop"] == "64x32"
