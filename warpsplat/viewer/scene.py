"""What the viewer shows, as plain numpy: the splats of a map (from a 3DGS PLY, a run folder or a live
mapper), their colourings, the camera path, the keyframes and the optional point layers.

Loading never starts a server, so a bad or missing file fails here with a message naming it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
import torch

from ..constants import CLASS_COLORS, NUM_CLASSES, VIEWER_GT_POINTS
from ..mapfile import EMPTY_MAP, resolve_map
from ..mapping.gaussian_map import read_map_ply
from ..ply import read_ply
from ..reference import quat_to_rotmat

COLOR_MODES = ("rgb", "class", "height", "depth")
FRAME_COLUMN = "frame"  # insertion frame index of each Gaussian (warpsplat's runs write it)


@dataclass
class Splats:
    """Gaussians ready for the browser: ``centers [N, 3]``, ``covariances [N, 3, 3]``, ``rgb [N, 3]`` in
    [0, 1], ``opacity [N]``, ``labels [N]`` class ids (-1: none), ``frames [N]`` insertion frame (-1: unknown)."""

    centers: np.ndarray
    covariances: np.ndarray
    rgb: np.ndarray
    opacity: np.ndarray
    labels: np.ndarray
    frames: np.ndarray
    raw: Optional[dict] = None  # means, quats, log_scales, opacity_logits, colors (for warpsplat's renderer)

    def __len__(self) -> int:
        return len(self.centers)

    def colors(self, mode: str, eye: Optional[np.ndarray] = None) -> np.ndarray:
        """Colours ``[N, 3]`` in [0, 1] for a colouring of ``COLOR_MODES`` ("depth": distance from the
        point ``eye [3]``, turbo from near to the 98th percentile)."""
        if mode == "rgb":
            return self.rgb
        if mode == "class":
            palette = np.asarray(CLASS_COLORS + ((255, 0, 255),), dtype=np.float32) / 255.0
            return palette[np.where(self.labels >= 0, np.clip(self.labels, 0, len(CLASS_COLORS) - 1), -1)]
        if mode in ("height", "depth"):
            import matplotlib

            if mode == "height":
                v = self.centers[:, 2]
            else:
                v = np.linalg.norm(self.centers - (np.zeros(3) if eye is None else np.asarray(eye)), axis=1)
            lo, hi = np.percentile(v, [2, 98]) if len(v) else (0.0, 1.0)
            return matplotlib.colormaps["turbo"](np.clip((v - lo) / max(hi - lo, 1e-9), 0, 1))[:, :3].astype(np.float32)
        raise ValueError(f"mode must be one of {COLOR_MODES}, got {mode!r}")

    def subset(self, keep: np.ndarray) -> "Splats":
        raw = None if self.raw is None else {k: v[keep] for k, v in self.raw.items()}
        return Splats(*(getattr(self, f)[keep] for f in ("centers", "covariances", "rgb", "opacity", "labels", "frames")),
                      raw=raw)


def splats_from_arrays(means, quats, log_scales, opacity_logits, rgb, labels=None, frames=None) -> Splats:
    """Splats from the map's parametrisation (numpy or torch; ``rgb`` in [0, 1])."""
    t = {k: torch.as_tensor(np.asarray(v, dtype=np.float64)) for k, v in
         (("means", means), ("quats", quats), ("log_scales", log_scales), ("opacity", opacity_logits))}
    n = len(t["means"])
    if n == 0:
        raise ValueError(f"{EMPTY_MAP}: nothing to show")
    M = quat_to_rotmat(t["quats"]) * torch.exp(t["log_scales"])[:, None, :]
    cov = (M @ M.transpose(1, 2)).numpy().astype(np.float32)
    rgb = np.clip(np.asarray(rgb, np.float32), 0, 1)
    raw = {"means": t["means"].numpy().astype(np.float32), "quats": t["quats"].numpy().astype(np.float32),
           "log_scales": t["log_scales"].numpy().astype(np.float32),
           "opacity_logits": t["opacity"].numpy().astype(np.float32), "colors": rgb}
    return Splats(raw["means"], cov, rgb, torch.sigmoid(t["opacity"]).numpy().astype(np.float32),
                  np.full(n, -1, np.int64) if labels is None else np.asarray(labels, np.int64),
                  np.full(n, -1, np.int64) if frames is None else np.asarray(frames, np.int64), raw)


def load_splats(path) -> Splats:
    """Splats of any standard 3DGS PLY (degree-0 colour), or of a run folder's ``map.ply``, read as the map
    reads it (:func:`~warpsplat.mapping.gaussian_map.read_map_ply`: labels from ``sem_*`` or ``label`` when
    present); insertion frames from ``frame``."""
    ply = resolve_map(path)
    rows = read_map_ply(ply)
    if len(rows["means"]) == 0:
        raise ValueError(f"{ply}: {EMPTY_MAP}: nothing to show")
    return splats_from_arrays(rows["means"], rows["quats"], rows["log_scales"], rows["opacity_logits"],
                              rows["colors"], rows["labels"], rows["columns"].get(FRAME_COLUMN))


