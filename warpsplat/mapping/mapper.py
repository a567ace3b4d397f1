"""The incremental semantic 3DGS mapper of the seed paper, frame by frame.

    mapper = Mapper(MapperConfig(), device="cuda")
    for frame in dataset:
        mapper.add_frame(frame)            # new voxels -> new Gaussians, keyframe, (sync) optimise
    mapper.finish()                         # final optimisation pass and prune
    out = mapper.render(camera)             # RGB, depth, alpha, semantics of any view

Threading: one re-entrant lock guards the map, the optimiser and the keyframes. ``add_frame`` does
its per-frame work (masks, back-projection) outside it and takes it only to insert voxels and
Gaussians; every optimiser iteration holds it from render to step. So with the background worker
(:class:`~warpsplat.mapping.background.BackgroundOptimizer`) running, insertions land between
iterations and no Gaussian, gradient or Adam moment is lost or misaligned.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path
from typing import Callable, Optional

import torch

from ..camera import Camera, check_rigid, viewmat_from_c2w
from ..checkpoint import load as load_checkpoint
from ..checkpoint import save_atomic
from ..constants import NUM_CLASSES
from ..frame import Frame
from ..render import RenderOutput, render
from .config import MapperConfig
from .frontend import frame_points
from .gaussian_map import PARAM_NAMES, GaussianMap, attach_optimizer
from .keyframes import KeyframeBuffer
from .losses import LossTarget, total_loss
from .neighbours import knn_mean_distance
from .pruning import keep_mask
from .voxel_hash import VoxelHashSet

_CHECKPOINT_FORMAT = "warpsplat.Mapper"
_CHECKPOINT_VERSION = 1


def render_map(gmap: GaussianMap, camera: Camera, background: Optional[torch.Tensor] = None,
               validate: bool = True) -> RenderOutput:
    """Render a Gaussian map from a camera (on the map's device)."""
    cam = camera.to(gmap.device)
    return render(gmap.means, gmap.quats, gmap.log_scales, gmap.opacity_logits, gmap.colors, cam.viewmat,
                  cam.K, cam.width, cam.height, semantic_logits=gmap.semantic_logits, background=background,
                  validate=validate)


class Mapper:
    """Grows and refines one global semantic Gaussian map from posed frames with depth and labels.

    ``prior_height(xy [N, 2]) -> z [N]`` (NaN where unknown), e.g. ``Dem.sample`` of the data set's
    prior elevation model, enables DEM-consistency pruning.
    """

    def __init__(self, config: Optional[MapperConfig] = None, device="cpu",
                 prior_height: Optional[Callable[[torch.Tensor], torch.Tensor]] = None,
                 num_classes: int = NUM_CLASSES):
        self.config = config or MapperConfig()
        self.device = torch.device(device)
        self.num_classes = num_classes
        self.prior_height = prior_height
        self.lock = threading.RLock()
        self.map = GaussianMap(num_classes, device=self.device)
        self.voxels = VoxelHashSet(self.config.voxel_size, device=self.device)
        c = self.config
        self.keyframes = KeyframeBuffer(c.keyframe_capacity, min(c.keyframe_recent_window, c.keyframe_capacity),
                                        c.keyframe_recent_prob)
        self.generator = torch.Generator().manual_seed(c.seed)
        self.optimizer = self._make_optimizer()
        self.iteration = 0
        self.frames_added = 0
        self.last_frame_index = -1
        self.loss_log: list[dict] = []  # one row per iteration
        self.frame_log: list[dict] = []  # one row per frame
        self.timings = {"frontend_s": 0.0, "optimise_s": 0.0, "iterations": 0, "frames": 0}

    # -- construction helpers -------------------------------------------------------------------

    def _make_optimizer(self) -> torch.optim.Adam:
        lr = self.config.lr
        groups = [{"params": [getattr(self.map, name)], "lr": getattr(lr, name), "name": name} for name in PARAM_NAMES]
        opt = torch.optim.Adam(groups, eps=1e-15)
        self._optimizer_handle = attach_optimizer(self.map, opt)
        return opt

    # -- frames ---------------------------------------------------------------------------------

    def add_frame(self, frame: Frame, depth: Optional[torch.Tensor] = None,
                  labels: Optional[torch.Tensor] = None, optimise: bool = True) -> dict:
        """Insert one frame: new voxels become Gaussians, the frame becomes a keyframe, and in "sync"
        mode ``iterations_per_frame`` optimiser steps follow. ``depth [H, W]`` and ``labels`` (ids
        ``[H, W]`` or probabilities ``[H, W, K]``) default to the frame's own. Returns the frame's
        log row (Gaussians added, totals, seconds)."""
        if not isinstance(frame, Frame):
            raise TypeError(f"frame must be a warpsplat Frame, got {type(frame).__name__}")
        frame.validate()
        depth = frame.depth if depth is None else depth
        labels = frame.labels if labels is None else labels
        if depth is None:
            raise ValueError(f"frame {frame.index}: depth is required (give depth= or set frame.depth)")
        if not isinstance(depth, torch.Tensor) or not depth.dtype.is_floating_point:
            raise TypeError(f"frame {frame.index}: depth must be a floating-point tensor")
        depth = torch.where(torch.isfinite(depth), depth, torch.zeros_like(depth))  # non-finite: no value
        t0 = time.perf_counter()
        with self.lock:
            new = frame_points(frame, depth, labels, self.voxels, self.config.max_depth, self.num_classes,
                               self.config.semantic_init_logit, self.config.pixel_stride)
            added = self._add_gaussians(new)
            keyframe = Frame(index=frame.index, rgb=frame.rgb, c2w=frame.c2w, K=frame.K, timestamp=frame.timestamp,
                             depth=depth.float(), labels=labels if labels is None or not labels.dtype.is_floating_point
                             else labels.argmax(-1).to(torch.uint8))
            self.keyframes.add(keyframe)
            self.frames_added += 1
            self.last_frame_index = frame.index
        t1 = time.perf_counter()
        self.timings["frontend_s"] += t1 - t0
        self.timings["frames"] += 1
        if optimise and self.config.mode == "sync" and self.config.iterations_per_frame:
            self.optimize(self.config.iterations_per_frame)
        row = {"frame": frame.index, "dense_pixels": new.num_dense, "added": added, "gaussians": len(self.map),
               "frontend_s": t1 - t0, "iteration": self.iteration}
        self.frame_log.append(row)
        return row

    def _add_gaussians(self, new) -> int:
        n = len(new)
        if n == 0:
            return 0
        means = self.map.means.detach()
        reference = None
        if len(means):  # neighbours among existing Gaussians near the new points
            lo = new.points.min(0).values - 4 * self.config.voxel_size
            hi = new.points.max(0).values + 4 * self.config.voxel_size
            near = ((means >= lo) & (means <= hi)).all(dim=1)
            reference = means[near]
        dist = knn_mean_distance(new.points, self.config.knn, reference=reference, fallback=self.config.voxel_size)
        sigma = (self.config.scale_factor * dist).clamp_min(self.config.min_initial_scale)
        log_scales = torch.log(sigma)[:, None].expand(n, 3)
        p = self.config.initial_opacity
        self.map.add(new.points, new.colors, log_scales, new.semantic_logits, opacity_logits=math.log(p / (1 - p)))
        return n

    # -- optimisation ---------------------------------------------------------------------------

    def optimize(self, iterations: int) -> list[dict]:
        """Run ``iterations`` optimiser steps over sampled keyframes; returns their loss rows."""
        rows = []
        for _ in range(int(iterations)):
            t0 = time.perf_counter()
            with self.lock:
                if len(self.map) == 0 or len(self.keyframes) == 0:
                    break
                row = self._step()
                if self.config.prune.every and self.iteration % self.config.prune.every == 0:
                    row["pruned"] = self.prune()
            dt = time.perf_counter() - t0
            self.timings["optimise_s"] += dt
            self.timings["iterations"] += 1
            row["seconds"] = dt
            rows.append(row)
        return rows

    def _step(self) -> dict:
        views = self.keyframes.sample(self.config.views_per_iteration, self.generator, device=self.device)
        self.optimizer.zero_grad(set_to_none=True)
        total, logged = None, {}
        for view in views:
            out = render_map(self.map, Camera(viewmat_from_c2w(view.c2w.float()), view.K.float(), view.width,
                                              view.height), validate=False)
            loss, terms = total_loss(out, LossTarget(view.rgb, view.depth, view.labels), self.config.loss,
                                     log_scales=self.map.log_scales)
            total = loss if total is None else total + loss
            for k, v in terms.items():
                logged[k] = logged.get(k, 0.0) + v / len(views)
        total.backward()
        self.optimizer.step()
        self.map.clamp_colors_()
        self.iteration += 1
        row = {"iteration": self.iteration, "frames_added": self.frames_added, "gaussians": len(self.map),
               "views": [v.index for v in views], **logged}
        self.loss_log.append(row)
        return row

    def prune(self) -> int:
        """Remove faint, huge and DEM-inconsistent Gaussians; returns how many went."""
        with self.lock:
            keep = keep_mask(self.map.means, self.map.log_scales, self.map.opacity_logits, self.config.prune,
                             self.prior_height)
            return self.map.prune(keep)

    def finish(self) -> None:
        """The final optimisation pass after the traverse, then a prune."""
        self.optimize(self.config.final_iterations)
        self.prune()

    # -- views ----------------------------------------------------------------------------------

    def render(self, camera: Camera, background: Optional[torch.Tensor] = None) -> RenderOutput:
        """Render the current map (no gradients)."""
        with self.lock, torch.no_grad():
            return render_map(self.map, camera, background)

    def camera_for(self, c2w: torch.Tensor, K: torch.Tensor, width: int, height: int) -> Camera:
        check_rigid(c2w, "c2w")
        return Camera(viewmat_from_c2w(c2w.float()), K.float(), int(width), int(height))

    def memory_report(self) -> dict:
        report = self.map.memory_report()
        report["voxel_hash_bytes"] = self.voxels.nbytes()
        return report

    # -- checkpoints ----------------------------------------------------------------------------

    def state_dict(self) -> dict:
        with self.lock:
            return {
                "format": _CHECKPOINT_FORMAT, "version": _CHECKPOINT_VERSION,
                "config": self.config.to_dict(), "num_classes": self.num_classes,
                "map": self.map.state_dict(), "voxels": self.voxels.state_dict(),
                "keyframes": self.keyframes.state_dict(), "optimizer": self.optimizer.state_dict(),
                "generator": self.generator.get_state(), "iteration": self.iteration,
                "frames_added": self.frames_added, "last_frame_index": self.last_frame_index,
                "loss_log": list(self.loss_log), "frame_log": list(self.frame_log), "timings": dict(self.timings),
            }

    def load_state_dict(self, state: dict) -> None:
        if not isinstance(state, dict) or state.get("format") != _CHECKPOINT_FORMAT:
            raise ValueError(f"not a {_CHECKPOINT_FORMAT} checkpoint")
        if state.get("version") != _CHECKPOINT_VERSION:
            raise ValueError(f"checkpoint version {state.get('version')!r}, this code reads {_CHECKPOINT_VERSION}")
        with self.lock:
            self.config = MapperConfig.from_dict(state["config"])
            self.num_classes = int(state["num_classes"])
            self.map.load_state_dict(state["map"])
            self.voxels.load_state_dict(state["voxels"])
            self.keyframes.load_state_dict(state["keyframes"])
            self._optimizer_handle.remove()
            self.optimizer = self._make_optimizer()
            self.optimizer.load_state_dict(state["optimizer"])
            self.generator.set_state(state["generator"])
            self.iteration = int(state["iteration"])
            self.frames_added = int(state["frames_added"])
            self.last_frame_index = int(state["last_frame_index"])
            self.loss_log = list(state["loss_log"])
            self.frame_log = list(state["frame_log"])
            self.timings = dict(state["timings"])

    def save_checkpoint(self, path) -> Path:
        """Write the whole mapper state atomically (a crash mid-write leaves the old checkpoint)."""
        return save_atomic(self.state_dict(), path)

    @classmethod
    def from_state_dict(cls, state: dict, device="cpu", prior_height=None) -> "Mapper":
        if not isinstance(state, dict) or state.get("format") != _CHECKPOINT_FORMAT:
            raise ValueError(f"not a {_CHECKPOINT_FORMAT} checkpoint")
        mapper = cls(MapperConfig.from_dict(state["config"]), device=device, prior_height=prior_height,
                     num_classes=int(state.get("num_classes", NUM_CLASSES)))
        mapper.load_state_dict(state)
        return mapper

    @classmethod
    def from_checkpoint(cls, path, device="cpu", prior_height=None) -> "Mapper":
        return cls.from_state_dict(load_checkpoint(path), device, prior_height)
