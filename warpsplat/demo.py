"""``warpsplat demo``: the README's main job, end to end on the built-in synthetic lunar traverse.

1. simulate the traverse into ``OUT/dataset`` (kept and reused when it is already there);
2. map it with the 3DGS mapper and the point-cloud baseline, once per available cell of the
   {estimated, ground-truth} depth x segmentation grid (``OUT/runs/<cell>/``);
3. score every run (``eval.json``), draw the figures (``OUT/figures/``);
4. write ``OUT/report.md`` with the tables and figures, and say where it is.

The mapper settings (``demo_config``) are chosen to keep ``--preset demo`` short on a 2-core CPU
(measured times: the README); the report says which they are.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Optional

from . import distributed as dist
from .constants import (DEM_MASK_RADIUS, DEMO_DEPTH_SOURCES, DEMO_FINAL_ITERATIONS, DEMO_HOLDOUT_EVERY,
                        DEMO_ITERATIONS_PER_FRAME, DEMO_PIXEL_STRIDE, DEMO_SCORE_MAPPED_EVERY, DEMO_VOXEL_SIZE,
                        PAPER_DEPTH_SOURCES, PAPER_SCORE_MAPPED_EVERY)
from .mapping.cli import add_device_option
from .mapping.config import MapperConfig

DATASET_FOLDER = "dataset"
FIGURES_FOLDER = "figures"
REPORT_FILE = "report.md"
SETTINGS_FILE = "demo_settings.json"  # what the runs in OUT were made with (a re-run with the same resumes them)
STAGES_FILE = "stages.json"  # wall time and peak memory of each stage, over every invocation
DEMO_PRESETS = ("demo", "tiny", "paper")


def demo_config(**overrides) -> MapperConfig:
    """The demo's mapper settings (coarse voxels, every 2nd pixel, few optimiser steps), with any field
    overridden."""
    base = MapperConfig(voxel_size=DEMO_VOXEL_SIZE, pixel_stride=DEMO_PIXEL_STRIDE,
                        iterations_per_frame=DEMO_ITERATIONS_PER_FRAME, final_iterations=DEMO_FINAL_ITERATIONS)
    return dataclasses.replace(base, **overrides)


def preset_defaults(preset: str) -> dict:
    """The demo's settings for a preset: the mapper config, depth sources (None: all), frames scored."""
    if preset == "paper":
        return {"config": MapperConfig(), "depth_sources": list(PAPER_DEPTH_SOURCES),
                "mapped_every": PAPER_SCORE_MAPPED_EVERY}
    return {"config": demo_config(), "depth_sources": list(DEMO_DEPTH_SOURCES), "mapped_every": DEMO_SCORE_MAPPED_EVERY}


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
                raise ValueError(f"out: {root} holds preset {ds.meta.get('preset')!r} seed {ds.meta.get('seed')!r}, "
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
        raise ValueError(f"out: {root} holds an interrupted simulation of other settings than preset {preset!r} "
                         f"seed {seed}; use another --out") from None
    return TraverseDataset(root), time.perf_counter() - start


def _resumable(out: Path, settings: dict) -> bool:
    """True when ``out`` holds runs made with ``settings`` (they are resumed); else records them."""
    import json

    from .mapping.outputs import write_json

    settings = json.loads(json.dumps(settings))
    path = out / SETTINGS_FILE
    if path.is_file() and json.loads(path.read_text()) == settings:
        return True
    out.mkdir(parents=True, exist_ok=True)
    write_json(path, settings)
    return False


def run_demo(out="runs/demo", preset: str = "demo", device: str = "cpu", seed: int = 0,
             depth_sources: Optional[list[str]] = None, config: Optional[MapperConfig] = None,
             holdout_every: int = DEMO_HOLDOUT_EVERY, mapped_every: Optional[int] = None,
             progress: bool = True) -> Optional[Path]:
    """Run the whole demo into ``out``; returns the path of ``report.md``. ``depth_sources`` limits the
    grid to those depth sources (default, None: the preset's, ground truth and SGBM; paper: ground truth
    and RAFT-Stereo), each with every segmentation source.

    Every stage resumes from what ``out`` holds: a complete data set is reused (an interrupted one
    resumed); when the runs there were made with the same settings, each is resumed (a scored run is
    kept, a cut-off map goes on from its checkpoint, a cut-off evaluation skips the parts it scored);
    other settings map afresh. ``out/stages.json`` keeps each stage's wall time and peak memory.
    Under torchrun the processes share the cells (:func:`~warpsplat.eval.ablation.run_ablation`) and
    only rank 0 returns the report's path (the others: None)."""
    from .eval.ablation import ablation_grid, run_ablation
    from .eval.evaluate import load_run
    from .eval.figures import run_figures
    from .eval.paper_reference import paper_table
    from .eval.report import write_report
    from .stages import StageLog

    if preset not in DEMO_PRESETS:
        raise ValueError(f"preset must be one of {DEMO_PRESETS}, got {preset!r}")
    start = time.perf_counter()
    out = Path(out)
    defaults = preset_defaults(preset)
    config = config or defaults["config"]
    depth_sources = depth_sources if depth_sources is not None else defaults["depth_sources"]
    mapped_every = mapped_every if mapped_every is not None else defaults["mapped_every"]
    cells = ablation_grid()
    if depth_sources is not None:
        unknown = set(depth_sources) - {c.depth_source for c in cells if c.depth_source}
        if unknown:
            raise ValueError(f"depth_sources names unregistered sources {sorted(unknown)}")
        cells = [c for c in cells if c.depth_source is None or c.depth_source in depth_sources]
    main = dist.is_main()  # under torchrun: rank 0 simulates and reports, every process maps its cells
    devices = dist.all_devices(device)
    stages = StageLog(out / STAGES_FILE) if main else None
    sim_seconds, resume = 0.0, None
    if main:
        with stages.stage("simulate"):
            ds, sim_seconds = ensure_dataset(out / DATASET_FOLDER, preset, seed, device, progress)
        # the cells are not part of it: each has its own run folder, so a run with fewer cells is reused later
        resume = _resumable(out, {"preset": preset, "seed": seed, "config": config.to_dict(),
                                  "holdout_every": holdout_every, "mapped_every": mapped_every})
        if not resume:  # the runs are mapped afresh: only the data set's time carries over
            stages.stages = {k: v for k, v in stages.stages.items() if k == "simulate"}
    resume = dist.broadcast_object(resume)  # after rank 0's data set is on disk
    if not main:
        from .dataset import TraverseDataset

        ds = TraverseDataset(out / DATASET_FOLDER)
    summary = run_ablation(ds.root, out, config, device, holdout_every, progress and main, cells, mapped_every,
                           resume=resume, stages=stages)
    if not main:
        return None
    figures = {}
    with stages.stage("figures"):
        for e in (e for e in summary["cells"] if e["available"]):
            run = load_run(e["run_dir"], device)
            figures[e["name"]] = run_figures(run, ds, out / FIGURES_FOLDER, prefix=f"{e['name']}_", title=e["name"])
    wall = time.perf_counter() - start
    with stages.stage("report"):
        report = write_report(out / REPORT_FILE, summary["cells"],
                              title=f"warpsplat demo: the '{preset}' lunar traverse",
                              intro=_intro(ds, preset, seed, device), figures=figures,
                              notes=_notes(ds, config, holdout_every, mapped_every, sim_seconds, wall, preset)
                              + [_launch_note(devices)])
    with open(report, "a") as f:
        if preset == "paper":
            f.write(f"\n## The seed paper's figures beside ours\n\n{paper_table(summary['cells'])}\n")
        f.write("\n## Wall time and peak memory of each stage\n\nSummed over the invocations that ran it "
                f"(a job cut off by a time limit resumes where it stopped); memory: this process's peak"
                f"{' (rank 0 of the launch: its own cells only)' if len(devices) > 1 else ''}.\n\n"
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


def ordinal(n: int) -> str:
    """1st, 2nd, 3rd, 4th, ..., 11th, 12th, 13th, 21st."""
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def _intro(ds, preset: str, seed: int, device: str) -> str:
    gt = ds.meta.get("gt_points", {})
    return (f"Synthetic traverse `{ds.root}`: preset `{preset}`, seed {seed}, {len(ds)} stereo frames at "
            f"{ds.width}x{ds.height}, {ds.meta.get('length_m', '?')} m long; ground truth: "
            f"{gt.get('count', 0):,} surface samples at {gt.get('spacing', float('nan')) * 100:g} cm spacing "
            f"within {gt.get('max_depth', '?')} m of the cameras. Mapped on `{device}`.")


def _notes(ds, config: MapperConfig, holdout_every: int, mapped_every: int, sim_seconds: float,
           wall: float, preset: str = "demo") -> list[str]:
    spacing = ds.meta.get("gt_points", {}).get("spacing", float("nan"))
    simulated = (f"of which {sim_seconds:.0f} s simulating the data set" if sim_seconds > 0
                 else "the data set was reused from an earlier run, not simulated again")
    which = ("The mapper's default settings (the paper preset, for a GPU)" if preset == "paper" else
             "Demo mapper settings, chosen to keep `warpsplat demo --preset demo` short on a 2-core CPU (measured "
             "times: the README)")
    caveat = ("" if preset == "paper" else " The 3DGS map is therefore barely optimised: its numbers show the "
              "pipeline, not the method's ceiling (the paper preset with the default settings is the job for a GPU).")
    notes = [
        f"{which}: voxel size {config.voxel_size:g} m (one Gaussian / point per new voxel), pixel "
        f"stride {config.pixel_stride} (every {ordinal(config.pixel_stride)} pixel in x and y back-projected), "
        f"{config.iterations_per_frame} optimiser iteration(s) per frame and {config.final_iterations} after "
        f"the traverse, {config.mode} mode; every {ordinal(holdout_every)} frame held out (not mapped) and "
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
                   help="demo: 320x240, 31 frames; tiny: 64x48, 5 frames (how long: the README); paper: the "
                        "120 m traverse at 1024x768 with 1 cm ground truth and the mapper's defaults, for one GPU "
                        "(benchmarks/paper_demo.sh); re-run the same command to resume a cut-off job")
    add_device_option(p)
    p.add_argument("--seed", type=int, default=0, help="world and noise seed of the simulation")
    p.add_argument("--depth", nargs="+", default=None, metavar="SOURCE",
                   help="map with these registered depth sources, e.g. gt sgbm bm raft (default: "
                        f"{' '.join(DEMO_DEPTH_SOURCES)}; paper: {' '.join(PAPER_DEPTH_SOURCES)})")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args) -> int:
    from ._warp import check_device, cpu_threads

    from .stages import terminate_as_exit

    device = check_device(args.device, "--device")
    terminate_as_exit()  # a time limit's SIGTERM keeps what was done (stage times, checkpoints)
    with dist.session(device) as device, cpu_threads(device):  # under torchrun: cuda:LOCAL_RANK each
        report = run_demo(args.out, args.preset, device, args.seed, args.depth, progress=not args.no_progress)
    if report is not None:
        print(f"report: {report}")
    return 0
