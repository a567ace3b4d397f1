"""``warpsplat demo``: the main job of the README's 'make demo', end to end on the built-in synthetic lunar traverse.

1. simulate the traverse into ``OUT/dataset`` (kept and reused when it is already there);
2. map it with the 3DGS mapper and the point-cloud baseline, once per available cell of the
   {estimated, ground-truth} depth x segmentation grid (``OUT/runs/<cell>/``);
3. score every run (``eval.json``), draw the figures (``OUT/figures/``);
4. write ``OUT/report.md`` with the tables and figures, and say where it is.

The mapper settings (``demo_config``) are chosen to keep ``--preset demo`` short on a 2-core CPU
(measured times: docs/quickstart.md); the report says which they are.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Optional

from .constants import (DEM_MASK_RADIUS, DEMO_DEPTH_SOURCES, DEMO_FINAL_ITERATIONS, DEMO_HOLDOUT_EVERY,
                        DEMO_ITERATIONS_PER_FRAME, DEMO_MAX_WORKERS, DEMO_PIXEL_STRIDE, DEMO_SCORE_MAPPED_EVERY,
                        DEMO_VOXEL_SIZE, DEMO_WORKER_GIB, PAPER_DEPTH_SOURCES, PAPER_SCORE_MAPPED_EVERY,
                        PAPER_SLICE_DEPTH_SOURCES, PAPER_SLICE_FINAL_ITERATIONS, PAPER_SLICE_ITERATIONS_PER_FRAME,
                        PAPER_SLICE_SCORE_MAPPED_EVERY, PAPER_SLICE_WORKER_GIB, PAPER_SLICE_WORKERS)
from .mapping.cli import add_device_option
from .mapping.config import MapperConfig

DATASET_FOLDER = "dataset"
FIGURES_FOLDER = "figures"
REPORT_FILE = "report.md"
SETTINGS_FILE = "demo_settings.json"  # what the runs in OUT were made with (a re-run with the same resumes them)
STAGES_FILE = "stages.json"  # wall time and peak memory of each stage, over every invocation
DEMO_PRESETS = ("demo", "tiny", "paper", "paper-slice", "tiny-slice")
SLICE_PRESETS = ("paper-slice", "tiny-slice")  # the paper's settings on a slice (tiny-slice: its CI-sized copy)


def demo_config(**overrides) -> MapperConfig:
    """The demo's mapper settings (coarse voxels, every 2nd pixel, few optimiser steps), with any field
    overridden."""
    base = MapperConfig(voxel_size=DEMO_VOXEL_SIZE, pixel_stride=DEMO_PIXEL_STRIDE,
                        iterations_per_frame=DEMO_ITERATIONS_PER_FRAME, final_iterations=DEMO_FINAL_ITERATIONS)
    return dataclasses.replace(base, **overrides)


def slice_config(**overrides) -> MapperConfig:
    """The paper slice's mapper settings: the mapper's defaults (whatever the method is now) but the
    optimiser iterations a CPU affords, with any field overridden."""
    return dataclasses.replace(MapperConfig(), **{"iterations_per_frame": PAPER_SLICE_ITERATIONS_PER_FRAME,
                                                  "final_iterations": PAPER_SLICE_FINAL_ITERATIONS, **overrides})


def preset_defaults(preset: str) -> dict:
    """The demo's settings for a preset: the mapper config, depth sources (None: all), frames scored,
    the most worker processes by default and the memory each needs (GiB; see :func:`default_workers`)."""
    if preset == "paper":
        return {"config": MapperConfig(), "depth_sources": list(PAPER_DEPTH_SOURCES),
                "mapped_every": PAPER_SCORE_MAPPED_EVERY, "workers": 1, "worker_gib": PAPER_SLICE_WORKER_GIB}
    if preset in SLICE_PRESETS:
        return {"config": slice_config(), "depth_sources": list(PAPER_SLICE_DEPTH_SOURCES),
                "mapped_every": PAPER_SLICE_SCORE_MAPPED_EVERY, "workers": PAPER_SLICE_WORKERS,
                "worker_gib": PAPER_SLICE_WORKER_GIB}
    return {"config": demo_config(), "depth_sources": list(DEMO_DEPTH_SOURCES), "mapped_every": DEMO_SCORE_MAPPED_EVERY,
            "workers": DEMO_MAX_WORKERS, "worker_gib": DEMO_WORKER_GIB}


def default_workers(most: int, device: str, worker_gib: float = DEMO_WORKER_GIB) -> int:
    """Worker processes when ``--workers`` is not given: on the CPU one per usable core, at most
    ``most`` and as many as the free memory holds at ``worker_gib`` GiB each, at least one (Warp's
    CPU backend runs a kernel on one thread, so a second process uses the second core); on a GPU, and
    under torchrun (whose processes share the cells already), one."""
    import torch

    from . import distributed as dist
    from .workers import usable_cores

    if torch.device(device).type != "cpu" or dist.world_size() > 1:
        return 1
    cores = usable_cores()
    free = _available_gib()
    fits = int(free // worker_gib) if free is not None else most
    return max(1, min(most, cores, fits))


def _available_gib() -> Optional[float]:
    """Memory available to new processes (Linux's MemAvailable), GiB; None where it is not known."""
    try:
        with open("/proc/meminfo") as f:
            kib = next(int(line.split()[1]) for line in f if line.startswith("MemAvailable:"))
    except (OSError, StopIteration, ValueError, IndexError):
        return None
    return kib / 1024 ** 2


def ensure_dataset(root: Path, preset: str, seed: int, device: Optional[str], progress: bool):
    """Open the data set at ``root``, simulating it first unless a complete one of ``preset`` is there
    (an interrupted simulation of the same settings is resumed). Returns it and the seconds simulated."""
    from .dataset import DatasetError, TraverseDataset
    from .sim.simulate import simulate
    from .sim.writer import PROGRESS_FILE

    if (root / "meta.json").is_file():
        try:
            ds = TraverseDataset(root)
        except DatasetError as exc:  # a damaged data set: write it again
            print(f"[demo] {exc}; simulating again", flush=True)
        else:
            if ds.meta.get("preset") != preset or ds.meta.get("seed") != seed:
                raise ValueError(f"--out: {root} holds preset {ds.meta.get('preset')!r} seed {ds.meta.get('seed')!r}, "
                                 f"not {preset!r} seed {seed}; use another --out")
            if progress:
                print(f"[demo] reusing the data set in {root}", flush=True)
            return ds, 0.0
    start = time.perf_counter()
    resume = (root / PROGRESS_FILE).is_file() and not (root / "meta.json").is_file()
    if resume and progress:
        print(f"[demo] resuming the interrupted simulation in {root}", flush=True)
    try:
        simulate(preset, root, seed=seed, progress=progress, device=device, overwrite=root.exists(), resume=resume)
    except ValueError as exc:
        if not resume or "other settings" not in str(exc):
            raise
        raise ValueError(f"--out: {root} holds an interrupted simulation of other settings than preset {preset!r} "
                         f"seed {seed}; use another --out") from None
    return TraverseDataset(root), time.perf_counter() - start


def demo_settings(preset: str = "demo", seed: int = 0, config: Optional[MapperConfig] = None,
                  holdout_every: int = DEMO_HOLDOUT_EVERY, mapped_every: Optional[int] = None) -> dict:
    """What a demo's runs are made with (``OUT/demo_settings.json``; a re-run with the same resumes them),
    the preset's defaults for what is None, as JSON reads it back."""
    defaults = preset_defaults(preset)
    config = config or defaults["config"]
    mapped_every = mapped_every if mapped_every is not None else defaults["mapped_every"]
    return json.loads(json.dumps({"preset": preset, "seed": seed, "config": config.to_dict(),
                                  "holdout_every": holdout_every, "mapped_every": mapped_every}))


def _select_cells(cells: list, kind: str, wanted: Optional[list[str]], option: str) -> list:
    """The cells whose depth or semantic source (``kind``: the cell field) is one of ``wanted`` (None: all;
    a cell without that source, not available here, stays to be listed); an unknown source is refused,
    naming the command-line ``option``."""
    if wanted is None:
        return cells
    known = list(dict.fromkeys(getattr(c, kind) for c in cells if getattr(c, kind)))  # in the grid's order
    unknown = sorted(set(wanted) - set(known))
    if unknown:
        raise ValueError(f"{option}: the demo's grid has cells of {', '.join(known)} only, got {', '.join(unknown)}")
    return [c for c in cells if getattr(c, kind) is None or getattr(c, kind) in wanted]


def _resumable(out: Path, settings: dict) -> bool:
    """True when ``out`` holds runs made with ``settings`` (they are resumed); else records them."""
    from .mapping.outputs import write_json

    path = out / SETTINGS_FILE
    if path.is_file() and json.loads(path.read_text()) == settings:
        return True
    out.mkdir(parents=True, exist_ok=True)
    write_json(path, settings)
    return False


@dataclasses.dataclass(frozen=True)
class CellExtras:
    """The ablation's ``post`` for the demo: a scored cell's figures into ``figures_dir`` and, with
    ``breakdown`` (the slices by default, any preset with ``--breakdown``), its error breakdown, made in the
    cell's worker beside the other cells:
    ``{"figures": {name: png path}, "breakdown": run_breakdown's dict}``. Kept in the run folder
    (``CELL_EXTRAS_FILE``: paths relative to it, and the hash of the scores they show), so a resumed
    demo reads them back and a run mapped and scored again is drawn again."""

    figures_dir: Path
    breakdown: bool = False

    @property
    def stage(self) -> str:
        return "figures and breakdown" if self.breakdown else "figures"

    def kept(self, run_dir) -> Optional[dict]:
        """What an earlier call kept for the run's present scores (figure paths absolute), else None."""
        run_dir = Path(run_dir)
        try:
            kept = json.loads((run_dir / CELL_EXTRAS_FILE).read_text())
            figures = {k: (run_dir / v).resolve() for k, v in kept["figures"].items()}
        except (OSError, ValueError, KeyError, TypeError, AttributeError):  # none yet, or damaged: made again
            return None
        if kept.get("scores") != _scores_hash(run_dir) or not all(p.is_file() for p in figures.values()):
            return None
        if self.breakdown and "breakdown" not in kept:
            return None
        return {**{k: v for k, v in kept.items() if k != "scores"}, "figures": {k: str(p) for k, p in figures.items()}}

    def __call__(self, run_dir, dataset_dir, device: str) -> dict:
        import os

        from .dataset import TraverseDataset
        from .eval.breakdown import run_breakdown
        from .eval.breakdown_figure import range_precision_figure, range_rows
        from .eval.evaluate import load_run
        from .eval.figures import run_figures
        from .eval.titles import run_title
        from .mapping.outputs import write_json

        run_dir = Path(run_dir)
        extras = self.kept(run_dir)
        if extras is not None:
            return extras
        run, ds = load_run(run_dir, device), TraverseDataset(dataset_dir)
        figures = run_figures(run, ds, self.figures_dir, prefix=f"{run_dir.name}_")
        extras = {}
        if self.breakdown:  # and its picture: precision and recall by range, 3DGS against the point cloud
            extras["breakdown"] = run_breakdown(run, ds)
            figures["range_precision"] = range_precision_figure(
                self.figures_dir / f"{run_dir.name}_range_precision.png", range_rows(extras["breakdown"]),
                f"{run_title(run.settings, run_dir.name)}: 3DGS against the point cloud by range")
        figures = {k: Path(v).resolve() for k, v in figures.items()}
        extras = {"figures": {k: str(p) for k, p in figures.items()}, **extras}
        write_json(run_dir / CELL_EXTRAS_FILE, {**extras, "scores": _scores_hash(run_dir), "figures": {
            k: os.path.relpath(p, run_dir.resolve()) for k, p in figures.items()}})
        return extras


def _scores_hash(run_dir: Path) -> Optional[str]:
    """SHA-256 of the run's ``eval.json`` (None without one)."""
    from .eval.evaluate import RESULTS_FILE
    from .perception.model_card import sha256

    path = run_dir / RESULTS_FILE
    return sha256(path) if path.is_file() else None


def run_demo(out="runs/demo", preset: str = "demo", device: str = "cpu", seed: int = 0,
             depth_sources: Optional[list[str]] = None, config: Optional[MapperConfig] = None,
             holdout_every: int = DEMO_HOLDOUT_EVERY, mapped_every: Optional[int] = None,
             progress: bool = True, workers: Optional[int] = None, report_path=None,
             semantic_sources: Optional[list[str]] = None, breakdown: Optional[bool] = None) -> Optional[Path]:
    """Run the whole demo into ``out``; returns the path of the report (``out/report.md``, or
    ``report_path`` with its figures copied beside it). ``depth_sources`` limits the grid to those depth
    sources (default, None: the preset's, ground truth and SGBM; paper: ground truth and RAFT-Stereo),
    each with every segmentation source (or those of ``semantic_sources``). ``workers``: cells mapped,
    scored and drawn side by side, each in its own process (default: :func:`default_workers`). ``breakdown``:
    each cell's error breakdown and the report's section on where 3DGS loses (default, None: on the slices).
    Under torchrun rank 0 simulates and reports (the others return None) and every process maps its share of
    the cells.

    Every stage resumes from what ``out`` holds: a complete data set is reused (an interrupted one
    resumed); when the runs there were made with the same settings, each is resumed (a scored run is
    kept, a cut-off map goes on from its checkpoint, a cut-off evaluation skips the parts it scored);
    other settings map afresh. ``out/stages.json`` keeps each stage's wall time and peak memory.
    Under torchrun the processes share the cells (:func:`~warpsplat.eval.ablation.run_ablation`) and
    only rank 0 returns the report's path (the others: None)."""
    from . import distributed as dist
    from .eval.ablation import ablation_grid, run_ablation
    from .eval.paper_reference import paper_table
    from .eval.report import write_report
    from .stages import StageLog

    if preset not in DEMO_PRESETS:
        raise ValueError(f"preset must be one of {DEMO_PRESETS}, got {preset!r}")
    start = time.perf_counter()
    load = [_load_average()]
    out = Path(out)
    defaults = preset_defaults(preset)
    config = config or defaults["config"]
    depth_sources = depth_sources if depth_sources is not None else defaults["depth_sources"]
    mapped_every = mapped_every if mapped_every is not None else defaults["mapped_every"]
    workers = workers if workers is not None else default_workers(defaults["workers"], device, defaults["worker_gib"])
    cells = ablation_grid()
    cells = _select_cells(_select_cells(cells, "depth_source", depth_sources, "--depth"),
                          "semantic_source", semantic_sources, "--semantics")
    main = dist.is_main()  # under torchrun: rank 0 simulates and reports, every process maps its cells
    devices = dist.all_devices(device)
    stages = StageLog(out / STAGES_FILE) if main else None
    sim_seconds, resume = 0.0, None
    if main:
        with stages.stage("simulate"):
            ds, sim_seconds = ensure_dataset(out / DATASET_FOLDER, preset, seed, device, progress)
        # the cells are not part of it: each has its own run folder, so a run with fewer cells is reused later
        resume = _resumable(out, demo_settings(preset, seed, config, holdout_every, mapped_every))
        if not resume:  # the runs are mapped afresh: only the data set's time carries over
            stages.stages = {k: v for k, v in stages.stages.items() if k == "simulate"}
    resume = dist.broadcast_object(resume)  # after rank 0's data set is on disk
    if not main:
        from .dataset import TraverseDataset

        ds = TraverseDataset(out / DATASET_FOLDER)
    cells_start = time.perf_counter()
    # each cell's figures (and the slices' breakdown): in the cell's worker, beside the other cells
    post = CellExtras(out / FIGURES_FOLDER, breakdown=preset in SLICE_PRESETS if breakdown is None else breakdown)
    summary = run_ablation(ds.root, out, config, device, holdout_every, progress and main, cells, mapped_every,
                           resume=resume, stages=stages, workers=workers, post=post)
    if not main:
        return None
    summary["cells_wall_seconds"], summary["workers"] = time.perf_counter() - cells_start, workers
    load.append(_load_average())
    scored = [e for e in summary["cells"] if e["available"]]
    breakdowns = {e["name"]: e["extras"]["breakdown"] for e in scored if "breakdown" in e["extras"]}
    figures = {e["name"]: {k: Path(v) for k, v in e["extras"]["figures"].items()} for e in scored}
    wall = time.perf_counter() - start
    report_path = Path(report_path) if report_path is not None else out / REPORT_FILE
    if report_path != out / REPORT_FILE:  # a report elsewhere (e.g. docs/): its figures beside it
        figures = _copy_figures(figures, report_path.parent / "images" / report_path.stem)
    notes = _notes(ds, config, holdout_every, mapped_every, sim_seconds, wall, preset) + [_cells_note(summary)]
    sections = ""
    if preset in SLICE_PRESETS:
        from .eval.paper_slice import slice_sections

        sections = slice_sections(summary["cells"], breakdowns)
        notes += _slice_notes(load)
    elif preset == "paper":
        from .eval.paper_slice import scale_sections

        sections = scale_sections(summary["cells"], breakdowns)
    elif breakdowns:  # another traverse broken down on request
        from .eval.paper_slice import loss_sections

        sections = loss_sections(summary["cells"], breakdowns)
    with stages.stage("report"):
        title = (f"The seed paper's experiment on a slice of its traverse ('{preset}', CPU)" if preset in SLICE_PRESETS
                 else f"warpsplat demo: the '{preset}' lunar traverse")
        report = write_report(report_path, summary["cells"], title=title, intro=_intro(ds, preset, seed, device),
                              figures=figures, notes=notes + [_launch_note(devices)], sections=sections)
    with open(report, "a") as f:
        if preset == "paper":
            f.write(f"\n## The seed paper's figures beside ours\n\n{paper_table(summary['cells'])}\n")
        f.write("\n## Wall time and peak memory of each stage\n\nSummed over the invocations that ran it "
                "(a job cut off by a time limit resumes where it stopped). Host memory is a running peak: the "
                "high-water mark, when the stage ended, of the process that ran it (a worker's for a cell mapped "
                "in one), so a stage after a larger one in the same process shows that one's; GPU memory is the "
                f"stage's own peak{' (rank 0 of the launch: its own cells only)' if len(devices) > 1 else ''}.\n\n"
                f"{stages.table()}\n")
    if progress:
        print(f"[demo] done in {wall:.0f} s", flush=True)
    return report


def _launch_note(devices: list[str]) -> str:
    if len(devices) == 1:
        return f"Launch: one process on `{devices[0]}` (under torchrun the cells spread over the processes)."
    return (f"Launch: torchrun, {len(devices)} processes on " + ", ".join(f"`{d}`" for d in devices)
            + "; rank i mapped cells i, i + N, ... (the Timing table says which process ran each cell and its "
            "wall time); rank 0 simulated the data set, drew the figures and wrote this report.")


CELL_EXTRAS_FILE = "cell_extras.json"  # in the run folder: a cell's figure paths (and a slice's breakdown)
# the figures a report outside the run folder takes along (range_precision: the slices')
DOC_FIGURES = ("top_down", "depth_errors", "range_precision")


def _copy_figures(figures: dict, folder: Path) -> dict:
    """``DOC_FIGURES`` of each cell copied into ``folder``; the same mapping to the copies."""
    import shutil

    folder.mkdir(parents=True, exist_ok=True)
    out = {}
    for name, figs in figures.items():
        out[name] = {}
        for key in (k for k in DOC_FIGURES if k in figs):
            dest = folder / f"{name}_{key}.png"
            shutil.copyfile(figs[key], dest)
            out[name][key] = dest
    return out


def _load_average() -> float:
    import os

    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def _machine() -> str:
    """The CPU's model and core count, torch's and Warp's versions."""
    import os
    import platform

    import torch

    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            model = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), model)
    except OSError:
        pass
    try:
        import warp

        warp_version = warp.__version__
    except (ImportError, AttributeError):
        warp_version = "?"
    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "no GPU"
    return f"{model}, {os.cpu_count()} cores, {gpu}; torch {torch.__version__}, warp {warp_version}"


