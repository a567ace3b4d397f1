"""The spirals data set: cameras spiralling in around a rover, a lander or an astronaut (in turn),
each scene with its own world, sun and lights, split by scene into train / val / test.

Layout: ``meta.json`` (format ``warpsplat-spirals``, the scene folders of each split) and one
sequence folder per scene, ``<split>/scene_NNN/``, as :class:`warpsplat.dataset.TraverseDataset`
reads them (frames only: no scene-level ground truth).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Union

import numpy as np
from scipy.spatial import cKDTree
from tqdm import tqdm

from .._warp import check_device
from ..dataset import CONTACT_SHEET_FILE, META_FILE, SPIRALS_FORMAT, SPLITS, VERSION
from ..dataset import read_json as read_json_file
from ..viz import contact_sheet
from . import preview
from .config import SpiralsConfig, to_dict
from .objects import Placement
from .presets import spirals_preset
from .render import Renderer, SceneMesh
from .rng import check_seed, stream
from .simulate import camera_matrix, render_sequence, sensor_seeds, sequence_meta
from .trajectory import right_from_left, spiral_poses, spiral_xy
from .world import build_world
from .writer import SequenceWriter, check_same_settings, is_complete, prepare_folder, write_json

TARGETS = ("rover", "lander", "astronaut")
TARGET_HEIGHT = {"rover": 0.8, "lander": 2.2, "astronaut": 1.0}  # m above the ground, the point looked at
PLACEMENT_TRIES = 50
CAMERA_CLEARANCE = 1.0  # m between a camera position and an object's footprint
PROGRESS_FILE = "spirals_progress.json"  # settings of a spirals set being written (removed when complete)


def _others(target: str, xy: np.ndarray, rng: np.random.Generator, distance: tuple) -> list:
    """The two other objects at random spots ``distance`` (lo, hi) m from the target, clear of the cameras
    and of each other (skipped if none)."""
    placed = [Placement(target, (0.0, 0.0, 0.0), rng.uniform(0, 2 * np.pi))]
    cams = cKDTree(xy)
    for kind in (k for k in TARGETS if k != target):
        for _ in range(PLACEMENT_TRIES):
            r, a = rng.uniform(*distance), rng.uniform(0, 2 * np.pi)
            p = Placement(kind, (r * np.cos(a), r * np.sin(a), 0.0), rng.uniform(0, 2 * np.pi))
            clear_of_cams = cams.query(np.asarray(p.position[:2]))[0] > p.footprint + CAMERA_CLEARANCE
            clear_of_objects = all(np.hypot(p.position[0] - q.position[0], p.position[1] - q.position[1])
                                   > p.footprint + q.footprint + 0.5 for q in placed)
            if clear_of_cams and clear_of_objects:
                placed.append(p)
                break
    return placed


def _scene_render(cfg: SpiralsConfig, rng: np.random.Generator):
    """This scene's lighting: random sun azimuth and elevation, rover lights on by chance."""
    lit = rng.random() < cfg.light_probability
    return dataclasses.replace(cfg.render, sun_azimuth_deg=float(rng.uniform(0.0, 360.0)),
                               sun_elevation_deg=float(rng.uniform(*cfg.sun_elevation)),
                               rover_light=cfg.light_power if lit else 0.0)


@dataclasses.dataclass
class ScenePlan:
    """Everything about one scene but its pixels: world, camera poses, lighting."""

    split: str
    target: str
    scene_seed: int
    world: object
    left: np.ndarray  # [N, 4, 4] camera-to-world of the left camera
    right: np.ndarray
    render: object


def plan_scene(cfg: SpiralsConfig, seed: int, s: int, split: str) -> ScenePlan:
    """Scene ``s`` of the data set ``(cfg, seed)``: a function of those alone, so any process can build it."""
    rng = stream(seed, "spiral-scene", s)
    target = TARGETS[s % len(TARGETS)]
    xy = spiral_xy((0.0, 0.0), cfg.frames_per_scene, cfg.radius, cfg.turns, rng)
    placements = _others(target, xy, rng, cfg.other_distance)
    scene_seed = int(rng.integers(0, 2**31 - 1))
    world = build_world(cfg.world, scene_seed, np.concatenate([xy, [[0.0, 0.0]]]), placements, xy)
    aim = world.placements[0].position  # the target, now on the ground
    left = spiral_poses(world.heightfield, xy, np.array(aim) + [0, 0, TARGET_HEIGHT[target]],
                        cfg.camera_height, rng)
    right = right_from_left(left, cfg.camera.baseline)
    return ScenePlan(split, target, scene_seed, world, left, right, _scene_render(cfg, rng))


def scene_folder(split: str, s: int) -> str:
    return f"{split}/scene_{s:03d}"


