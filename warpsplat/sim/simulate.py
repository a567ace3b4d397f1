"""Simulate a traverse data set: build the world, render the stereo frames, write the ground truth.

``simulate("tiny", out_dir)`` writes the folder documented in docs/dataset.md and returns its path.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Optional, Union

import numpy as np
import torch
from tqdm import tqdm

from .. import __version__
from .._warp import check_device
from ..camera import intrinsics_from_fov
from ..constants import CLASS_COLORS, CLASS_NAMES
from ..dataset import read_json
from ..dataset import CONTACT_SHEET_FILE, FORMAT, GT_DEM_FILE, GT_POINTS_FILE, MAP_FILE, PRIOR_DEM_FILE, VERSION
from ..ply import read_ply, write_ply
from ..viz import contact_sheet
from . import preview
from .config import CameraConfig, RenderConfig, SimConfig, to_dict
from .groundtruth import GridSpec, cast_from_above, natural_dem, prior_dem, seen_surface
from .presets import preset
from .render import Renderer, SceneMesh
from .rng import check_seed, stream
from .traverse import build_traverse
from .writer import (META_FILE, PROGRESS_FILE, SequenceWriter, check_same_settings, is_complete, prepare_folder,
                     write_json)


def camera_matrix(cam: CameraConfig) -> np.ndarray:
    """K of the rig's cameras (square pixels, principal point at the image centre).  # [3, 3] float64"""
    return intrinsics_from_fov(cam.width, cam.height, cam.hfov_deg, dtype=torch.float64).numpy()


def resolve(config: Union[str, SimConfig]) -> SimConfig:
    if isinstance(config, str):
        return preset(config)
    if not isinstance(config, SimConfig):
        raise TypeError(f"preset_or_config must be a preset name or a SimConfig, got {type(config).__name__}")
    return config


def sensor_seeds(seed: int, n: int) -> np.ndarray:
    """Noise seeds of the left and right view of each frame.  # [n, 2]"""
    return stream(seed, "sensor").integers(0, 2**31 - 1, (n, 2))


def sequence_meta(kind: str, cam: CameraConfig, K: np.ndarray, render: RenderConfig, sun: np.ndarray,
                  seed: int, frame_rate: float) -> dict:
    """The meta.json fields every sequence folder has."""
    return {
        "format": FORMAT, "version": VERSION, "kind": kind, "generator": f"warpsplat {__version__}",
        "units": "metres, seconds, degrees", "world_frame": "x east, y north, z up",
        "camera_axes": "OpenCV: x right, y down, z forward; poses are camera-to-world of the left camera",
        "image": {"width": cam.width, "height": cam.height}, "K": K.tolist(), "baseline": cam.baseline,
        "right_camera": "the left camera moved +baseline along its own x axis (rectified pair)",
        "frame_rate": frame_rate,
        "depth": {"kind": "z-depth (along the optical axis) of the left camera", "units": "m", "no_hit": "inf"},
        "class_names": list(CLASS_NAMES), "class_colors": [list(c) for c in CLASS_COLORS],
        "sun": {"azimuth_deg": render.sun_azimuth_deg, "elevation_deg": render.sun_elevation_deg,
                "direction": [float(v) for v in sun], "azimuth_convention": "from north towards east"},
        "seed": int(seed),
    }


def render_sequence(renderer: Renderer, writer: SequenceWriter, left: np.ndarray, right: np.ndarray,
                    timestamps: np.ndarray, seeds: np.ndarray, progress: bool, desc: str,
                    keep: tuple = (), stop_after: Optional[int] = None) -> list:
    """Render and write every stereo frame (those the writer has already are read back, not rendered);
    returns (index, rgb, depth, labels) of the frames in ``keep``. ``stop_after``: raise
    :class:`Interrupted` after rendering that many frames (for tests: a killed job)."""
    kept, rendered = [], 0
    for i in tqdm(range(left.shape[0]), desc=desc, unit="frame", disable=not progress, leave=False):
        if i < writer.complete:
            writer.skip_frame(timestamps[i], left[i])
            if i in keep:
                kept.append((i, *_read_back(writer.root, i, (renderer.width, renderer.height))))
            continue
        if stop_after is not None and rendered >= stop_after:
            raise Interrupted(f"stopped after {rendered} frames (stop_after)")
        rendered += 1
        out = renderer.render(np.stack([left[i], right[i]]), seeds[i])
        writer.write_frame(timestamps[i], left[i], out.rgb[0], out.rgb[1], out.depth[0], out.labels[0])
        if i in keep:
            kept.append((i, out.rgb[0], out.depth[0], out.labels[0]))
    return kept


