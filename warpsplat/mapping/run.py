"""A whole mapping run over a traverse data set: the 3DGS mapper and the point-cloud baseline side by
side, checkpoints to resume from, and every output a person looks at.

Outputs in the run folder: ``map.ply`` (3DGS), ``map_points.ply``, ``baseline_points.ply``,
``checkpoint.pt`` (resumable), ``losses.csv`` + ``losses.png``, ``renders/{partial,final}_*.png``
(novel views: RGB, depth, semantics), ``timings.json``, ``memory.json``, ``run.json`` (settings and
the damaged frames skipped).

A frame whose files cannot be read (a truncated PNG, a depth map of the wrong shape: any
:class:`~warpsplat.dataset.DatasetError`) is skipped with a :class:`DamagedFrameWarning` naming the
file, unless ``strict``: then the run stops there with that error, after a checkpoint of the frames
mapped so far (``resume`` continues from it).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from ..checkpoint import load as load_checkpoint
from ..checkpoint import save_atomic, setting_differences
from .._warp import check_device, cpu_threads
from ..constants import PREFETCH_FRAMES, SKY
from ..dataset import META_FILE, RUN_SETTINGS_FILE, DatasetError, TraverseDataset, read_json
from ..folders import prepare_output
from ..perception.depth import make_depth_estimator
from ..perception.semantics import make_semantic_source
from ..progress import bar as progress_bar
from ..progress import count
from ..viz import contact_sheet
from .background import BackgroundOptimizer
from .baseline import PointCloudMapper
from .config import MapperConfig, for_depth_source
from .mapper import Mapper
from .outputs import NOVEL_VIEWS_TEXT, novel_cameras, plot_losses, view_row, write_json, write_loss_csv
from .prefetch import perceived_frames

CHECKPOINT = "checkpoint.pt"
RUN_ENTRIES = ("map.ply", "map_points.ply", "baseline_points.ply", CHECKPOINT, "losses.csv", "losses.png",
               "renders", "timings.json", "memory.json", RUN_SETTINGS_FILE,
               "eval.json", "eval_parts")  # what --overwrite removes (with the scores of the run it replaces)


class DamagedFrameWarning(UserWarning):
    """A frame of the data set could not be read and was skipped."""


@dataclass
class RunOptions:
    """How to run the mapper over a data set (the method's own settings are in ``MapperConfig``)."""

    depth_source: str = "gt"  # "gt" or "sgbm"
    semantic_source: str = "gt"
    device: str = "cpu"
    resume: bool = False  # continue from the checkpoint in the run folder (a non-empty folder is allowed)
    overwrite: bool = False  # replace the run in a non-empty run folder
    strict: bool = False  # stop at the first damaged frame instead of skipping it
    checkpoint_every: int = 5  # frames
    holdout_every: int = 0  # every n-th frame is held out (not mapped) for evaluation; 0: none
    max_frames: Optional[int] = None
    progress: bool = True
    stop_after: Optional[int] = None  # stop (as if killed) after mapping this many frames; for tests
    live_every: int = 0  # frames between live snapshots (RUN/live.npz) for 'warpsplat view --live'; 0: none
    # frames whose depth and semantics a background thread computes while the mapper works on the one
    # before (warpsplat.mapping.prefetch); 0: each in turn. The map is the same either way
    prefetch: Optional[int] = None  # None: PREFETCH_FRAMES on CUDA, 0 on the CPU (default_prefetch)
    config: MapperConfig = field(default_factory=MapperConfig)



def default_prefetch(device: str, prefetch: Optional[int] = None) -> int:
    """Frames perceived ahead: ``prefetch`` when given, else ``PREFETCH_FRAMES`` on a GPU and 0 on the CPU
    (where the host's perception and the mapper share the cores: nothing waits to be overlapped)."""
    if prefetch is not None:
        return prefetch
    return PREFETCH_FRAMES if str(device).startswith("cuda") else 0

# what to use instead when a data set lacks what a source reads (an imported recording: no labels, and no
# depth or no right camera)
MISSING_HINTS = {"depth": "no ground-truth depth: estimate it with --depth sgbm (a stereo pair) or mono:small",
                 "right": "no right camera: map it with --depth gt (if it has depth) or mono:small",
                 "labels": "no ground-truth labels: segment it with --semantics manet or model:DIR"}


def check_source_inputs(ds: TraverseDataset, sources: dict) -> None:
    """ValueError naming the option when a source (``{"--depth": (name, source)}``) needs frame parts
    the data set does not hold."""
    for option, (name, source) in sources.items():
        for part in getattr(source, "needs", ()):
            if not ds.has(part):
                raise ValueError(f"{option} {name}: {ds.root} has {MISSING_HINTS[part]}")


def frames(n: int) -> str:
    """``"1 frame"``, ``"2 frames"``."""
    return f"{n} frame{'s' * (n != 1)}"


def is_held_out(index: int, holdout_every: int) -> bool:
    return holdout_every > 0 and index % holdout_every == holdout_every - 1


def _save_checkpoint(path: Path, mapper: Mapper, baseline: PointCloudMapper, skipped: list, sources: dict,
                     holdout_every: int) -> None:
    with mapper.lock:  # no optimiser step between the two states
        save_atomic({"mapper": mapper.state_dict(), "baseline": baseline.state_dict(),
                     "skipped_frames": list(skipped), "sources": dict(sources),
                     "options": {"holdout_every": holdout_every}}, path)


# MapperConfig fields that 'warpsplat map' sets from an option of its own (the others keep their defaults)
CONFIG_OPTIONS = {"mode": "--mode", "voxel_size": "--voxel-size", "iterations_per_frame": "--iterations-per-frame",
                  "final_iterations": "--final-iterations", "max_depth": "--max-depth", "loss.max_depth": "--max-depth",
                  "seed": "--seed", "active_region": "--active-region"}
SOURCE_OPTIONS = {"depth": "--depth", "semantics": "--semantics"}  # checkpoint's "sources" -> option


def _check_resume(ckpt: Path, state: dict, opts: RunOptions) -> None:
    """A resumed run goes on with the inputs it began with: its depth and semantic sources, mapper
    settings and held-out frames. Others are one ``ValueError`` naming every one that differs (as its
    option, where 'warpsplat map' has one; what an older checkpoint did not keep: unchecked), before
    any source is built (a source the data set cannot feed would hide the difference)."""
    saved_sources, now = state.get("sources") or {}, {"depth": opts.depth_source, "semantics": opts.semantic_source}
    differ = [f"{option} {saved_sources[key]} (now {now[key]})" for key, option in SOURCE_OPTIONS.items()
              if key in saved_sources and saved_sources[key] != now[key]]
    depth = saved_sources.get("depth", opts.depth_source)  # what exact depth sets follows --depth: not named again
    saved = state.get("mapper")
    if not isinstance(saved, dict) or "config" not in saved:
        raise ValueError(f"{ckpt}: not a warpsplat map checkpoint (no mapper settings)")
    # a checkpoint from before the sources' noise models says None (the source's): the same as today's
    differ += setting_differences(for_depth_source(MapperConfig.from_dict(saved["config"]), depth).to_dict(),
                                  for_depth_source(opts.config, depth).to_dict(), CONFIG_OPTIONS)
    if state.get("options") is not None:
        differ += setting_differences({"--holdout-every": state["options"].get("holdout_every")},
                                      {"--holdout-every": opts.holdout_every})
    if differ:
        raise ValueError(f"--resume: {ckpt} was mapped with other inputs: {', '.join(differ)}; resume with the "
                         "same ones (or --overwrite to start again)")


def frames_to_map(n: int, holdout_every: int, max_frames: Optional[int]) -> list[int]:
    """The indices of ``n`` frames that a run maps (the first ``max_frames``, less the held-out ones);
    ``ValueError`` naming the option when that leaves none."""
    if holdout_every < 0:
        raise ValueError(f"--holdout-every must be >= 0 (0: hold out none), got {holdout_every}")
    if max_frames is not None and max_frames < 1:
        raise ValueError(f"--max-frames must be at least 1, got {max_frames}")
    count = n if max_frames is None else min(n, max_frames)
    to_map = [i for i in range(count) if not is_held_out(i, holdout_every)]
    if not to_map:
        raise ValueError(f"--holdout-every {holdout_every}: every one of the {count} frames would be held out and "
                         "none mapped; use 0 (hold out none) or a number >= 2")
    return to_map


class MappingInterrupted(KeyboardInterrupt):
    """Ctrl-C during a run; its text says which checkpoint is in the run folder (``has_checkpoint``),
    the caller how to go on (map: --resume; the demo: the same command again)."""

    has_checkpoint = False


def _interrupted(run_dir: Path, frames_in_checkpoint: Optional[int], last_frame: int) -> MappingInterrupted:
    if frames_in_checkpoint is None:
        return MappingInterrupted(f"no checkpoint in {run_dir} yet")
    exc = MappingInterrupted(f"{run_dir / CHECKPOINT} holds the map up to frame {last_frame} "
                             f"({frames(frames_in_checkpoint)} mapped)")
    exc.has_checkpoint = True
    return exc


def _write_live(run_dir: Path, mapper: Mapper) -> None:
    """The snapshot ``RUN/live.npz`` that 'warpsplat view RUN --live' follows."""
    from ..viewer.live import LIVE_FILE, write_snapshot

    write_snapshot(run_dir / LIVE_FILE, mapper)


def _read_frame(ds: TraverseDataset, index: int, strict: bool, skipped: list):
    """Frame ``index``, or None (recorded in ``skipped`` with a warning) when a file of it is damaged."""
    try:
        return ds[index]
    except DatasetError as exc:
        _skip_damaged(index, exc, strict, skipped)
        return None


def _skip_damaged(index: int, exc: DatasetError, strict: bool, skipped: list) -> None:
    """Record damaged frame ``index`` in ``skipped`` with a warning; ``strict``: raise ``exc`` instead."""
    if strict:
        raise exc
    if all(k["frame"] != index for k in skipped):  # a resumed run meets the same frames again
        skipped.append({"frame": index, "file": str(exc.path) if exc.path else None, "error": str(exc)})
    warnings.warn(f"skipping damaged frame {index}: {exc}", DamagedFrameWarning, stacklevel=3)


def _render_views(run_dir: Path, tag: str, mapper: Mapper, ds: TraverseDataset, index: int) -> Path:
    """Novel views around frame ``index`` (and the nearest held-out frame if any) as one PNG sheet."""
    cams = novel_cameras(ds.c2w[index], ds.K, ds.width, ds.height)
    rows = [view_row(f"{tag} {name}", mapper.render(cam)) for name, cam in cams.items()]
    path = run_dir / "renders" / f"{tag}_novel_views.png"
    path.parent.mkdir(exist_ok=True)
    return contact_sheet(path, rows, f"{tag} map, {len(mapper.map):,} Gaussians, novel views near frame {index}\n"
                         f"({NOVEL_VIEWS_TEXT})", max_depth=mapper.config.max_depth)


def _render_holdout(run_dir: Path, mapper: Mapper, ds: TraverseDataset, holdout: list[int]) -> Optional[Path]:
    if not holdout:
        return None
    rows = []
    for i in holdout[:3]:
        f = ds[i]
        cam = mapper.camera_for(f.c2w, f.K, f.width, f.height)
        blank = np.full((f.height, f.width), np.nan, np.float32)  # a data set without depth / labels
        rows.append((f"held-out {i} truth", f.rgb.numpy(), blank if f.depth is None else f.depth.numpy(),
                     np.full(blank.shape, SKY, np.uint8) if f.labels is None else f.labels.numpy()))
        rows.append(view_row(f"held-out {i} map", mapper.render(cam)))
    path = run_dir / "renders" / "final_holdout_views.png"
    path.parent.mkdir(exist_ok=True)
    return contact_sheet(path, rows, "held-out frames: ground truth vs rendered map", mapper.config.max_depth)


def _say_resumed(run_dir: Path, mapper: Mapper, todo: list[int]) -> None:
    """Say where a resumed run goes on from; ``ValueError`` when it is finished and more frames are asked
    for (its final pass is done: the new frames would get none)."""
    done = f"{frames(mapper.frames_added)} mapped, up to frame {mapper.last_frame_index}"
    if mapper.finished and todo:
        raise ValueError(f"--resume: {run_dir} holds a finished run ({done}), which cannot take more frames; map "
                         "them with --overwrite (or into another --out)")
    if mapper.finished:
        print(f"{run_dir} holds a finished run ({done}): nothing left to map; writing its files again", flush=True)
    else:
        then = f"going on from frame {todo[0]}" if todo else "every frame is in: going on with the final iterations"
        print(f"resuming {run_dir} from its checkpoint: {done}; {then}", flush=True)


def run_mapping(dataset_dir, run_dir, options: Optional[RunOptions] = None) -> dict:
    """Map a traverse; returns the summary also written to ``timings.json``, and ``kept``: whether the
    run was finished before (resumed: nothing mapped, its files written again, its own times kept). On
    the CPU, torch runs on one thread meanwhile (:func:`~warpsplat._warp.cpu_threads`)."""
    opts = options or RunOptions()
    device = check_device(opts.device, "device")
    with cpu_threads(device):
        return _run_mapping(dataset_dir, Path(run_dir), opts, device)


def _run_mapping(dataset_dir, run_dir: Path, opts: RunOptions, device: str) -> dict:
    ds = TraverseDataset(dataset_dir)  # first: a bad data set or source leaves no run folder behind
    n = len(ds) if opts.max_frames is None else min(len(ds), opts.max_frames)
    to_map = frames_to_map(len(ds), opts.holdout_every, opts.max_frames)
    ckpt = run_dir / CHECKPOINT
    state = load_checkpoint(ckpt) if opts.resume and ckpt.is_file() else None
    if state is not None:
        _check_resume(ckpt, state, opts)
    depth_of = make_depth_estimator(opts.depth_source)
    semantics_of = make_semantic_source(opts.semantic_source)
    check_source_inputs(ds, {"--depth": (opts.depth_source, depth_of),
                             "--semantics": (opts.semantic_source, semantics_of)})
    if (run_dir / META_FILE).is_file():  # --out DATA: the run's files would go in among the data set's
        raise ValueError(f"--out: {run_dir} is a data set folder ({META_FILE}); a run goes into a folder of its own")
    prepare_output(run_dir, RUN_ENTRIES, overwrite=opts.overwrite, reuse=opts.resume,
                   hint="--resume continues the run in it, --overwrite replaces it")
    prior = ds.prior_dem().sample if ds.has_ground_truth else None
    skipped: list[dict] = []
    sources = {"depth": opts.depth_source, "semantics": opts.semantic_source}
    if state is not None:
        mapper = Mapper.from_state_dict(state["mapper"], device=device, prior_height=prior)
        mapper.config = for_depth_source(mapper.config, opts.depth_source)  # an older checkpoint's None: the source's
        _say_resumed(run_dir, mapper, [i for i in to_map if i > mapper.last_frame_index])
        baseline = PointCloudMapper(mapper.config, device=device)
        baseline.load_state_dict(state["baseline"])
        skipped = list(state.get("skipped_frames", []))
    else:
        mapper = Mapper(for_depth_source(opts.config, opts.depth_source), device=device, prior_height=prior)
        baseline = PointCloudMapper(opts.config, device=device)
    finished_before = state is not None and mapper.finished
    settings = {"dataset": str(dataset_dir), "depth_source": opts.depth_source,
                "semantic_source": opts.semantic_source, "device": device, "config": mapper.config.to_dict()}

    def write_run_json():
        write_json(run_dir / RUN_SETTINGS_FILE, {**settings, "skipped_frames": skipped})

    todo = [i for i in to_map if i > mapper.last_frame_index]
    # held-out frames are checked first: a damaged one is dropped (or, strict, stops the run) before any work
    holdout = [i for i in range(n) if is_held_out(i, opts.holdout_every)
               and _read_frame(ds, i, opts.strict, skipped) is not None]
    write_run_json()
    partial_at = to_map[len(to_map) // 2] if to_map else None  # the same frame on a resumed run
    worker = BackgroundOptimizer(mapper) if mapper.config.mode == "background" else None
    bar = _progress(len(todo), opts.progress)
    t_start = time.perf_counter()
    mapped, stopped = 0, False
    # what the checkpoint on disk holds: (frames mapped, last frame) or None
    saved = (mapper.frames_added, mapper.last_frame_index) if mapper.frames_added else None
    perceived = perceived_frames(ds, todo, depth_of, semantics_of, default_prefetch(device, opts.prefetch),
                                 cuda_device=device if device.startswith("cuda") else None)
    try:
        if worker:
            worker.start()
        for item in perceived:
            i, frame, depth, sem = item.index, item.frame, item.depth, item.semantics
            if frame is None:
                _skip_damaged(i, item.error, opts.strict, skipped)
                write_run_json()
            else:
                row = mapper.add_frame(frame, depth=depth,
                                       labels=sem.probs if semantics_of.has_probabilities else sem.labels)
                if "note" in row:  # e.g. the voxel hash grew: said, not silent
                    (bar.write if bar is not None else print)(row["note"])
                if i > baseline.last_frame_index:
                    baseline.add_frame(frame, depth=depth, labels=sem.labels)
                mapped += 1
                if opts.live_every and mapped % opts.live_every == 0:
                    _write_live(run_dir, mapper)
                if opts.checkpoint_every and mapped % opts.checkpoint_every == 0:
                    _save_checkpoint(ckpt, mapper, baseline, skipped, sources, opts.holdout_every)
                    saved = (mapper.frames_added, mapper.last_frame_index)
            if i == partial_at and len(mapper.map):
                _render_views(run_dir, "partial", mapper, ds, i)
            if bar is not None:
                last = mapper.loss_log[-1]["total"] if mapper.loss_log else float("nan")
                bar.set_postfix(fps=f"{mapped / (time.perf_counter() - t_start):.2f}", gaussians=count(len(mapper.map)),
                                loss=f"{last:.4f}")
                bar.update(1)
            if opts.stop_after is not None and mapped >= opts.stop_after:
                return {"stopped_after": mapped}
    except DatasetError:
        stopped = True
        raise
    except KeyboardInterrupt:
        raise _interrupted(run_dir, *(saved or (None, -1))) from None
    finally:
        perceived.close()  # the prefetch thread stops after the frame it is on
        if worker:
            worker.stop()
        if bar is not None:
            bar.close()
        if stopped and mapped:  # strict: keep what was mapped, for --resume once the frame is repaired
            _save_checkpoint(ckpt, mapper, baseline, skipped, sources, opts.holdout_every)
    traverse_s = time.perf_counter() - t_start
    final = _progress(0 if mapper.finished else mapper.config.final_iterations, opts.progress, "final iterations",
                      "iteration")
    try:
        mapper.finish(on_step=final.update if final is not None else None)
    except KeyboardInterrupt:  # the final iterations: the last checkpoint is still the one on disk
        raise _interrupted(run_dir, *(saved or (None, -1))) from None
    finally:
        if final is not None:
            final.close()
    _save_checkpoint(ckpt, mapper, baseline, skipped, sources, opts.holdout_every)
    if opts.live_every:  # a live viewer ends on the finished map, not on the last periodic snapshot
        _write_live(run_dir, mapper)
    total_s = time.perf_counter() - t_start
    if finished_before and (run_dir / "timings.json").is_file():  # only its files written again: its times stay
        earlier = read_json(run_dir / "timings.json")
        traverse_s, total_s = earlier.get("traverse_seconds", traverse_s), earlier.get("total_seconds", total_s)
        mapped = earlier.get("frames_this_session", mapped)
    summary = _write_outputs(run_dir, mapper, baseline, ds, holdout, n, traverse_s, total_s, mapped, skipped,
                             opts.progress)
    return {**summary, "kept": finished_before}


def _write_outputs(run_dir, mapper, baseline, ds, holdout, n, traverse_s, total_s, mapped, skipped,
                   progress: bool = False) -> dict:
    steps = (("map PLY", lambda: mapper.export_ply(run_dir / "map.ply")),  # + each Gaussian's insertion frame
             ("point clouds", lambda: (mapper.map.export_points_ply(run_dir / "map_points.ply"),
                                       baseline.cloud.export_points_ply(run_dir / "baseline_points.ply"))),
             ("losses", lambda: (write_loss_csv(run_dir / "losses.csv", mapper.loss_log),
                                 plot_losses(run_dir / "losses.png", mapper.loss_log, mapper.frame_log))),
             ("final renders", lambda: _render_views(run_dir, "final", mapper, ds, n - 1)),
             ("held-out renders", lambda: _render_holdout(run_dir, mapper, ds, holdout)))
    bar = _progress(len(steps), progress, "writing the run", "step")
    for name, write in steps:  # the bar names the step it is at
        if bar is not None:
            bar.set_postfix_str(name)
        write()
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    t = mapper.timings
    summary = {
        "frames_mapped": t["frames"], "frames_this_session": mapped, "gaussians": len(mapper.map),
        "baseline_points": len(baseline.cloud), "traverse_seconds": traverse_s, "total_seconds": total_s,
        "frames_per_second": t["frames"] / max(t["frontend_s"] + t["optimise_s"], 1e-9),
        "iterations": mapper.iteration, "iterations_per_second": t["iterations"] / max(t["optimise_s"], 1e-9),
        "frontend_seconds": t["frontend_s"], "optimise_seconds": t["optimise_s"],
        "memory_vs_frames": [{"frame": r["frame"], "gaussians": r["gaussians"]} for r in mapper.frame_log],
        "held_out_frames": holdout, "skipped_frames": skipped,
    }
    write_json(run_dir / "timings.json", summary)
    write_json(run_dir / "memory.json", {"gaussians": mapper.memory_report(), "baseline": baseline.memory_report()})
    return summary


def _progress(total: int, enabled: bool, desc: str = "mapping", unit: str = "frame"):
    """A bar (None when ``enabled`` is off or there is nothing to count), named for the cell it maps."""
    if not enabled or total <= 0:
        return None
    return progress_bar(total=total, desc=desc, unit=unit)
