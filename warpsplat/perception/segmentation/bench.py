"""The seed paper's Table 4 on a spirals test split: model size (MB), parameters, inference FPS at
1024x768 on the named device, IoU of each class, mean IoU and pixel accuracy; Markdown and JSON; with
the test split's rocks, rock recall by size and range (:mod:`.rock_recall`) and the rock counts per bin.

A model is a model directory (trained: scored on the test split) or an architecture name with no
directory (untrained: size, parameters and FPS only, the scores "—"). FPS times
:meth:`~.model.SegmentationModel.probabilities` end to end on a uint8 image already on the device
(resize to the model's input size, network, softmax, resize back), bf16 autocast on CUDA, after
warm-up runs, synchronised.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import torch

from ...constants import (CLASS_NAMES, SEG_BENCH_SIZE, SEG_FPS_WARMUP_RUNS, SEG_HAZARD_ROCK_RANGE,
                          SEG_HAZARD_ROCK_SIZE)
from ...eval.depth_metrics import FpsTimer
from .data import SplitImages
from .model import CARD_FILE, WEIGHTS_FILE, SegmentationModel
from .rock_recall import RANGE_BINS, SIZE_BINS
from .rocks import SplitRocks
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
              model_dir: Optional[Path] = None, size=SEG_BENCH_SIZE, rocks: Optional[SplitRocks] = None) -> dict:
    """One table row: sizes, FPS and (given a test split and a trained model) the scores, with the rock
    recall given the split's ``rocks``."""
    model = model.to(device).eval()
    params = sum(p.numel() for p in model.parameters())
    weights = None if model_dir is None else Path(model_dir) / WEIGHTS_FILE
    row = {"model": name, "arch": model.config["arch"], "encoder": model.config["encoder"],
           "model_dir": None if model_dir is None else str(model_dir), "parameters": params,
           "size_mb": (weights.stat().st_size if weights else 2 * params) / 1e6,
           "size_note": "weights file" if weights else "fp16 parameters (untrained)",
           "input_size": model.input_size, "fps": measure_fps(model, size, fps_runs), "fps_size": list(size)}
    if test is not None and model_dir is not None:
        row.update(score_split(model, test, native=True, rocks=rocks))
    return row


def pct(x) -> str:
    """A fraction as a percentage with one decimal, "—" for None."""
    return "—" if x is None else f"{100 * x:.1f}"


def markdown_table(rows: list[dict], device_name: str) -> str:
    """Table 4 as Markdown."""
    header = ["model", "size MB", "params M", f"FPS ({device_name})", *CLASS_NAMES, "mIoU", "accuracy"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        iou = r.get("iou") or {}
        lines.append("| " + " | ".join([r["model"], f"{r['size_mb']:.1f}", f"{r['parameters'] / 1e6:.2f}",
                                         f"{r['fps']:.1f}", *[pct(iou.get(c)) for c in CLASS_NAMES],
                                         pct(r.get("mean_iou")), pct(r.get("pixel_accuracy"))]) + " |")
    return "\n".join(lines)


def rock_recall_table(rows: list[dict]) -> str:
    """Rock recall (%) of each row per (size, range) bin and for the hazard rocks, as Markdown."""
    cells = [f"{size}, {rng}" for size in SIZE_BINS for rng in RANGE_BINS]
    hazard = f"hazard (>= {100 * SEG_HAZARD_ROCK_SIZE:g} cm, < {SEG_HAZARD_ROCK_RANGE:g} m)"
    lines = ["| " + " | ".join(["model", *cells, hazard]) + " |", "|" + "---|" * (len(cells) + 2)]
    for r in rows:
        recall = [c["recall"] for c in r.get("rock_recall") or []] or [None] * len(cells)
        lines.append("| " + " | ".join([r["model"], *map(pct, recall), pct((r.get("rock_hazard") or {}).get("recall"))])
                     + " |")
    return "\n".join(lines)


def rock_distribution_table(dist: dict) -> str:
    """The split's rocks per size bin (rows) and range bin (columns), "n (c cut)", and the hazard rocks,
    as Markdown."""
    lines = ["| diameter | " + " | ".join(dist["range_bins"]) + " | all |", "|" + "---|" * (len(dist["range_bins"]) + 2)]
    for size, counts, cut, total in zip(dist["size_bins"], dist["rocks"], dist["cut"], dist["per_size"]):
        lines.append("| " + " | ".join([size, *[f"{n} ({c} cut)" for n, c in zip(counts, cut)], str(total)]) + " |")
    lines.append("| all | " + " | ".join(map(str, dist["per_range"])) + f" | {dist['total']} ({dist['total_cut']} cut) |")
    lines.append(f"\nHazard rocks (>= {100 * SEG_HAZARD_ROCK_SIZE:g} cm within {SEG_HAZARD_ROCK_RANGE:g} m): "
                 f"{dist['hazard']['rocks']} ({dist['hazard']['cut']} cut).")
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
