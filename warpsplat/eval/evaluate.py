"""Score one mapping run (``warpsplat map`` output) against its data set's ground truth.

For both methods of the run, the 3DGS map and the point-cloud baseline (mapped from the same frames):

- **views**: depth and segmentation metrics (:mod:`.depth_metrics`, :mod:`.segmentation_metrics`)
  of the method's view of every frame, pooled separately over the *held-out* frames (never mapped:
  novel views) and the *mapped* frames. The 3DGS view is its render: depth ``depth / alpha`` and the
  argmax class where ``alpha > 0.5``, nothing elsewhere. The point-cloud view projects every point to
  the pixel that contains it and keeps the nearest (a z-buffer, one pixel a point): it is sparse, so
  its depth ``coverage`` is low. Segmentation follows one rule for both maps (:data:`VIEW_SEGMENTATION_RULE`):
  neither map stores sky, so sky is not scored as a class; the pixels scored are those where the view
  shows a surface and the ground truth is not sky, and mIoU averages the other classes. What that
  leaves out is measured apart: ``coverage`` (surface pixels the view leaves empty) and
  ``sky_as_surface`` (the fraction of ground-truth sky pixels where the view shows a surface).
- **surface**: :func:`~.surface_metrics.surface_scores` of the Gaussian means / the points against
  the data set's ground-truth surface samples, overall and per class, with heights against the
  ground-truth DEM of the natural surface (object footprints masked: see :func:`.ground_truth.natural_dem`).
  The 3DGS map is also scored by the surface its density renders at the mapped poses
  (``methods["3dgs"]["density_surface"]``, :mod:`.density_surface`).
- **semantics_3d**: IoU of each Gaussian's / point's class against the class of its nearest
  ground-truth sample (the same for both methods, unlike the view metrics).
- **lac**: the LAC map score over the seen natural area (:func:`.ground_truth.natural_dem` with ``seen_only``), of the
  method's elevation raster (:mod:`.dem_eval`: the 3DGS density surface, the points' mean height per
  cell); ``lac_means`` of the 3DGS is the score of its means per cell.
- **dem**: each method's elevation raster (5 cm) against the natural ground-truth DEM (:mod:`.dem_eval`).
- **memory**, element counts, and FPS: mapping frames per second (``timings.json``), and the views
  per second measured here.

``perception`` scores the run's depth and semantic sources themselves on every frame (what the
mapper was given), with their FPS. Results are a JSON-ready dict (NaN as ``None`` once written).
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Optional

import numpy as np
import torch

from ..camera import project, viewmat_from_c2w
from ..checkpoint import load as load_checkpoint
from ..constants import (DEPTH_EVAL_MAX_RANGE, NEAR_PLANE, NUM_CLASSES, PERCEPTION_EVAL_THREADS,
                         PERCEPTION_TIMED_FRAMES, SKY, SURFACE_DISTANCE_THRESHOLD)
from ..dataset import RUN_SETTINGS_FILE, TraverseDataset
from ..dem import Dem
from ..mapfile import not_a_run
from ..frame import Frame
from ..mapping.baseline import PointCloudMapper
from ..mapping.mapper import Mapper
from ..mapping.outputs import render_pictures, write_json
from ..mapping.prefetch import perceived_frames
from ..mapping.run import CHECKPOINT
from ..perception.depth import make_depth_estimator
from ..perception.semantics import make_semantic_source
from .dem_eval import score_dems
from .density_surface import density_surface
from .depth_metrics import DepthAccumulator, FpsTimer
from .ground_truth import ground_truth_chunks, natural_dems
from .segmentation_metrics import SegmentationAccumulator, SegmentationScores, confusion_matrix, scores_from_confusion
from .surface_metrics import lac_map_score, surface_scores_and_classes

RESULTS_FILE = "eval.json"
VIEW_SEGMENTATION_RULE = (
    "View mIoU, the same rule for both maps: neither map stores sky, so sky is not a scored class; the "
    "pixels scored are those where the view shows a surface (3DGS: rendered alpha > 0.5; point cloud: a "
    "projected point) and the ground truth is not sky, and the mean is over the other classes. Empty "
    "surface pixels are measured by the depth coverage, surface drawn over ground-truth sky by 'sky as "
    "surface'.")
METHODS = ("3dgs", "point_cloud")
RUN_FILES = (CHECKPOINT, RUN_SETTINGS_FILE, "timings.json")


@dataclass
class LoadedRun:
    """A finished run folder: its settings, timings, memory report and both maps."""

    run_dir: Path
    settings: dict  # run.json
    timings: dict  # timings.json
    memory: dict  # memory.json ({} if missing)
    mapper: Mapper
    baseline: PointCloudMapper


def load_run(run_dir, device="cpu") -> LoadedRun:
    """Read a run folder; ``FileNotFoundError`` naming what is missing, ``ValueError`` if unreadable."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"{run_dir}: no run folder there (make one with 'warpsplat map DATASET --out RUN')")
    for name in RUN_FILES:
        if not (run_dir / name).is_file():
            raise FileNotFoundError(f"{run_dir / name}: missing ({not_a_run(run_dir)})")
    state = load_checkpoint(run_dir / CHECKPOINT)
    if "mapper" not in state or "baseline" not in state:
        raise ValueError(f"{run_dir / CHECKPOINT}: needs 'mapper' and 'baseline' states (a 'warpsplat map' checkpoint)")
    mapper = Mapper.from_state_dict(state["mapper"], device=device)
    baseline = PointCloudMapper(mapper.config, device=device, num_classes=mapper.num_classes)
    baseline.load_state_dict(state["baseline"])
    memory_path = run_dir / "memory.json"
    return LoadedRun(run_dir, _read_json(run_dir / RUN_SETTINGS_FILE), _read_json(run_dir / "timings.json"),
                     _read_json(memory_path) if memory_path.is_file() else {}, mapper, baseline)


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path}: must hold a JSON object")
    return data