def _slice_notes(load: list[float]) -> list[str]:
    return [f"Machine: {_machine()}. Load average (1 min) {load[0]:.1f} when this invocation started and "
            f"{load[-1]:.1f} after its cells (other jobs shared the machine: wall times count their turns too; "
            "the CPU times in the stage table do not)."]


def _cells_note(summary: dict) -> str:
    cells = [e for e in summary["cells"] if e["available"]]
    ran = [e for e in cells if not e.get("reused")]
    return (f"Cells: {len(ran)} of {len(cells)} mapped, scored and drawn in this invocation, {summary['workers']} at "
            f"a time (each in its own process: Warp's CPU backend runs a kernel on one thread), in "
            f"{summary['cells_wall_seconds']:.0f} s wall.")


def ordinal(n: int) -> str:
    """1st, 2nd, 3rd, 4th, ..., 11th, 12th, 13th, 21st."""
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def _intro(ds, preset: str, seed: int, device: str) -> str:
    gt = ds.meta.get("gt_points", {})
    n_slice = ds.meta.get("config", {}).get("slice_frames", 0)
    length = (f"the first {n_slice} frames ({ds.meta['config']['traverse']['speed'] * (n_slice - 1):g} m) of the "
              f"{ds.meta.get('length_m', '?')} m traverse, in its world (meshed in full where these cameras see)"
              if n_slice else f"{ds.meta.get('length_m', '?')} m long")
    return (f"Synthetic traverse `{ds.root}`: preset `{preset}`, seed {seed}, {len(ds)} stereo frames at "
            f"{ds.width}x{ds.height}, {length}; ground truth: "
            f"{gt.get('count', 0):,} surface samples at {gt.get('spacing', float('nan')) * 100:g} cm spacing "
            f"within {gt.get('max_depth', '?')} m of the cameras. Mapped on `{device}`.")


