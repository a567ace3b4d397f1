"""Camera trajectories: the rover's traverse (with its stereo rig on the mast) and spirals around a target.

The traverse starts at the origin heading east. Its curvature is 0 on the approach, 1/R on the arc
and 0 on the departure, smoothed by a Gaussian of ``curvature_smoothing`` metres; heading is the
curvature's closed-form integral, position its numerical one. The rover sits on the terrain (pitch
and roll from the heights under its wheels), the mast pans towards the lander when near it, and
the cameras tilt down by ``pitch_deg``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.special import ndtr

from ..camera import look_at
from .config import CameraConfig, TraverseConfig
from .terrain import HeightField

PATH_STEP = 0.01  # m, integration step of the traverse's position


@dataclass
class Path2D:
    xy: np.ndarray  # [N, 2] rover ground positions (m)
    heading: np.ndarray  # [N] radians from east, counter-clockwise
    timestamps: np.ndarray  # [N] s


def _ramp_integral(x: np.ndarray, sigma: float) -> np.ndarray:
    """Integral of the Gaussian-smoothed unit step: x Phi(x / s) + s phi(x / s)."""
    if sigma <= 0:
        return np.maximum(x, 0.0)
    z = x / sigma
    return x * ndtr(z) + sigma * np.exp(-0.5 * z * z) / np.sqrt(2.0 * np.pi)


def _heading(s: np.ndarray, cfg: TraverseConfig) -> np.ndarray:
    a = cfg.approach
    b = a + cfg.orbit_radius * np.radians(cfg.orbit_angle_deg)
    sig = cfg.curvature_smoothing
    phi = (_ramp_integral(s - a, sig) - _ramp_integral(s - b, sig)) / cfg.orbit_radius
    start = (_ramp_integral(np.array(-a), sig) - _ramp_integral(np.array(-b), sig)) / cfg.orbit_radius
    return phi - start


def traverse_path(cfg: TraverseConfig) -> tuple[Path2D, np.ndarray]:
    """The rover's positions at each frame, and the lander's position (xy) at the arc's centre."""
    arc_mid = cfg.approach + 0.5 * cfg.orbit_radius * np.radians(cfg.orbit_angle_deg)
    total = max(cfg.length, arc_mid) + 1.0
    s = np.arange(0.0, total + PATH_STEP, PATH_STEP)
    phi = _heading(s, cfg)
    steps = 0.5 * (np.stack([np.cos(phi), np.sin(phi)], -1)[1:] + np.stack([np.cos(phi), np.sin(phi)], -1)[:-1])
    xy = np.concatenate([np.zeros((1, 2)), np.cumsum(steps * PATH_STEP, axis=0)])
    n = cfg.num_frames
    s_frames = np.arange(n) * (cfg.speed / cfg.frame_rate)
    frames = np.stack([np.interp(s_frames, s, xy[:, 0]), np.interp(s_frames, s, xy[:, 1])], -1)
    mid = np.array([np.interp(arc_mid, s, xy[:, 0]), np.interp(arc_mid, s, xy[:, 1])])
    phi_mid = float(np.interp(arc_mid, s, phi))
    lander = mid + cfg.orbit_radius * np.array([-np.sin(phi_mid), np.cos(phi_mid)])
    return Path2D(frames, _heading(s_frames, cfg), np.arange(n) / cfg.frame_rate), lander


def _smoothstep(lo: float, hi: float, x: np.ndarray) -> np.ndarray:
    if hi <= lo:
        return (x >= hi).astype(np.float64)
    t = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _wrap(angle: np.ndarray) -> np.ndarray:
    return np.arctan2(np.sin(angle), np.cos(angle))


