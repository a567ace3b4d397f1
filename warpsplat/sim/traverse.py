"""Plan a traverse: the rover's path, the objects beside it, the world around it, the rig's poses."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch

from ..camera import intrinsics_from_fov
from .config import SimConfig
from .objects import Placement
from .tiles import tiles_in_view
from .trajectory import Path2D, rig_poses, traverse_path
from .world import World, check_clearance, mesh_world, plan_world


@dataclass
class TraversePlan:
    path: Path2D
    lander_xy: np.ndarray  # [2]
    placements: list  # [Placement], z not yet on the ground


def plan_traverse(cfg: SimConfig) -> TraversePlan:
    """The path, and the lander at the arc's centre with the rover and astronaut in front of it (on the
    side facing the path's start, at ``ObjectsConfig`` offsets)."""
    path, lander = traverse_path(cfg.traverse)
    obj = cfg.world.objects
    towards_start = -lander / max(np.linalg.norm(lander), 1e-9)  # the path starts at the origin
    left = np.array([towards_start[1], -towards_start[0]])  # left, seen from the start looking at the lander
    facing = float(np.arctan2(towards_start[1], towards_start[0]))
    placements = []
    if obj.lander:
        placements.append(Placement("lander", (lander[0], lander[1], 0.0), facing))
    for kind, enabled, (along, side), turn in (("rover", obj.rover, obj.rover_offset, 0.5),
                                              ("astronaut", obj.astronaut, obj.astronaut_offset, 0.0)):
        if enabled:
            xy = lander + along * towards_start + side * left
            placements.append(Placement(kind, (xy[0], xy[1], 0.0), facing + turn))
    check_clearance(placements, path.xy, obj.clearance)
    return TraversePlan(path, lander, placements)


def build_traverse(cfg: SimConfig, seed: int) -> tuple[World, TraversePlan, np.ndarray, np.ndarray]:
    """The world of a traverse and its left and right camera-to-world poses ``[N, 4, 4]`` each.

    With ``cfg.slice_frames`` n > 0, the first n frames only (``plan.path`` cut alike), in the whole
    traverse's world meshed as a crop: the tiles those cameras see within the ground truth's depth
    are the whole world's, the others coarse and without rocks (memory grows with the slice)."""
    plan = plan_traverse(cfg)
    layout = plan_world(cfg.world, seed, plan.path.xy, plan.placements, plan.path.xy)
    target = plan.lander_xy if cfg.world.objects.lander else None
    left, right = rig_poses(layout.heightfield, plan.path, cfg.camera, cfg.traverse, target)
    detail = None
    n = cfg.slice_frames
    if n:
        left, right = left[:n], right[:n]
        p = plan.path
        plan = dataclasses.replace(plan, path=Path2D(p.xy[:n], p.heading[:n], p.timestamps[:n]))
        cam = cfg.camera
        K = intrinsics_from_fov(cam.width, cam.height, cam.hfov_deg, dtype=torch.float64).numpy()
        detail = tiles_in_view(layout.tiles, np.concatenate([left, right]), K, cam.width, cam.height,
                               cfg.ground_truth.max_depth)
    return mesh_world(layout, cfg.world, seed, detail), plan, left, right
