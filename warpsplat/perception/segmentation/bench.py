"""The seed paper's Table 4 on a spirals test split: model size (MB), parameters, inference FPS at
1024x768 on the named device, IoU of each class, mean IoU and pixel accuracy; Markdown and JSON.

A model is a model directory (trained: scored on the test split) or an architecture name with no
directory (untrained: size, parameters and FPS only, the scores "—"). FPS times
:meth:`~.model.SegmentationModel.probabilities` end to end on a uint8 image already on the device
(resize to the model's input size, network, softmax, resize back), fp16 autocast on CUDA, after
warm-up runs, synchronised.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import torch

from ...constants import CLASS_NAMES, SEG_BENCH_SIZE, SEG_FPS_WARMUP_RUNS
from ...eval.depth_metrics import FpsTimer
from .data import SplitImages
from .model import CARD_FILE, WEIGHTS_FILE, SegmentationModel
from .scoring import score_split

BENCH_JSON_KEYS = ("model", "arch", "encoder", "parameters", "size_mb", "fps", "fps_size")  # in every row


@torch.no_grad()
def measure_fps(model: SegmentationModel, size=SEG_BENCH_SIZE, runs: int = 50, batch: int = 1) -> float:
    """Frames per second of ``model.probabilities`` on random ``size`` (W, H) uint8 images."""
    device = next(model.parameters()).device
    W, H = size
    images = torch.randint(0, 256, (batch, H, W, 3), dtype=torch.uint8, device=device)
    for _ in range(min(SEG_FPS_WARMUP_RUNS, runs)):
        model.probabilities(images)
    timer = FpsTimer(device)
    with timer.measure(runs * batch):
        for _ in range(runs):
            model.probabilities(images)
    return timer.fps


def bench_row(name: str, model: SegmentationModel, test: Optional[SplitImages], device, fps_runs: int,
              model_dir: Optional[Path] = None, size=SEG_BENCH_SIZE) -> dict:
    """One table row: sizes, FPS and (given a test split and a trained model) the scores."""
    model = model.to(device).eval()
    params = sum(p.numel() for p in model.parameters())
    weights = None if model_dir is None else Path(model_dir) / WEIGHTS_FILE
    row = {"model": name, "arch": model.config["arch"], "encoder": model.config["encoder"],
           "model_dir": None if model_dir is None else str(model_dir), "parameters": params,
           "size_mb": (weights.stat().st_size if weights else 2 * params) / 1e6,
           "size_note": "weights file" if weights else "fp16 parameters (untrained)",
           "input_size": model.input_size, "fps": measure_fps(model, size, fps_runs), "fps_size": list(size)}
    if test is not None and model_dir is not None:
        row.update(score_split(model, test, native=True))
    return row


def markdown_table(rows: list[dict], device_name: str) -> str:
    """Table 4 as Markdown."""
    def pct(x):
        return "—" if x is None else f"{100 * x:.1f}"
    header = ["model", "size MB", "params M", f"FPS ({device_name})", *CLASS_NAMES, "mIoU", "accuracy"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        iou = r.get("iou") or {}
        lines.append("| " + " | ".join([r["model"], f"{r['size_mb']:.1f}", f"{r['parameters'] / 1e6:.2f}",
                                         f"{r['fps']:.1f}", *[pct(iou.get(c)) for c in CLASS_NAMES],
                                         pct(r.get("mean_iou")), pct(r.get("pixel_accuracy"))]) + " |")
    return "\n".join(lines)


def model_candidates(archs: list[str], models_root: Optional[Path], model_dirs: list) -> list[tuple[str, Optional[Path]]]:
    """(name, model directory or None) for every model to benchmark: ``models_root/<arch>`` where it
    holds a card (else the untrained architecture), then each explicit directory."""
    out = []
    for arch in archs:
        d = None if models_root is None else Path(models_root) / arch
        out.append((arch, d if d is not None and (d / CARD_FILE).is_file() else None))
    for d in model_dirs:
        out.append((Path(d).name, Path(d)))
    return out