class Interrupted(RuntimeError):
    """A simulation stopped on purpose part way (``stop_after``), as a killed one would."""


def _read_back(root: Path, i: int, size: tuple) -> tuple:
    """rgb, depth, labels of a frame already written; ``size`` (W, H).  # [H, W, 3] uint8, [H, W] float32, [H, W] uint8"""
    from ..dataset import frame_file, read_array, read_image

    return (read_image(root / frame_file("left", i), 3, size),
            read_array(root / frame_file("depth", i), (size[1], size[0]), "depth"),
            read_image(root / frame_file("labels", i), 1, size))


def sheet_indices(n: int, count: int = preview.SHEET_FRAMES) -> tuple:
    return tuple(sorted({int(round(v)) for v in np.linspace(0, n - 1, min(count, n))}))


def simulate(preset_or_config: Union[str, SimConfig] = "tiny", out_dir="runs/sim", seed: int = 0,
             progress: bool = True, device: str = None, overwrite: bool = False, resume: bool = False,
             stop_after: Optional[int] = None) -> Path:
    """Simulate a traverse into ``out_dir`` and return its path (see docs/dataset.md for the layout).
    ``resume`` goes on with an interrupted simulation of the same settings in ``out_dir``: the frames
    it wrote and its ground truth are kept (the result equals an uninterrupted run). ``stop_after``:
    raise :class:`Interrupted` after rendering that many frames (for tests)."""
    cfg = resolve(preset_or_config)
    seed = check_seed(seed)
    device = None if device is None else check_device(device, "device")  # before the folder is made
    root = Path(out_dir)
    settings = json.loads(json.dumps({"preset": cfg.name, "seed": int(seed), "config": to_dict(cfg)}))
    resuming = resume and (root / PROGRESS_FILE).is_file()
    if resume and is_complete(root):
        meta = read_json(root / META_FILE)
        check_same_settings(root, {k: meta.get(k) for k in settings}, settings, "a traverse",
                            meta.get("format") == FORMAT)
        return root  # complete already
    if resuming:
        check_same_settings(root, read_json(root / PROGRESS_FILE).get("settings", {}), settings,
                            "an interrupted traverse")
    else:
        root = prepare_folder(out_dir, overwrite, resume, "traverse")
        write_json(root / PROGRESS_FILE, {"settings": settings, "ground_truth": False})
    world, plan, left, right = build_traverse(cfg, seed)
    scene = SceneMesh(world.part, device)
    cam, gt = cfg.camera, cfg.ground_truth
    K = camera_matrix(cam)
    renderer = Renderer(scene, K, cam.width, cam.height, cfg.render)
    writer = SequenceWriter(root, resume=resuming)
    n = left.shape[0]
    rows = render_sequence(renderer, writer, left, right, plan.path.timestamps, sensor_seeds(seed, n), progress,
                           f"render {cfg.name}", sheet_indices(n), stop_after)
    xmin, ymin, xmax, ymax = world.bounds
    cams = left[:, :2, 3]
    area = (max(xmin, cams[:, 0].min() - gt.max_depth), max(ymin, cams[:, 1].min() - gt.max_depth),
            min(xmax, cams[:, 0].max() + gt.max_depth), min(ymax, cams[:, 1].max() + gt.max_depth))
    dem_grid = GridSpec.covering(*area, gt.dem_spacing)
    prior_grid = GridSpec.covering(*area, gt.prior_spacing)
    if not read_json(root / PROGRESS_FILE).get("ground_truth"):
        write_ground_truth(root, scene, left, K, cfg, dem_grid, prior_grid, seed, progress)
        write_json(root / PROGRESS_FILE, {"settings": settings, "ground_truth": True})
    classes = read_ply(root / GT_POINTS_FILE)["label"]

    meta = sequence_meta("traverse", cam, K, cfg.render, renderer.sun, seed, cfg.traverse.frame_rate)
    meta.update({
        "preset": cfg.name, "length_m": cfg.traverse.length, "mapping_max_depth": gt.max_depth,
        "gt_points": {"file": GT_POINTS_FILE, "count": int(classes.shape[0]), "spacing": gt.point_spacing,
                      "max_depth": gt.max_depth, "columns": ["x", "y", "z", "label"],
                      "cameras": "left", "counts_per_class": np.bincount(classes, minlength=len(CLASS_NAMES)).tolist()},
        "gt_dem": dem_grid.as_meta(GT_DEM_FILE, surface="natural (terrain and rocks), from straight above",
                                   no_data="NaN"),
        "prior_dem": prior_grid.as_meta(PRIOR_DEM_FILE, noise_std=gt.prior_noise,
                                        surface="natural, block mean over each cell centred on its sample"),
        "objects": [{"kind": p.kind, "position": [float(v) for v in p.position], "yaw_deg": math.degrees(p.yaw)}
                    for p in world.placements],
        "world": world.summary(), "lod": {"spacings": list(world.tiles.spacings),
                                         "radii_from_path": list(cfg.world.terrain.lod_radii)},
        "config": to_dict(cfg),
    })
    contact_sheet(root / CONTACT_SHEET_FILE, [(f"frame {i}", *r) for i, *r in rows],
                  f"warpsplat traverse '{cfg.name}' (seed {seed}): {n} frames, {cam.width}x{cam.height}",
                  gt.max_depth)
    write_map(root / MAP_FILE, scene, world.bounds, renderer.sun, [("traverse", left[:, :2, 3])],
              f"'{cfg.name}' world, seed {seed}", area)
    writer.finish(meta)  # meta.json last: the data set is complete
    (root / PROGRESS_FILE).unlink()
    return root