def simulate_scene(cfg: SpiralsConfig, seed: int, s: int, split: str, root: Path, device, progress: bool) -> list:
    """Build, render and write scene ``s`` into ``root``; returns its contact-sheet rows. A scene
    folder whose ``meta.json`` exists (written last) is complete and is only read back."""
    folder = scene_folder(split, s)
    n = cfg.frames_per_scene
    if (root / folder / META_FILE).is_file():
        from ..dataset import TraverseDataset

        seq = TraverseDataset(root / folder)
        f = seq[n // 2]
        return [(f"{folder} ({seq.meta['target']})", f.rgb.numpy(), f.depth.numpy(), f.labels.numpy())]
    plan = plan_scene(cfg, seed, s, split)
    cam = cfg.camera
    K = camera_matrix(cam)
    renderer = Renderer(SceneMesh(plan.world.part, device), K, cam.width, cam.height, plan.render)
    writer = SequenceWriter(root / folder)
    n = plan.left.shape[0]
    kept = render_sequence(renderer, writer, plan.left, plan.right, np.arange(n, dtype=np.float64),
                           sensor_seeds(plan.scene_seed, n), progress, folder, (n // 2,))
    meta = sequence_meta("spirals-scene", cam, K, plan.render, renderer.sun, plan.scene_seed, 1.0)
    meta.update({"split": split, "target": plan.target, "scene": s,
                 "objects": [{"kind": p.kind, "position": [float(v) for v in p.position]}
                             for p in plan.world.placements], "world": plan.world.summary()})
    writer.finish(meta)
    return [(f"{folder} ({plan.target})", *r[1:]) for r in kept]


def _scene_rows(cfg: SpiralsConfig, seed: int, order: list, root: Path, device, progress: bool, workers: int):
    """Every scene's contact-sheet rows, in order; with ``workers > 1`` the scenes are simulated in that
    many processes (spawned: the parent may hold a CUDA context; each renders on ``device``)."""
    if workers <= 1:
        for s, split in enumerate(order):
            yield simulate_scene(cfg, seed, s, split, root, device, progress)
        return
    from ..workers import in_workers

    yield from in_workers(simulate_scene, [(cfg, seed, s, split, root, device, False) for s, split in enumerate(order)],
                          workers)


def simulate_spirals(preset_or_config: Union[str, SpiralsConfig] = "tiny", out_dir="runs/spirals", seed: int = 0,
                     progress: bool = True, device: str = None, overwrite: bool = False, workers: int = 1,
                     resume: bool = False) -> Path:
    """Simulate the spirals data set into ``out_dir`` and return its path. ``workers`` processes
    simulate scenes side by side (world, rendering, files); the data set is the same for any number.
    ``resume`` goes on with an interrupted run into the same folder (complete scenes are kept)."""
    cfg = spirals_preset(preset_or_config) if isinstance(preset_or_config, str) else preset_or_config
    if not isinstance(cfg, SpiralsConfig):
        raise TypeError(f"preset_or_config must be a preset name or a SpiralsConfig, got {type(cfg).__name__}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an int >= 1, got {workers!r}")
    seed = check_seed(seed)
    device = None if device is None else check_device(device, "device")  # before the folder is made
    root = Path(out_dir)
    settings = json.loads(json.dumps({"preset": cfg.name, "seed": int(seed), "config": to_dict(cfg)}))
    if resume and is_complete(root, PROGRESS_FILE):
        meta = read_json_file(root / META_FILE)
        check_same_settings(root, json.loads(json.dumps({k: meta.get(k) for k in settings})), settings,
                            "a spirals set", meta.get("format") == SPIRALS_FORMAT)
        return root  # complete already
    if resume and (root / PROGRESS_FILE).is_file():
        check_same_settings(root, read_json_file(root / PROGRESS_FILE), settings, "an interrupted spirals set")
    else:
        root = prepare_folder(out_dir, overwrite, resume, "spirals")
        write_json(root / PROGRESS_FILE, settings)
    splits = {name: [] for name in SPLITS}
    order = [split for split, count in zip(SPLITS, cfg.scenes) for _ in range(count)]
    rows = []
    scenes = _scene_rows(cfg, seed, order, root, device, progress, workers)
    for s, scene_rows in enumerate(tqdm(scenes, total=len(order), desc="spirals", unit="scene", disable=not progress)):
        rows += scene_rows
        splits[order[s]].append(scene_folder(order[s], s))
    write_json(root / META_FILE, {"format": SPIRALS_FORMAT, "version": VERSION, "seed": int(seed),
                                  "preset": cfg.name, "splits": splits, "targets": list(TARGETS),
                                  "config": to_dict(cfg)})
    (root / PROGRESS_FILE).unlink()
    contact_sheet(root / CONTACT_SHEET_FILE, rows[:preview.SHEET_FRAMES],
                  f"warpsplat spirals '{cfg.name}' (seed {seed}): {len(order)} scenes")
    return root