@dataclass
class Keyframe:
    index: int
    c2w: np.ndarray  # [4, 4]
    K: np.ndarray  # [3, 3]
    width: int
    height: int
    rgb: Optional[np.ndarray] = None  # [H, W, 3] uint8 thumbnail


@dataclass
class Points:
    """A point layer: ``xyz [N, 3]``, ``rgb [N, 3]`` uint8."""

    xyz: np.ndarray
    rgb: np.ndarray


@dataclass
class RunScene:
    """Everything of a run the viewer can show; only ``splats`` is required."""

    splats: Splats
    source: str
    path: Optional[np.ndarray] = None  # [F, 3] camera centres along the traverse
    keyframes: list = field(default_factory=list)
    layers: dict = field(default_factory=dict)  # name -> Points (baseline, ground truth)


def _points(ply: Path, class_colours: bool) -> Points:
    cols = read_ply(ply)
    xyz = np.stack([cols["x"], cols["y"], cols["z"]], 1).astype(np.float32)
    if not class_colours and all(k in cols for k in ("red", "green", "blue")):
        rgb = np.stack([cols["red"], cols["green"], cols["blue"]], 1).astype(np.uint8)
    else:
        rgb = np.asarray(CLASS_COLORS, np.uint8)[np.clip(cols.get("label", np.zeros(len(xyz), int)), 0, NUM_CLASSES - 1)]
    return Points(xyz, rgb)


def keyframes_from_state(state: dict, thumbnail: int = 64) -> list:
    """Keyframes of a mapper checkpoint's ``keyframes`` state (thumbnails ``thumbnail`` px wide)."""
    out = []
    for f in state.get("frames", []):
        rgb = f["rgb"].numpy()
        step = max(1, rgb.shape[1] // thumbnail)
        thumb = (np.clip(rgb[::step, ::step], 0, 1) * 255).astype(np.uint8) if rgb.dtype != np.uint8 else rgb[::step, ::step]
        out.append(Keyframe(int(f["index"]), f["c2w"].double().numpy(), f["K"].double().numpy(), rgb.shape[1],
                            rgb.shape[0], thumb))
    return out


def load_run_scene(path, with_layers: bool = True) -> RunScene:
    """The scene of a run folder (map, camera path, keyframes, baseline, ground truth) or of a PLY file
    (the splats only). Missing optional parts are left out; a bad map raises."""
    p = Path(path)
    scene = RunScene(load_splats(p), str(resolve_map(p)))
    if not p.is_dir() or not with_layers:
        return scene
    from ..checkpoint import load as load_checkpoint

    if (p / "checkpoint.pt").is_file():
        state = load_checkpoint(p / "checkpoint.pt")
        scene.keyframes = keyframes_from_state(state.get("mapper", {}).get("keyframes", {}))
    if (p / "baseline_points.ply").is_file():
        scene.layers["point-cloud baseline"] = _points(p / "baseline_points.ply", class_colours=False)
    dataset = _dataset_of(p)
    if dataset is not None:
        from ..dataset import TraverseDataset

        ds = TraverseDataset(dataset)
        scene.path = ds.c2w[:, :3, 3].double().numpy()
        if ds.has_ground_truth:
            scene.layers["ground truth"] = ground_truth_layer(ds)
    if scene.path is None and scene.keyframes:
        scene.path = np.stack([k.c2w[:3, 3] for k in sorted(scene.keyframes, key=lambda k: k.index)])
    return scene


def ground_truth_layer(ds, max_points: Optional[int] = None) -> Points:
    """The data set's ground-truth samples, every k-th so that at most ``max_points`` (default
    ``VIEWER_GT_POINTS``) reach the browser, read strided from the memory-mapped file: a long
    traverse's 1 cm cloud never sits in memory whole."""
    cap = VIEWER_GT_POINTS if max_points is None else max_points
    cols = ds.gt_point_columns()
    step = max(1, -(-len(cols["x"]) // cap))  # ceil
    xyz = np.stack([np.asarray(cols[c][::step], np.float32) for c in "xyz"], axis=1)  # [P, 3]
    labels = np.clip(np.asarray(cols["label"][::step]), 0, NUM_CLASSES - 1)  # as _points: a bad id gets a colour
    return Points(xyz, np.asarray(CLASS_COLORS, np.uint8)[labels])


def _dataset_of(run_dir: Path) -> Optional[Path]:
    try:
        name = json.loads((run_dir / "run.json").read_text()).get("dataset")
    except (OSError, ValueError):
        return None
    return Path(name) if name and (Path(name) / "meta.json").is_file() else None
