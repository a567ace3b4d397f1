"""Train several architectures with one recipe and an equal budget (epochs), one after the other,
each into ``out_root/<arch>/`` (a model directory), resumable per architecture: a finished one is
skipped, an interrupted one resumes. The frames are read once and shared."""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Optional

from ...distributed import broadcast_object
from ...folders import check_output, foreign_entries
from .data import load_split
from .train import HISTORY_FILE, TrainConfig, train_segmentation
from .zoo import ARCHITECTURES, check_arch


def check_zoo_out(out_root) -> Path:
    """``out_root`` if a zoo may train into it: new, empty, or holding only architecture folders (a zoo
    to go on with); a folder of anything else (a data set, a mapping run) is a ``ValueError`` naming
    ``--out``, before any file is written."""
    out_root = check_output(out_root, overwrite=True)  # only a file in its place is refused here
    other = foreign_entries(out_root, lambda name: name in ARCHITECTURES)
    if other:
        raise ValueError(f"--out: {out_root} holds {other}, not a zoo's architecture folders; use a new or empty "
                         "folder")
    return out_root


def finished(run_dir: Path, epochs: int) -> bool:
    """Whether ``run_dir`` holds a training history of ``epochs`` epochs."""
    try:
        history = json.loads((run_dir / HISTORY_FILE).read_text())["history"]
    except (OSError, ValueError, KeyError):
        return False
    return len(history) >= epochs


def train_zoo(dataset_dir, out_root, archs: list[str], template: TrainConfig, device="cpu",
              max_minutes: Optional[float] = None, progress: bool = True, command: str = "",
              encoders: Optional[dict] = None) -> dict:
    """Train every architecture of ``archs`` with ``template`` (its ``arch``/``encoder`` replaced; the
    encoder from ``encoders[arch]`` or the architecture's default). Returns ``{arch: summary}``;
    stops (``complete`` False) when ``max_minutes`` runs out."""
    archs = [check_arch(a) for a in archs]
    out_root = check_zoo_out(out_root)
    start = time.perf_counter()
    data = None
    results = {}
    for arch in archs:
        cfg = dataclasses.replace(template, arch=arch, encoder=(encoders or {}).get(arch))
        run_dir = out_root / arch
        if broadcast_object(finished(run_dir, cfg.epochs)):  # rank 0's view: every process decides alike
            results[arch] = {"complete": True, "skipped": True, "out": str(run_dir)}
            continue
        left = None if max_minutes is None else broadcast_object(max_minutes - (time.perf_counter() - start) / 60.0)
        if left is not None and left <= 0:
            results[arch] = {"complete": False, "out": str(run_dir)}
            continue
        if data is None:
            data = {s: load_split(dataset_dir, s, template.size, progress) for s in ("train", "val")}
        results[arch] = train_segmentation(dataset_dir, run_dir, cfg, device, left, progress,
                                           command=f"{command} (architecture {arch})", data=data)
    return results
