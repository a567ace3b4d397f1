"""``warpsplat bench-seg`` (Table 4) and ``train-seg-zoo`` on the tiny spirals set, ``bench-seg`` on a traverse,
and the docs' segmentation sheet."""

import json

import numpy as np
import pytest
import torch
from seg_helpers import TINY_ENCODERS, tiny_model_kwargs

from warpsplat.cli import main
from warpsplat.constants import CLASS_NAMES
from warpsplat.perception.segmentation.bench import BENCH_JSON_KEYS, markdown_table
from warpsplat.perception.segmentation.cli import BENCH_JSON, BENCH_MD
from warpsplat.perception.segmentation.data import load_split
from warpsplat.perception.segmentation.model import SegmentationModel
from warpsplat.perception.segmentation.rock_recall import rock_distribution
from warpsplat.perception.segmentation.rocks import split_rocks
from warpsplat.perception.segmentation.scoring import score_split


def test_zoo_training_then_table_4(tiny_spirals, tmp_path):
    zoo = tmp_path / "zoo"
    args = ["train-seg-zoo", str(tiny_spirals), "--out", str(zoo), "--archs", "linknet", "fpn",
            "--encoder", f"linknet={TINY_ENCODERS['linknet']}", "--encoder", f"fpn={TINY_ENCODERS['fpn']}",
            "--epochs", "1", "--batch-size", "3", "--accumulation", "1", "--warmup-epochs", "0", "--no-progress"]
    assert main(args) == 0
    first = (zoo / "fpn" / "model.safetensors").stat().st_mtime_ns
    assert main(args) == 0  # both finished: skipped, nothing rewritten
    assert (zoo / "fpn" / "model.safetensors").stat().st_mtime_ns == first
    out = tmp_path / "bench"
    assert main(["bench-seg", str(tiny_spirals), "--archs", "linknet", "fpn", "pan", "--models-root", str(zoo),
                 "--out", str(out), "--fps-size", "64x48", "--fps-runs", "2", "--device", "cpu",
                 "--no-progress"]) == 0
    doc = json.loads((out / BENCH_JSON).read_text())
    rows = {r["model"]: r for r in doc["rows"]}
    assert set(rows) == {"linknet", "fpn", "pan"} and doc["meta"]["torch"]
    test = load_split(tiny_spirals, "test")
    ref = score_split(SegmentationModel.load(zoo / "fpn"), test, native=True)
    assert rows["fpn"]["mean_iou"] == pytest.approx(ref["mean_iou"])
    assert rows["fpn"]["size_mb"] == pytest.approx((zoo / "fpn" / "model.safetensors").stat().st_size / 1e6)
    assert rows["pan"].get("mean_iou") is None and rows["pan"]["fps"] > 0  # untrained: size and speed only
    for r in rows.values():
        assert set(BENCH_JSON_KEYS) <= set(r)
    text = (out / BENCH_MD).read_text()
    assert all(f"| {name} |" in text for name in rows) and all(c in text for c in CLASS_NAMES)
    # rock recall by size and range, and the split's rocks beside the scores
    full = load_split(tiny_spirals, "test", depth=True)
    rocks = split_rocks(full.labels.numpy(), full.depth.numpy(), full.focal.numpy())
    assert len(rocks) > 0 and doc["rock_sizes"] == rock_distribution(rocks)
    assert sum(doc["rock_sizes"]["per_size"]) == doc["rock_sizes"]["total"] == len(rocks)
    ref = score_split(SegmentationModel.load(zoo / "fpn"), full, native=True, rocks=rocks)
    assert rows["fpn"]["rock_recall"] == ref["rock_recall"] and rows["fpn"]["rock_hazard"] == ref["rock_hazard"]
    assert sum(c["rocks"] for c in rows["fpn"]["rock_recall"]) == len(rocks)
    assert "rock_recall" not in rows["pan"]
    recall_md = text.split("## Rock recall by size and range")[1].split("## The test split's rocks")
    assert all(f"| {name} |" in recall_md[0] for name in rows)
    assert f"| all | {' | '.join(map(str, doc['rock_sizes']['per_range']))} | {len(rocks)} (" in recall_md[1]


def test_markdown_table_prints_each_score():
    row = {"model": "m", "parameters": 2_500_000, "size_mb": 5.0, "fps": 123.4, "mean_iou": 0.5,
           "pixel_accuracy": 0.987, "iou": {c: 0.1 * i for i, c in enumerate(CLASS_NAMES)}}
    line = markdown_table([row], "X").splitlines()[2]
    assert line == "| m | 5.0 | 2.50 | 123.4 | 0.0 | 10.0 | 20.0 | 30.0 | 40.0 | 50.0 | 50.0 | 98.7 |"
    torch.manual_seed(0)
    assert SegmentationModel(**tiny_model_kwargs("pan")).num_classes == 6


def test_a_traverse_is_scored_frame_by_frame_as_a_rover_sees_it(tiny_traverse, tmp_path):
    from warpsplat.dataset import TraverseDataset

    torch.manual_seed(0)
    model_dir = tmp_path / "fpn"
    SegmentationModel(**tiny_model_kwargs("fpn")).save(model_dir)
    frames = load_split(tiny_traverse, "test", depth=True)
    ds = TraverseDataset(tiny_traverse)
    assert frames.labels.shape[0] == len(ds) and torch.equal(frames.labels[2], ds.labels(2))  # every frame, in order
    for split in ("train", "val"):
        with pytest.raises(ValueError, match="a traverse is a test split only"):
            load_split(tiny_traverse, split)
    out = tmp_path / "bench"
    assert main(["bench-seg", str(tiny_traverse), "--models", str(model_dir), "--out", str(out), "--fps-size", "64x48",
                 "--fps-runs", "1", "--device", "cpu", "--no-progress"]) == 0
    row = json.loads((out / BENCH_JSON).read_text())["rows"][0]
    assert row["mean_iou"] == pytest.approx(score_split(SegmentationModel.load(model_dir), frames, native=True)["mean_iou"])
    assert (out / BENCH_MD).read_text().startswith(f"Every frame of the traverse `{tiny_traverse}`")


def test_the_docs_segmentation_sheet_puts_a_models_classes_beside_the_true_ones(tiny_traverse, tmp_path, capsys):
    import cv2
    from benchmark_scripts import load_script

    out = tmp_path / "sheet.png"
    assert load_script("docs_figures").main(["segmentation", "--data", str(tiny_traverse), "--model", "gt",
                                             "--frames", "0", "2", "--out", str(out)]) == 0
    image = cv2.imread(str(out))
    assert image is not None and image.shape[0] > image.shape[1] / 2  # two rows of three pictures
    assert str(out) in capsys.readouterr().out
    df = load_script("docs_figures")
    truth = np.array([[0, 0, 1, 1], [2, 2, 3, 3]])  # regolith, rock, sky, rover
    assert df.class_ious(truth, truth) == {"regolith": 1.0, "rock": 1.0, "rover": 1.0}  # sky aside
    ious = df.class_ious(truth, np.array([[0, 1, 1, 1], [2, 2, 0, 3]]))
    assert ious == {"regolith": pytest.approx(1 / 3), "rock": pytest.approx(2 / 3), "rover": 0.5}