# -- the two methods' views of a frame ------------------------------------------------------------------

def map_view(mapper: Mapper, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
    """The 3DGS map's depth (inf: none) and class ids (sky where empty) at a frame's pose.  # [H, W] x2"""
    out = mapper.render(mapper.camera_for(frame.c2w, frame.K, frame.width, frame.height))
    _, depth, labels = render_pictures(out)
    return depth, labels


def cloud_view(points: torch.Tensor, labels: torch.Tensor, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
    """Z-buffer projection of a point cloud, one pixel a point: depth (inf: no point) and class ids
    (sky: no point) at a frame's pose.  # points [N, 3], labels [N] -> [H, W] x2"""
    H, W = frame.height, frame.width
    dev = points.device  # float64 on the points' own device (the GPU's, for a long traverse's cloud)
    pts = points.detach().to(torch.float64)
    viewmat = viewmat_from_c2w(frame.c2w.to(dev, torch.float64))
    uv, z = project(pts, viewmat, frame.K.to(dev, torch.float64))
    u, v = torch.floor(uv[:, 0]), torch.floor(uv[:, 1])  # pixel (u, v) spans [u, u + 1) x [v, v + 1)
    inside = (z > NEAR_PLANE) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
    pix = (v[inside] * W + u[inside]).long()
    z = z[inside]
    zbuf = torch.full((H * W,), math.inf, dtype=torch.float64, device=dev).scatter_reduce(0, pix, z, "amin")
    nearest = z == zbuf[pix]
    lab = torch.full((H * W,), SKY, dtype=torch.uint8, device=dev)
    lab[pix[nearest]] = labels.detach().to(dev)[inside][nearest].to(torch.uint8)
    return zbuf.reshape(H, W).cpu().numpy(), lab.reshape(H, W).cpu().numpy()


# -- scoring -------------------------------------------------------------------------------------------

def segmentation_dict(scores: SegmentationScores, n_pixels: Optional[int] = None) -> dict:
    """JSON-ready segmentation scores."""
    out = {"iou": scores.per_class(), "mean_iou": scores.mean_iou, "pixel_accuracy": scores.pixel_accuracy,
           "confusion": scores.confusion.tolist()}
    if n_pixels is not None:
        out["n_pixels"] = int(n_pixels)
    return out


class _ViewScores:
    """Depth and segmentation accumulators of one method over one frame set (see the module docstring)."""

    def __init__(self, max_range: float):
        self.depth = DepthAccumulator(max_range)
        self.seg = SegmentationAccumulator(NUM_CLASSES, ignore_index=SKY, unscored=(SKY,))
        self.frames = 0
        self.sky_pixels = 0
        self.sky_shown = 0  # ground-truth sky pixels where the view shows a surface

    def update(self, depth: np.ndarray, labels: np.ndarray, frame: Frame) -> None:
        """One view: ``depth [H, W]`` (inf where it shows nothing) and class ids ``labels [H, W]``."""
        self.depth.update(depth, frame.depth)
        pred, gt = labels.astype(np.int64), frame.labels.numpy().astype(np.int64)
        shown = np.isfinite(depth)
        self.seg.update(pred[shown], gt[shown])  # ground-truth sky is the ignore index
        sky = gt == SKY
        self.sky_pixels += int(sky.sum())
        self.sky_shown += int((sky & shown).sum())
        self.frames += 1

    def result(self) -> dict:
        return {"frames": self.frames, "depth": self.depth.compute().as_dict(),
                "segmentation": segmentation_dict(self.seg.compute(), int(self.seg.confusion.sum())),
                "sky_as_surface": self.sky_shown / self.sky_pixels if self.sky_pixels else float("nan")}


def score_views(run: LoadedRun, ds: TraverseDataset, frames: dict[str, list[int]],
                max_range: float = DEPTH_EVAL_MAX_RANGE, progress: bool = False) -> dict:
    """Per method and frame set (e.g. ``{"held_out": [...], "mapped": [...]}``) the pooled view scores,
    and each method's views per second."""
    points, labels = run.baseline.cloud.points, run.baseline.cloud.labels
    views = {"3dgs": lambda f: map_view(run.mapper, f), "point_cloud": lambda f: cloud_view(points, labels, f)}
    timers = {m: FpsTimer(run.mapper.device) for m in METHODS}
    acc = {m: {name: _ViewScores(max_range) for name in frames} for m in METHODS}
    todo = [(name, i) for name, idx in frames.items() for i in idx]
    for name, i in _bar(todo, progress, "scoring views"):
        frame = ds[i]
        for m in METHODS:
            with timers[m].measure(1):
                depth, lab = views[m](frame)
            acc[m][name].update(depth, lab, frame)
    return {m: {"views": {name: a.result() for name, a in acc[m].items()}, "views_per_second": timers[m].fps}
            for m in METHODS}


def score_surface(rec_xyz: np.ndarray, rec_labels: np.ndarray, gt_xyz, gt_labels,
                  height_dem: Dem, lac_dem: Optional[Dem], threshold: float = SURFACE_DISTANCE_THRESHOLD) -> dict:
    """Surface metrics (overall, per class), 3-D semantic IoU and (unless ``lac_dem`` is None) the LAC
    score of the points per cell, of one reconstruction.

    ``rec_xyz [N, 3]``, ``rec_labels [N]`` (class ids), ``gt_xyz [M, 3]``, ``gt_labels [M]`` (or
    ``gt_xyz`` a :class:`~.surface_metrics.PointChunks` holding the classes, ``gt_labels`` None)."""
    report, nearest_class = surface_scores_and_classes(rec_xyz, gt_xyz, gt_labels, height_dem, threshold)
    out = {"surface": report.as_dict()}
    if lac_dem is not None:
        out["lac"] = asdict(lac_map_score(rec_xyz, lac_dem))
    if len(rec_xyz):
        conf = confusion_matrix(torch.from_numpy(rec_labels.astype(np.int64)),
                                torch.from_numpy(nearest_class), NUM_CLASSES)
        out["semantics_3d"] = segmentation_dict(scores_from_confusion(conf), len(rec_xyz))
    else:
        out["semantics_3d"] = segmentation_dict(scores_from_confusion(np.zeros((NUM_CLASSES,) * 2, np.int64)), 0)
    return out


def perception_threads() -> int:
    """Threads the evaluation's perception scores run on: one per core, at most ``PERCEPTION_EVAL_THREADS``."""
    return max(1, min(PERCEPTION_EVAL_THREADS, os.cpu_count() or 1))


def score_perception(ds: TraverseDataset, depth_source: str, semantic_source: str, frames: list[int],
                     max_range: float = DEPTH_EVAL_MAX_RANGE, progress: bool = False,
                     threads: Optional[int] = None) -> dict:
    """The run's depth and semantic sources against the ground truth of ``frames``, with their FPS.

    The first ``PERCEPTION_TIMED_FRAMES`` are perceived one at a time and timed (the FPS of one call at a
    time, as a front-end calls it); the rest on ``threads`` threads side by side
    (:func:`~warpsplat.mapping.prefetch.perceived_frames`; default :func:`perception_threads`; 0: in turn),
    scored in frame order, so the scores are those of a sequential pass."""
    depth_of, semantics_of = make_depth_estimator(depth_source), make_semantic_source(semantic_source)
    d_acc, s_acc = DepthAccumulator(max_range), SegmentationAccumulator(NUM_CLASSES)
    d_timer, s_timer = FpsTimer(), FpsTimer()
    timed, rest = frames[:PERCEPTION_TIMED_FRAMES], frames[PERCEPTION_TIMED_FRAMES:]

    def perceived():
        for i in timed:
            frame = ds[i]
            with d_timer.measure(1):
                depth = depth_of(frame)
            with s_timer.measure(1):
                sem = semantics_of(frame)
            yield frame, depth, sem
        with contextlib.closing(perceived_frames(ds, rest, depth_of, semantics_of,
                                                 perception_threads() if threads is None else threads)) as items:
            for item in items:
                if item.error is not None:  # a damaged frame: named, as reading it here would
                    raise item.error
                yield item.frame, item.depth, item.semantics

    for frame, depth, sem in _bar(perceived(), progress, f"scoring {depth_source} depth", total=len(frames)):
        d_acc.update(depth, frame.depth)
        s_acc.update(sem.labels, frame.labels)
    return {"depth": {"source": depth_source, **d_acc.compute().as_dict(), "fps": d_timer.fps},
            "segmentation": {"source": semantic_source, **segmentation_dict(s_acc.compute()), "fps": s_timer.fps}}


def open_dataset(run: LoadedRun, dataset_dir=None) -> TraverseDataset:
    """The run's data set (``dataset_dir``, else the one named in its ``run.json``), with ground truth."""
    if dataset_dir is None:
        if "dataset" not in run.settings:
            raise ValueError(f"{run.run_dir / 'run.json'}: names no data set; give the data set folder")
        dataset_dir = run.settings["dataset"]
    ds = TraverseDataset(dataset_dir)
    if not ds.has_ground_truth:
        imported = " (an imported recording has none: map, view and export it)" if ds.kind == "imported" else ""
        raise ValueError(f"{ds.root}: this data set has no scene ground truth (gt_points.ply, gt_dem.npy) to "
                         f"score against{imported}")
    return ds


def run_frames(run: LoadedRun, ds: TraverseDataset) -> dict[str, list[int]]:
    """``{"held_out": [...], "mapped": [...]}`` frame indices of a run."""
    frames = {"held_out": sorted(int(i) for i in run.timings.get("held_out_frames", [])),
              "mapped": sorted({int(r["frame"]) for r in run.mapper.frame_log})}
    if any(i >= len(ds) for v in frames.values() for i in v):
        raise ValueError(f"{run.run_dir}: names frames beyond the {len(ds)} of {ds.root} (another data set?)")
    return frames


PARTS_FOLDER = "eval_parts"  # in the run folder: one JSON per scored part, so a resumed evaluation skips it


PART_SECONDS_FILE = "seconds.json"  # in PARTS_FOLDER: the wall seconds each part took when it was scored


def _kept_seconds(parts_dir: Path) -> dict:
    path = parts_dir / PART_SECONDS_FILE
    try:
        return _read_json(path) if path.is_file() else {}
    except ValueError:  # cut off while writing it
        return {}


def _part(parts_dir: Optional[Path], name: str, compute, seconds: Optional[dict] = None):
    """``compute()``'s JSON-ready dict, or the one already stored as ``parts_dir/name.json``. Stored
    parts are read back as JSON (NaN as None), so a resumed evaluation equals an uninterrupted one.
    ``seconds[name]``: the wall time the part took (kept beside the parts: a stored part keeps its own)."""
    seconds = {} if seconds is None else seconds
    path = None if parts_dir is None else parts_dir / f"{name}.json"
    if path is not None and path.is_file():
        try:
            out = _read_json(path)
        except ValueError:  # cut off while writing it: score the part again
            pass
        else:
            seconds[name] = _kept_seconds(parts_dir).get(name)
            return out
    start = time.perf_counter()
    out = compute()
    seconds[name] = time.perf_counter() - start
    if path is None:
        return out
    parts_dir.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    write_json(tmp, out)
    tmp.replace(path)
    write_json(parts_dir / PART_SECONDS_FILE, {**_kept_seconds(parts_dir), name: seconds[name]})
    return _read_json(path)


def evaluate(run: LoadedRun, ds: TraverseDataset, max_range: float = DEPTH_EVAL_MAX_RANGE,
             progress: bool = False, mapped_every: int = 1, parts_dir=None) -> dict:
    """Every score of a loaded run against its data set (see the module docstring). The views of the
    mapped frames are scored on every ``mapped_every``-th of them (all held-out frames always).
    ``parts_dir``: keep each scored part there (views, each method's surface, the density surface,
    perception) and skip the parts already there (resuming an evaluation that was cut off)."""
    if isinstance(mapped_every, bool) or not isinstance(mapped_every, int) or mapped_every < 1:
        raise ValueError(f"mapped_every must be an int >= 1, got {mapped_every!r}")
    parts_dir = Path(parts_dir) if parts_dir is not None else None
    seconds: dict = {}
    frames = run_frames(run, ds)
    scored = {"held_out": frames["held_out"], "mapped": frames["mapped"][::mapped_every]}
    results = {"run": str(run.run_dir), "dataset": str(ds.root), "depth_source": run.settings.get("depth_source"),
               "semantic_source": run.settings.get("semantic_source"), "config": run.settings.get("config", {}),
               "frames": frames, "scored_frames": scored, "max_range": max_range, "threshold": SURFACE_DISTANCE_THRESHOLD,
               "timings": {k: v for k, v in run.timings.items() if k != "memory_vs_frames"},
               "memory_vs_frames": run.timings.get("memory_vs_frames", []),
               "methods": _part(parts_dir, "views", lambda: score_views(run, ds, scored, max_range, progress), seconds)}

    @functools.cache  # opened at most once, and only if a part still needs it
    def chunks():  # memory-mapped (never all in memory)
        return ground_truth_chunks(ds)

    def ground_truth(lac: bool):  # score_surface's ground truth; the LAC DEM only if its LAC score is kept
        height_dem, lac_dem = natural_dems(ds)
        return chunks(), None, height_dem, lac_dem if lac else None

    recs = {"3dgs": (run.mapper.map.means.detach(), run.mapper.map.labels()),
            "point_cloud": (run.baseline.cloud.points, run.baseline.cloud.labels)}
    memory = {"3dgs": run.memory.get("gaussians") or run.mapper.memory_report(),
              "point_cloud": run.memory.get("baseline") or run.baseline.memory_report()}
    # LAC of the points per cell: kept for the 3DGS means (lac_means); the point cloud's is score_dems'
    # (the same raster of its points on the LAC cells), so it is not scored here as well
    for m, (xyz, lab) in recs.items():
        xyz, lab = xyz.cpu().numpy().astype(np.float64), lab.cpu().numpy()
        results["methods"][m].update(_part(parts_dir, f"surface_{m}",
                                           lambda: score_surface(xyz, lab, *ground_truth(lac=m == "3dgs")), seconds))
        results["methods"][m].update({"count": int(len(xyz)), "memory": memory[m]})

    def score_density():
        xyz, lab = density_surface(run.mapper, (ds[i] for i in frames["mapped"]))  # one frame in memory at a time
        density = score_surface(xyz.numpy().astype(np.float64), lab.numpy(), *ground_truth(lac=False))
        return {"surface": density["surface"], "count": int(len(xyz))}

    results["methods"]["3dgs"]["density_surface"] = _part(parts_dir, "density_surface", score_density, seconds)

    results["methods"]["3dgs"]["lac_means"] = results["methods"]["3dgs"]["lac"]  # the means per cell, for comparison
    dems = _part(parts_dir, "dems", lambda: score_dems(run, *natural_dems(ds)), seconds)
    for m, scores in dems.items():
        results["methods"][m].update(scores)
    results["methods"]["3dgs"]["mapping_fps"] = run.timings.get("frames_per_second")
    depth_source, semantic_source = run.settings.get("depth_source"), run.settings.get("semantic_source")
    if depth_source and semantic_source:
        results["perception"] = _part(parts_dir, "perception", lambda: score_perception(
            ds, depth_source, semantic_source, sorted(frames["held_out"] + frames["mapped"]), max_range, progress),
            seconds)
    results["eval_seconds"] = seconds  # per part: where an evaluation's time goes (a stored part: when scored)
    return results


def evaluate_run(run_dir, dataset_dir=None, device="cpu", max_range: float = DEPTH_EVAL_MAX_RANGE,
                 progress: bool = False, out=None, mapped_every: int = 1) -> dict:
    """Score a run folder and write the results to ``out`` (default ``RUN/eval.json``; False: don't)."""
    run = load_run(run_dir, device)
    results = evaluate(run, open_dataset(run, dataset_dir), max_range, progress, mapped_every)
    if out is not False:
        write_json(Path(out) if out else run.run_dir / RESULTS_FILE, results)
    return results


def _bar(items, enabled: bool, desc: str, total: Optional[int] = None):
    if not enabled:
        return items
    from ..progress import bar

    return bar(items, desc=desc, unit="frame", leave=False, total=total)