def write_ground_truth(root: Path, scene: SceneMesh, left: np.ndarray, K: np.ndarray, cfg: SimConfig,
                       dem_grid: GridSpec, prior_grid: GridSpec, seed: int, progress: bool) -> None:
    """The scene-level ground truth: seen surface samples, the natural DEM and the prior DEM."""
    cam, gt = cfg.camera, cfg.ground_truth
    with tqdm(desc="ground truth", unit="sample", unit_scale=True, disable=not progress, leave=False) as bar:
        points, classes = seen_surface(scene, left, K, cam.width, cam.height, gt.point_spacing, gt.max_depth,
                                       gt.chunk_points, bar)
    write_ply(root / GT_POINTS_FILE, {"x": points[:, 0], "y": points[:, 1], "z": points[:, 2], "label": classes})
    np.save(root / GT_DEM_FILE, natural_dem(scene, dem_grid))
    np.save(root / PRIOR_DEM_FILE, prior_dem(scene, prior_grid, gt.prior_noise, stream(seed, "prior")))


def write_map(path: Path, scene: SceneMesh, bounds: tuple, sun: np.ndarray, trajectories: list, title: str,
              box=None) -> Path:
    """The top-down map of a world with its camera paths."""
    xmin, ymin, xmax, ymax = bounds
    grid = GridSpec.covering(xmin, ymin, xmax, ymax, max(xmax - xmin, ymax - ymin) / preview.MAP_MAX_PIXELS)
    height, label, normal = cast_from_above(scene, grid)
    extent = (grid.x0, grid.x0 + grid.spacing * (grid.shape[1] - 1), grid.y0, grid.y0 + grid.spacing * (grid.shape[0] - 1))
    return preview.top_down_map(path, preview.hillshade(height, label, normal, sun), extent, trajectories, title, box)
