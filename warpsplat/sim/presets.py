"""Named configurations: ``tiny`` (seconds on a CPU, for tests), ``demo`` (the README's job on a
2-core CPU), ``paper`` (the seed paper's 120 m traverse at 1024x768, for a GPU), ``paper-slice`` (the
paper traverse's first ``PAPER_SLICE_FRAMES`` frames in its world, cropped to what they see: a CPU job)
``tiny-slice`` (the same cut of ``tiny``, for tests) and ``long`` (issue 31: ten times the paper's
traverse, 1200 m, out 600 m and back round the lander on a track 20 m beside the way out, one frame
every 2 m at 64x48 on coarse terrain and ground truth: a CPU job for
``benchmarks/bench_long_traverse.py``, whose map cost must stay flat as the map grows)."""

from __future__ import annotations

import dataclasses

from ..constants import LONG_TRAVERSE_LENGTH, PAPER_SLICE_FRAMES, TINY_SLICE_FRAMES
from .config import (CameraConfig, GroundTruthConfig, ObjectsConfig, RenderConfig, RockConfig, SimConfig,
                     SpiralsConfig, TerrainConfig, TraverseConfig, WorldConfig)

PRESET_NAMES = ("tiny", "demo", "paper", "paper-slice", "tiny-slice", "long")
SLICES = {"paper-slice": ("paper", PAPER_SLICE_FRAMES), "tiny-slice": ("tiny", TINY_SLICE_FRAMES)}  # of, frames


def _world(name: str) -> WorldConfig:
    if name == "tiny":
        terrain = TerrainConfig(tile_size=3.2, lod_spacings=(0.05, 0.2, 0.8), lod_radii=(4.0, 10.0), margin=14.0,
                                crater_min_diameter=0.4, crater_max_diameter=8.0)
        return WorldConfig(terrain, RockConfig(min_diameter=0.08), ObjectsConfig())
    if name == "demo":
        terrain = TerrainConfig(tile_size=3.84, lod_spacings=(0.03, 0.12, 0.48), lod_radii=(5.0, 14.0),
                                margin=30.0, crater_min_diameter=0.3, crater_max_diameter=12.0)
        return WorldConfig(terrain, RockConfig(min_diameter=0.05), ObjectsConfig())
    if name == "long":
        terrain = TerrainConfig(tile_size=6.4, lod_spacings=(0.1, 0.4, 1.6), lod_radii=(6.0, 24.0), margin=24.0,
                                crater_min_diameter=0.8, crater_max_diameter=12.0)
        return WorldConfig(terrain, RockConfig(min_diameter=0.2), ObjectsConfig())
    return WorldConfig(TerrainConfig(tile_size=2.56))


def _check(name: str) -> None:
    if name not in PRESET_NAMES:
        raise ValueError(f"preset must be one of {', '.join(PRESET_NAMES)}, got {name!r}")


# the CPU presets' camera, traverse and ground-truth grids (paper: the dataclass defaults)
_TRAVERSE_PRESETS = {
    "tiny": dict(camera=dict(width=64, height=48, max_pan_deg=90.0),
                 traverse=dict(length=2.0, speed=0.5, approach=2.0, orbit_radius=8.0, orbit_angle_deg=0.0),
                 ground_truth=dict(point_spacing=0.05, dem_spacing=0.1, prior_spacing=1.0)),
    "demo": dict(camera=dict(width=320, height=240, max_pan_deg=75.0),
                 traverse=dict(length=15.0, speed=0.5, approach=5.0, orbit_radius=7.0, orbit_angle_deg=90.0),
                 ground_truth=dict(point_spacing=0.04, dem_spacing=0.1, prior_spacing=2.0)),
    "long": dict(camera=dict(width=64, height=48, max_pan_deg=30.0),
                 traverse=dict(length=LONG_TRAVERSE_LENGTH, speed=2.0, approach=LONG_TRAVERSE_LENGTH / 2,
                               orbit_radius=10.0, orbit_angle_deg=180.0),
                 ground_truth=dict(point_spacing=0.25, dem_spacing=0.5, prior_spacing=4.0)),
}


def preset(name: str) -> SimConfig:
    """A fresh traverse configuration for a named preset."""
    _check(name)
    if name in SLICES:
        whole, frames = SLICES[name]
        return dataclasses.replace(preset(whole), slice_frames=frames, name=name)
    if name not in _TRAVERSE_PRESETS:
        return SimConfig(world=_world(name), name=name)
    p = _TRAVERSE_PRESETS[name]
    return SimConfig(world=_world(name), camera=CameraConfig(**p["camera"]), traverse=TraverseConfig(**p["traverse"]),
                     ground_truth=GroundTruthConfig(**p["ground_truth"]), name=name)


def spirals_preset(name: str) -> SpiralsConfig:
    """A fresh spirals configuration for a named preset (a slice's: its whole traverse's)."""
    _check(name)
    if name == "long":
        raise ValueError("preset long is a traverse only (a spirals set of its size is the paper's: --preset paper)")
    name = SLICES.get(name, (name,))[0]
    if name == "tiny":
        return SpiralsConfig(world=_world(name), camera=CameraConfig(width=64, height=48), scenes=(2, 1, 1),
                             frames_per_scene=3, name=name)
    if name == "demo":
        return SpiralsConfig(world=_world(name), camera=CameraConfig(width=320, height=240), scenes=(6, 2, 2),
                             frames_per_scene=12, name=name)
    return SpiralsConfig(world=_world(name), scenes=(48, 8, 8), frames_per_scene=30, render=RenderConfig(), name=name)
