"""The seed paper's ablation: {estimated, ground-truth} depth x {estimated, ground-truth} segmentation,
each mapped once with the 3DGS mapper and the point-cloud baseline side by side (one run gives both).

Under ``torchrun --nproc-per-node N`` (:mod:`warpsplat.distributed`) the available cells are spread
over the processes, one at a time each: rank ``i`` maps and scores cells ``i, i + N, ...`` on its own
device; every cell is a run folder (``eval.json`` and ``cell.json``: wall time, process, device), so
rank 0 waits for the others (a barrier), then reads theirs back and writes the summary.

The grid is built from what is registered: "ground truth" is the ``"gt"`` source, "estimated" every
other registered source (:data:`~warpsplat.perception.depth.DEPTH_ESTIMATORS`,
:data:`~warpsplat.perception.semantics.SEMANTIC_SOURCES`). A cell with no registered estimator is
kept in the grid as *not available*, with the reason, and is never run or filled in.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Optional

from .. import distributed as dist
from ..mapping.config import MapperConfig
from ..mapping.outputs import write_json
from ..mapping.run import CHECKPOINT, RunOptions, run_mapping
from ..perception.depth import DEPTH_ESTIMATORS
from ..perception.semantics import SEMANTIC_SOURCES
from ..progress import labelled, phase
from ..dataset import read_json
from .evaluate import PARTS_FOLDER, RESULTS_FILE, evaluate, load_run, open_dataset

GROUND_TRUTH = "gt"
KINDS = ("estimated", "ground truth")
ABLATION_FILE = "ablation.json"
RUNS_FOLDER = "runs"
CELL_FILE = "cell.json"  # in a cell's run folder: its wall time and the process and device that ran it


@dataclass(frozen=True)
class Cell:
    """One cell of the grid: the kind and registered name of each source (None: none registered)."""

    depth_kind: str  # "estimated" or "ground truth"
    segmentation_kind: str
    depth_source: Optional[str]
    semantic_source: Optional[str]
    reason: str = ""  # why the cell is not available ("" when it is)

    @property
    def available(self) -> bool:
        return self.depth_source is not None and self.semantic_source is not None

    @property
    def name(self) -> str:
        """Folder name of the cell's run, e.g. ``depth-sgbm_seg-gt``."""
        return f"depth-{self.depth_source or 'none'}_seg-{self.semantic_source or 'none'}"


def _sources(kind: str, registry: dict) -> list[str]:
    """Registered names of one kind: "gt" for ground truth, every other name for estimated."""
    if kind == "ground truth":
        return [GROUND_TRUTH] if GROUND_TRUTH in registry else []
    return sorted(n for n in registry if n != GROUND_TRUTH)


def ablation_grid(depth_sources: dict = DEPTH_ESTIMATORS, semantic_sources: dict = SEMANTIC_SOURCES) -> list[Cell]:
    """Every cell of {estimated, ground truth} depth x segmentation over the registered sources; one
    cell per estimator where several are registered, one unavailable cell where none is."""
    def options(kind: str, registry: dict, what: str, where: str) -> list[tuple[Optional[str], str]]:
        names = _sources(kind, registry)
        if names:
            return [(n, "") for n in names]
        return [(None, f"no {what} is registered in {where} (registered: {', '.join(sorted(registry)) or 'none'})")]

    cells = []
    for dk in KINDS:
        for sk in KINDS:
            for d, d_reason in options(dk, depth_sources, "depth estimator",
                                       "warpsplat.perception.depth.DEPTH_ESTIMATORS"):
                for s, s_reason in options(sk, semantic_sources, "segmentation model",
                                           "warpsplat.perception.semantics.SEMANTIC_SOURCES"):
                    cells.append(Cell(dk, sk, d, s, "; ".join(r for r in (d_reason, s_reason) if r)))
    return cells


def _map_and_score(cell: Cell, dataset_dir, run_dir: Path, config: MapperConfig, device: str, holdout_every: int,
                   progress: bool, mapped_every: int, resume: bool, stages, post=None) -> dict:
    """Map one cell into ``run_dir`` and score it; ``resume`` goes on from what the folder holds (a
    scored run is read back, a finished map is not mapped again, a cut-off one resumes from its
    checkpoint, a cut-off evaluation skips the parts it scored). ``post(run_dir, dataset_dir,
    device)``: more work on the scored run (its JSON-ready result kept as ``"extras"``)."""
    timed = stages.stage if stages is not None else (lambda name: contextlib.nullcontext())
    with labelled(cell.name):  # its bars and lines name it (two workers' bars interleave)
        out = _scored(cell, dataset_dir, run_dir, config, device, holdout_every, progress, mapped_every, resume,
                      timed)
        if post is not None:
            stage = getattr(post, "stage", "post")
            phase(f"making its {stage}", progress)
            with timed(f"{stage} {cell.name}"):
                out["extras"] = post(run_dir, dataset_dir, device)
    return out