def _notes(ds, config: MapperConfig, holdout_every: int, mapped_every: int, sim_seconds: float,
           wall: float, preset: str = "demo") -> list[str]:
    spacing = ds.meta.get("gt_points", {}).get("spacing", float("nan"))
    simulated = (f"of which {sim_seconds:.0f} s simulating the data set" if sim_seconds > 0
                 else "the data set was reused from an earlier run, not simulated again")
    which = ("The mapper's default settings (the paper preset, for a GPU)" if preset == "paper" else
             "The mapper's default settings but the optimiser iterations a 2-core CPU affords" if preset in SLICE_PRESETS
             else
             "Demo mapper settings, chosen to keep `warpsplat demo --preset demo` short on a 2-core CPU (measured "
             "times: docs/quickstart.md)")
    caveat = ("" if preset in ("paper", *SLICE_PRESETS) else " The 3DGS map is therefore barely optimised: its numbers show the "
              "pipeline, not the method's ceiling (the paper preset with the default settings is the job for a GPU).")
    notes = [
        f"{which}: voxel size {config.voxel_size:g} m (one Gaussian / point per new voxel), pixel "
        f"stride {config.pixel_stride} (every {ordinal(config.pixel_stride)} pixel in x and y back-projected), "
        f"{config.iterations_per_frame} optimiser iteration(s) per frame and {config.final_iterations} after "
        f"the traverse, {config.mode} mode{', the active region on' if config.active_region else ''}; every "
        f"{ordinal(holdout_every)} frame held out (not mapped) and "
        f"scored as a novel view; of the mapped frames, the views of every {ordinal(mapped_every)} are scored."
        f"{caveat}",
        f"Wall time of this invocation: {wall:.0f} s in all; {simulated} (every stage over every invocation: "
        "the table at the end).",
        f"The ground-truth surface is sampled every {spacing * 100:g} cm, so even a perfect reconstruction has "
        f"a mean nearest-sample distance (accuracy) of about 0.4 times that; coarse voxels "
        f"({config.voxel_size * 100:g} cm) bound recall and completeness at the 5 cm threshold.",
        "Height errors and the LAC score use the ground-truth DEM of the natural surface (terrain and rocks); "
        f"DEM nodes within {DEM_MASK_RADIUS * 100:g} cm of a lander / rover / astronaut sample are left out "
        "(the per-class tables give height errors for regolith and rock only). The LAC score counts the "
        "seen natural cells only.",
        "3-D mIoU: each Gaussian's / point's class against the class of its nearest ground-truth sample (the "
        "same rule for both maps). View mIoU: rendered (3DGS) or projected (point cloud) labels against the "
        "label images, sky not scored (the rule is stated beside the tables); with the ground-truth semantic "
        "source the inputs are perfect, so these measure the map; with a segmentation model (estimated "
        "segmentation) they measure the model and the map together.",
        "Views/s: rendering (3DGS) or z-buffer projection (point cloud) of one view on this device. The "
        "run times the 3DGS mapper only (front-end + optimiser); the point cloud shares the front-end and has "
        "no optimiser, so no separate mapping FPS is given for it.",
    ]
    return notes


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="simulate, map (3DGS + point cloud), evaluate and write report.md",
                       description=__doc__)
    p.add_argument("--out", default="runs/demo", help="output folder")
    p.add_argument("--preset", choices=DEMO_PRESETS, default="demo",
                   help="demo: 320x240, 31 frames; tiny: 64x48, 5 frames (how long: docs/quickstart.md); paper: the "
                        "120 m traverse at 1024x768 with 1 cm ground truth and the mapper's defaults, for one GPU "
                        "(benchmarks/paper_demo.sh); paper-slice: its first 10 m in its world cropped to what they "
                        "see, the mapper's defaults but the optimiser iterations a 2-core CPU affords, ground truth "
                        "and SGBM depth (docs/paper_slice.md); tiny-slice: the same cut of tiny (a test); re-run the "
                        "same command to resume a cut-off job")
    add_device_option(p)
    p.add_argument("--seed", type=int, default=0, help="world and noise seed of the simulation")
    p.add_argument("--depth", nargs="+", default=None, metavar="SOURCE",
                   help="map with these registered depth sources, e.g. gt sgbm bm raft (default: "
                        f"{' '.join(DEMO_DEPTH_SOURCES)}; paper: {' '.join(PAPER_DEPTH_SOURCES)})")
    p.add_argument("--semantics", nargs="+", default=None, metavar="SOURCE",
                   help="map with these registered segmentation sources only, e.g. gt manet (default: all); a "
                        "later run with more reuses the cells done")
    p.add_argument("--workers", type=int, default=None,
                   help="cells mapped, scored and drawn side by side, each in its own process (default on the CPU: "
                        f"one per core, at most {DEMO_MAX_WORKERS} and {DEMO_WORKER_GIB:g} GiB of free memory each; the "
                        f"slices: at most {PAPER_SLICE_WORKERS}, {PAPER_SLICE_WORKER_GIB:g} GiB each; paper and GPUs: 1)")
    p.add_argument("--report", default=None, metavar="PATH",
                   help="write the report there (default: OUT/report.md), its main figures copied into "
                        "images/STEM/ beside it")
    p.add_argument("--active-region", action="store_true",
                   help="map with the active region on (each optimiser iteration works on the Gaussians within "
                        "reach of its keyframes only; the preset's mapper settings otherwise; an --out mapped "
                        "without it maps its cells afresh)")
    p.add_argument("--breakdown", action=argparse.BooleanOptionalAction, default=None,
                   help="each cell's error breakdown (accuracy, precision, recall by range, views and class) and the "
                        "report's section on where 3DGS loses to the point cloud (default: on for the slices)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args) -> int:
    from . import distributed as dist
    from ._warp import check_device, cpu_threads

    from .stages import terminate_as_exit

    device = check_device(args.device, "--device")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    config = dataclasses.replace(preset_defaults(args.preset)["config"], active_region=True) \
        if args.active_region else None  # None: the preset's
    terminate_as_exit()  # a time limit's SIGTERM keeps what was done (stage times, checkpoints)
    try:
        with dist.session(device) as device, cpu_threads(device):  # under torchrun: cuda:LOCAL_RANK each
            report = run_demo(args.out, args.preset, device, args.seed, args.depth, config=config,
                              progress=not args.no_progress, workers=args.workers, report_path=args.report,
                              semantic_sources=args.semantics, breakdown=args.breakdown)
    except KeyboardInterrupt as exc:  # Ctrl-C (in the worker processes too): say how to go on
        said = f"{exc}; " if str(exc) else ""
        raise KeyboardInterrupt(f"{said}what was done is kept in {args.out}: run the same command again to resume "
                                "it") from None
    if report is not None:
        print(f"report: {report}")
    return 0
