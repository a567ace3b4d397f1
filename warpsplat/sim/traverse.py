"""Plan a traverse: the rover's path, the objects beside it, the world around it, the rig's poses."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import SimConfig
from .objects import Placement
from .trajectory import Path2D, rig_poses, traverse_path
from .world import World, build_world, check_clearance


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
    """The world of a traverse and its left and right camera-to-world poses ``[N, 4, 4]`` each."""
    plan = plan_traverse(cfg)
    world = build_world(cfg.world, seed, plan.path.xy, plan.placements, plan.path.xy)
    target = plan.lander_xy if cfg.world.objects.lander else None
    left, right = rig_poses(world.heightfield, plan.path, cfg.camera, cfg.traverse, target)
    return world, plan, left, right