def _scored(cell: Cell, dataset_dir, run_dir: Path, config: MapperConfig, device: str, holdout_every: int,
            progress: bool, mapped_every: int, resume: bool, timed) -> dict:
    if resume and (run_dir / RESULTS_FILE).is_file():
        return {"results": read_json(run_dir / RESULTS_FILE), "reused": True}
    (run_dir / CELL_FILE).unlink(missing_ok=True)  # scored now: an earlier run's times are not this one's
    start = time.perf_counter()
    map_now = not (resume and (run_dir / "timings.json").is_file())  # else the map is done: only scored now
    if map_now:
        with timed(f"map {cell.name}"):
            run_mapping(dataset_dir, run_dir, RunOptions(depth_source=cell.depth_source,
                                                         semantic_source=cell.semantic_source, device=device,
                                                         holdout_every=holdout_every, progress=progress,
                                                         resume=resume, overwrite=not resume,
                                                         config=config or MapperConfig()))
    map_seconds = time.perf_counter() - start if map_now else None
    with timed(f"eval {cell.name}"):
        run = load_run(run_dir, device)
        # the parts scored so far are kept, also on a first call (its map was made afresh, which removed an
        # older run's parts), so a call cut off mid-evaluation leaves them to the next
        results = evaluate(run, open_dataset(run, dataset_dir), progress=progress, mapped_every=mapped_every,
                           parts_dir=run_dir / PARTS_FOLDER)
        write_json(run_dir / RESULTS_FILE, results)
    timing = {"map_seconds": map_seconds, "wall_seconds": time.perf_counter() - start}
    # with the scores, before the cell's post: a job cut off after them keeps them with their times
    write_json(run_dir / CELL_FILE, {"rank": dist.rank(), "worker_pid": worker_pid(), "device": str(device),
                                     "reused": False, **timing})
    return {**timing, "results": results}


def worker_pid() -> Optional[int]:
    """This process's pid where it is a worker process (a demo mapping cells side by side), else None."""
    return os.getpid() if multiprocessing.parent_process() is not None else None


WORKER_STAGES_FILE = "stages.json"  # a worker's stage log, in its cell's run folder (merged into the job's)


def _cell_in_worker(cell: Cell, dataset_dir, run_dir: Path, config: MapperConfig, device: str,
                    holdout_every: int, progress: bool, mapped_every: int, resume: bool, post, timed: bool) -> dict:
    """:func:`_map_and_score` in a worker process, its stages timed into ``run_dir/stages.json``."""
    from .._warp import cpu_threads
    from ..stages import StageLog

    run_dir.mkdir(parents=True, exist_ok=True)
    log = StageLog(run_dir / WORKER_STAGES_FILE) if timed else None
    if log is not None:
        log.stages = {}  # this invocation's stages only: the job's log holds the earlier ones
    with cpu_threads(device):
        return _map_and_score(cell, dataset_dir, run_dir, config, device, holdout_every, progress, mapped_every,
                              resume, log, post)


def _merge_worker_logs(run_dirs, stages) -> None:
    """Add the workers' stage logs in ``run_dirs`` to the job's ``stages`` and remove them (also those
    that a job killed outright left behind)."""
    from ..stages import StageLog

    if stages is None:
        return
    for log in (d / WORKER_STAGES_FILE for d in run_dirs):
        if log.is_file():
            stages.merge(StageLog(log))
            log.unlink()


def _run_cells(jobs: list[tuple[Cell, Path]], args: tuple, workers: int, stages) -> list[dict]:
    """Map and score each (cell, run folder) of ``jobs``, ``workers`` at a time in worker processes
    (:func:`~warpsplat.workers.in_workers`)."""
    from ..workers import in_workers

    try:
        return list(in_workers(_cell_in_worker, [(cell, args[0], run_dir, *args[1:], stages is not None)
                                                 for cell, run_dir in jobs], workers))
    finally:
        _merge_worker_logs([run_dir for _, run_dir in jobs], stages)


def _state(run_dir: Path, resume: bool, scored: bool) -> str:
    """What a cell's line says of the work its folder keeps from an earlier invocation ("" for none)."""
    if scored:
        return ": kept (mapped and scored earlier)"
    if resume and (run_dir / "timings.json").is_file():
        return ": map kept (mapped earlier), scoring it"
    if resume and (run_dir / CHECKPOINT).is_file():
        return ": resuming its map from the checkpoint"
    return ""