def rover_frames(hf: HeightField, path: Path2D, wheelbase: float, track: float):
    """Rover centre (on the terrain) and its forward, left, up axes.  # -> [N, 3] x4"""
    f = np.stack([np.cos(path.heading), np.sin(path.heading), np.zeros_like(path.heading)], -1)
    left = np.stack([-f[:, 1], f[:, 0], np.zeros_like(path.heading)], -1)
    xy = path.xy
    hf_front = hf.height(*(xy + 0.5 * wheelbase * f[:, :2]).T)
    hf_back = hf.height(*(xy - 0.5 * wheelbase * f[:, :2]).T)
    hf_left = hf.height(*(xy + 0.5 * track * left[:, :2]).T)
    hf_right = hf.height(*(xy - 0.5 * track * left[:, :2]).T)
    F = f * wheelbase
    F[:, 2] = hf_front - hf_back
    L = left * track
    L[:, 2] = hf_left - hf_right
    up = np.cross(F, L)
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    F /= np.linalg.norm(F, axis=1, keepdims=True)
    L = np.cross(up, F)
    centre = np.concatenate([xy, (0.25 * (hf_front + hf_back + hf_left + hf_right))[:, None]], -1)
    return centre, F, L, up


def rig_poses(hf: HeightField, path: Path2D, cam: CameraConfig, trav: TraverseConfig, target_xy=None):
    """Camera-to-world poses of the left and right cameras at every frame.  # -> [N, 4, 4], [N, 4, 4]"""
    centre, F, L, up = rover_frames(hf, path, trav.wheelbase, trav.track)
    pan = np.zeros(len(path.heading))
    if target_xy is not None and cam.max_pan_deg > 0:
        delta = np.asarray(target_xy)[None] - path.xy
        bearing = np.arctan2(delta[:, 1], delta[:, 0])
        weight = 1.0 - _smoothstep(*cam.pan_range, np.linalg.norm(delta, axis=1))
        limit = np.radians(cam.max_pan_deg)
        pan = np.clip(_wrap(bearing - path.heading), -limit, limit) * weight
    c, s = np.cos(pan)[:, None], np.sin(pan)[:, None]
    F, L = c * F + s * L, -s * F + c * L
    beta = np.radians(cam.pitch_deg)
    forward = np.cos(beta) * F - np.sin(beta) * up
    right = -L
    down = np.cross(forward, right)
    mast = centre + cam.mast_height * up
    poses = []
    for side in (-0.5, 0.5):
        T = np.tile(np.eye(4), (len(pan), 1, 1))
        T[:, :3, 0], T[:, :3, 1], T[:, :3, 2] = right, down, forward
        T[:, :3, 3] = mast + side * cam.baseline * right
        poses.append(T)
    return poses[0], poses[1]


def right_from_left(c2w_left: np.ndarray, baseline: float) -> np.ndarray:
    """The rectified right camera: the left one moved ``baseline`` along its own x axis.  # [N, 4, 4]"""
    out = np.array(c2w_left, dtype=np.float64, copy=True)
    out[:, :3, 3] += baseline * out[:, :3, 0]
    return out


def spiral_xy(target_xy, n: int, radius: tuple, turns: float, rng: np.random.Generator) -> np.ndarray:
    """Ground positions spiralling in around ``target_xy``: the distance falls from radius[0] to
    radius[1] over ``turns`` revolutions, starting at a random angle.  # [n, 2]"""
    t = np.linspace(0.0, 1.0, n)
    angle = rng.uniform(0, 2 * np.pi) + 2 * np.pi * turns * t
    r = radius[0] + (radius[1] - radius[0]) * t
    return np.asarray(target_xy, dtype=np.float64)[None] + r[:, None] * np.stack([np.cos(angle), np.sin(angle)], -1)


def spiral_poses(hf: HeightField, xy: np.ndarray, target: np.ndarray, camera_height: tuple,
                 rng: np.random.Generator) -> np.ndarray:
    """Left-camera poses at ``xy [n, 2]`` looking at ``target`` (x, y, z), the gaze jittered by up to
    0.5 m; the height above the terrain oscillates over the ``camera_height`` interval.  # [n, 4, 4]"""
    n = xy.shape[0]
    t = np.linspace(0.0, 1.0, n)
    wave = 0.5 - 0.5 * np.cos(2 * np.pi * (rng.uniform(1.0, 2.5) * t + rng.uniform()))
    z = hf.height(xy[:, 0], xy[:, 1]) + camera_height[0] + (camera_height[1] - camera_height[0]) * wave
    aim = np.asarray(target, dtype=np.float64)[None] + rng.uniform(-0.5, 0.5, (n, 3))
    eyes = np.concatenate([xy, z[:, None]], -1)
    return np.stack([look_at(e, a, dtype=torch.float64).numpy() for e, a in zip(eyes, aim)])