def run_ablation(dataset_dir, out_dir, config: Optional[MapperConfig] = None, device: str = "cpu",
                 holdout_every: int = 0, progress: bool = True, cells: Optional[list[Cell]] = None,
                 mapped_every: int = 1, resume: bool = False, stages=None, workers: int = 1,
                 post=None) -> Optional[dict]:
    """Map and score every available cell into ``out_dir/runs/<cell>/`` (each with its ``eval.json``);
    returns and writes ``out_dir/ablation.json``: ``{"cells": [{"cell", "available", "reason",
    "run_dir", "wall_seconds", "rank", "device", "results"}]}`` (``results`` is
    :func:`~.evaluate.evaluate`'s dict, with the views of every ``mapped_every``-th mapped frame scored).
    Without ``resume`` every cell is mapped afresh; with it each goes on from what its folder holds (see
    :func:`_map_and_score`). ``stages``: a :class:`~warpsplat.stages.StageLog` that times each cell's
    mapping and scoring. ``workers`` > 1: that many cells at a time, each in its own process (their
    stages timed there). ``post``: a picklable ``post(run_dir, dataset_dir, device) -> dict`` run on each
    scored cell, in its worker (e.g. figures); its result is the entry's ``"extras"``; optional
    attributes: ``post.stage`` (the stage's name, default "post") and ``post.kept(run_dir)`` (its
    result kept from an earlier call, else None: a scored cell with it is read back, no worker
    started). Under torchrun
    each process maps its share of the cells on ``device`` (its own), and only rank 0 returns the
    summary (the others: None)."""
    out_dir = Path(out_dir)
    cells = ablation_grid() if cells is None else cells
    if not all(isinstance(c, Cell) for c in cells):
        raise TypeError("cells must be a list of ablation Cell")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an int >= 1, got {workers!r}")
    rank, world = dist.rank(), dist.world_size()
    mine = [c for c in cells if c.available][rank::world]
    run_dirs = {c.name: out_dir / RUNS_FOLDER / c.name for c in mine}
    args = (dataset_dir, config, device, holdout_every, progress, mapped_every, resume, post)
    _merge_worker_logs(run_dirs.values(), stages)  # what a job killed outright left
    # a scored cell is read back here, no worker started for it, when its post's work is kept too
    kept = getattr(post, "kept", lambda run_dir: None)
    scored = {c.name: resume and (run_dirs[c.name] / RESULTS_FILE).is_file()
              and (post is None or kept(run_dirs[c.name]) is not None) for c in mine}
    for cell in mine:
        if progress:
            print(f"[ablation{f' rank {rank}' if world > 1 else ''}] {cell.depth_kind} depth ({cell.depth_source}) x "
                  f"{cell.segmentation_kind} segmentation ({cell.semantic_source}) -> {run_dirs[cell.name]}"
                  f"{_state(run_dirs[cell.name], resume, scored[cell.name])}", flush=True)
    in_workers = [(c, run_dirs[c.name]) for c in mine if not scored[c.name]] if workers > 1 else []
    from_workers = iter(_run_cells(in_workers, args, workers, stages) if len(in_workers) > 1 else [])
    done = {}
    for cell in mine:
        if len(in_workers) > 1 and not scored[cell.name]:
            done[cell.name] = next(from_workers)
        else:
            done[cell.name] = _map_and_score(cell, dataset_dir, run_dirs[cell.name], *args[1:-1], stages, post)
        cell_file = run_dirs[cell.name] / CELL_FILE  # written with the scores (_scored)
        if done[cell.name].get("reused"):  # kept from an earlier invocation: the times and process of the one that made it
            made = read_json(cell_file) if cell_file.is_file() else {"rank": rank, "device": str(device)}
            write_json(cell_file, {**made, "reused": True})
    devices = dist.all_devices(device)
    dist.barrier()  # every cell's run folder is complete
    if not dist.is_main():
        return None
    entries = []
    for cell in cells:
        entry = {"cell": asdict(cell), "name": cell.name, "available": cell.available, "reason": cell.reason}
        if cell.available:
            run_dir = out_dir / RUNS_FOLDER / cell.name
            result = done.get(cell.name) or {"results": read_json(run_dir / RESULTS_FILE)}
            if post is not None and cell.name not in done:  # another process's cell: its extras read back
                result["extras"] = post(run_dir, dataset_dir, device)
            timing = read_json(run_dir / CELL_FILE) if (run_dir / CELL_FILE).is_file() else {}
            entry.update({"run_dir": str(run_dir), **timing, **result})
        entries.append(entry)
    summary = {"dataset": str(dataset_dir), "launch": {**dist.launch(), "devices": devices}, "cells": entries}
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / ABLATION_FILE, summary)
    return summary
