"""The incremental semantic 3DGS mapper of the seed paper, frame by frame.

    mapper = Mapper(MapperConfig(), device="cuda")
    for frame in dataset:
        mapper.add_frame(frame)            # fuse the map with its depth, new voxels -> new Gaussians, keyframe, (sync) optimise
    mapper.finish()                         # final optimisation pass and prune
    out = mapper.render(camera)             # RGB, depth, alpha, semantics of any view

Per iteration the host waits for the device once, for the intersection count that sizes the
rasterizer's buffers: keyframes are checked and prepared (targets, masks, camera) when inserted and
kept on the device within ``keyframe_device_bytes``, and the loss terms of an ``optimize`` call are
read back together at its end.

Threading: one re-entrant lock guards the map, the voxel set and the optimiser (the keyframe buffer
locks itself). ``add_frame`` checks its inputs and back-projects outside it and takes it only to
insert voxels and Gaussians; every optimiser iteration holds it from render to step. So with the background worker
(:class:`~warpsplat.mapping.background.BackgroundOptimizer`) running, insertions land between
iterations and no Gaussian, gradient or Adam moment is lost or misaligned.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, ContextManager, Optional

import torch

from ..camera import Camera, check_rigid, viewmat_from_c2w
from ..checkpoint import load as load_checkpoint
from ..checkpoint import save_atomic
from ..constants import NUM_CLASSES, WORLD_MAX_EXTENT
from ..frame import Frame
from ..render import RenderOutput, render
from .active_region import RegionIndex, cell_order, far_plane, view_wedge
from .config import MapperConfig
from .frontend import FrameInputs, frame_samples, new_voxel_points, prepare_inputs, semantic_logits_of
from .fusion import (FusionVotes, SeedFusionState, depth_sigma, fuse_depth, fuse_semantics, pixel_values, step_gain,
                     uniform_cell)
from .gaussian_map import PARAM_NAMES, GaussianMap, attach_optimizer
from .masked_adam import masked_adam_step
from .insertions import InsertionLog
from .keyframes import KeyframeBuffer, dequantize_probs, moved, quantize_probs
from .losses import LossTarget, dense_and_empty_masks, hard_labels, loss_terms, prepare_target, scale_ratio_loss
from .neighbours import knn_mean_distance
from .normals import flat_rotations
from .pruning import keep_mask
from .visibility import max_blend_weights, unseen_mask
from .voxel_hash import VOXEL_COORD_MAX, VoxelHashSet

_CHECKPOINT_FORMAT = "warpsplat.Mapper"
_CHECKPOINT_VERSION = 1


def render_map(gmap: GaussianMap, camera: Camera, background: Optional[torch.Tensor] = None,
               validate: bool = True, depth_mode: str = "plane", tile_size: Optional[int] = None) -> RenderOutput:
    """Render a Gaussian map from a camera (on the map's device; ``tile_size`` None: the rasterizer
    path's, see ``ops.rasterize.resolve_tiling``)."""
    cam = camera.to(gmap.device)
    return render(gmap.means, gmap.quats, gmap.log_scales, gmap.opacity_logits, gmap.colors, cam.viewmat,
                  cam.K, cam.width, cam.height, semantic_logits=gmap.semantic_logits, background=background,
                  validate=validate, depth_mode=depth_mode, tile_size=tile_size)


def keyframe_of(inputs: FrameInputs) -> Frame:
    """The keyframe a prepared frame becomes: depth with 0 for no value, labels as uint8 class ids and,
    when the labels are probabilities, those too (quantised to uint8)."""
    f, labels, probs = inputs.frame, inputs.labels, None
    if labels is not None and labels.dtype.is_floating_point:
        probs = quantize_probs(labels)
        labels = labels.argmax(-1).to(torch.uint8)
    return Frame(index=f.index, rgb=f.rgb, c2w=f.c2w, K=f.K, timestamp=f.timestamp, depth=inputs.depth,
                 labels=labels, probs=probs).validate()


def _permuted(samples, order: torch.Tensor):
    """``samples`` (``frontend.PointSamples``) with its rows in ``order [M]``."""
    normals = None if samples.normals is None else samples.normals[order]
    return dataclasses.replace(samples, points=samples.points[order], colors=samples.colors[order],
                               semantic_logits=samples.semantic_logits[order], normals=normals)


def render_rows(params: dict, camera: Camera, depth_mode: str, tile_size: Optional[int]) -> RenderOutput:
    """Render Gaussians given as ``{name: tensor [M, ...]}`` (``PARAM_NAMES``) from ``camera`` (their device)."""
    return render(params["means"], params["quats"], params["log_scales"], params["opacity_logits"], params["colors"],
                  camera.viewmat, camera.K, camera.width, camera.height, semantic_logits=params["semantic_logits"],
                  validate=False, depth_mode=depth_mode, tile_size=tile_size)


def semantic_target(view: Frame) -> Optional[torch.Tensor]:
    """What a keyframe's semantic loss fits: its probabilities (soft targets) if kept, else its labels."""
    return view.labels if view.probs is None else dequantize_probs(view.probs)


@dataclass
class View:
    """A keyframe as the optimiser draws it: its camera and prepared loss target on the map's device."""

    index: int  # Frame.index
    camera: Camera
    target: LossTarget
    centre: tuple = (0.0, 0.0)  # the camera's world (x, y), m, on the host (the active region's query)
    wedge: Optional[object] = None  # [2, 2] numpy: its frustum's ground wedge (active_region.view_wedge), or None
    far: Optional[tuple] = None  # its frustum's far plane at max_depth (active_region.far_plane), or None

    @property
    def nbytes(self) -> int:
        t = self.target
        parts = (self.camera.viewmat, self.camera.K, t.rgb, t.depth, t.labels, t.dense, t.empty)
        return sum(x.numel() * x.element_size() for x in parts if x is not None)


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
        self.insertions = InsertionLog(self.map)  # insertion frame of each Gaussian (viewer time slider)
        self.voxels = VoxelHashSet(self.config.voxel_size, device=self.device)
        c = self.config
        self.fusion = SeedFusionState(self.map) if c.fusion.enabled else None
        # the active region's spatial index (None: every iteration works on the whole map)
        self.region = RegionIndex(self.map, c.active_cell_size) if c.active_region else None
        self.keyframes = KeyframeBuffer(c.keyframe_capacity, min(c.keyframe_recent_window, c.keyframe_capacity),
                                        c.keyframe_recent_prob, prepare=self._prepare_view,
                                        prepared_bytes=c.keyframe_device_bytes)
        self.generator = torch.Generator().manual_seed(c.seed)
        # the binning's tile side (px) of every render; None: the path's (ops.rasterize.resolve_tiling:
        # 16 px on the 'tile' path, which takes no other, CPU_TILE_SIZE on the CPU's 'pixel' path).
        # Speed only: the renders are the same for any tile side, so it is no setting of the method
        self.tile_size: Optional[int] = None
        self.optimizer = self._make_optimizer()
        self.iteration = 0
        self.frames_added = 0
        self.last_frame_index = -1
        self.finished = False  # the final pass has run
        self.loss_log: list[dict] = []  # one row per iteration
        self._pending: list[tuple[dict, list[str], torch.Tensor]] = []  # rows whose loss terms are still on the device
        self.frame_log: list[dict] = []  # one row per frame
        self.timings = {"frontend_s": 0.0, "optimise_s": 0.0, "iterations": 0, "frames": 0}

    # -- construction helpers -------------------------------------------------------------------

    def _optimizer_flags(self) -> dict:
        """Adam's implementation: fused (one kernel per attribute) on CUDA, torch's default elsewhere."""
        return {"fused": True if self.device.type == "cuda" else None, "foreach": None}

    def _make_optimizer(self) -> torch.optim.Adam:
        lr = self.config.lr
        groups = [{"params": [getattr(self.map, name)], "lr": getattr(lr, name), "name": name} for name in PARAM_NAMES]
        opt = torch.optim.Adam(groups, eps=1e-15, **self._optimizer_flags())
        self._optimizer_handle = attach_optimizer(self.map, opt)
        return opt

    def _prepare_view(self, keyframe: Frame) -> View:
        """A stored keyframe's :class:`View` on the map's device; its class ids were checked when the
        frame was added (``prepare_inputs``), so none are checked here: a keyframe past the device budget
        is prepared at every draw, and the check is a host sync."""
        centre = tuple(float(x) for x in keyframe.c2w[:2, 3].tolist())  # host-side (stored) keyframe
        wedge, far = self._wedge(keyframe), self._far(keyframe)
        f = moved(keyframe, self.device, non_blocking=True)
        target = prepare_target(LossTarget(f.rgb, f.depth, semantic_target(f)), self.config.loss.max_depth)
        return View(f.index, Camera(viewmat_from_c2w(f.c2w.float()), f.K.float(), f.width, f.height), target,
                    centre, wedge, far)

    def _far(self, frame: Frame):
        """The frame's far plane at ``max_depth`` for the active region's query (the view scores no surface
        beyond it), or None (no active region, or ``active_frustum`` off)."""
        if self.region is None or not self.config.active_frustum:
            return None
        return far_plane(frame.c2w, self.config.max_depth)

    def _wedge(self, frame: Frame):
        """The frame's frustum wedge on the ground for the active region's query (host tensors), or None
        (no active region, ``active_frustum`` off, or a camera whose frustum makes no wedge)."""
        if self.region is None or not self.config.active_frustum:
            return None
        return view_wedge(frame.c2w, frame.K, frame.width, frame.height)

    # -- frames ---------------------------------------------------------------------------------

    def add_frame(self, frame: Frame, depth: Optional[torch.Tensor] = None,
                  labels: Optional[torch.Tensor] = None, optimise: bool = True,
                  disparity_sigma: Optional[float] = None) -> dict:
        """Insert one frame: new voxels become Gaussians, the frame becomes a keyframe, and in "sync"
        mode ``iterations_per_frame`` optimiser steps follow. ``depth [H, W]`` and ``labels`` (ids
        ``[H, W]`` or probabilities ``[H, W, K]``) default to the frame's own. ``disparity_sigma``: the
        noise model of the depth (px, 0: exact; the seed fusion's), default the config's, else exact for
        the frame's own (ground-truth) depth and ``STEREO_DISPARITY_SIGMA`` for a depth given. Every
        input is checked before anything changes. Returns the frame's log row (Gaussians added, totals,
        seconds)."""
        noise = self._depth_noise(depth is not None, disparity_sigma)
        inputs = prepare_inputs(frame, depth, labels, self.num_classes)
        self._check_in_world(frame)
        keyframe = keyframe_of(inputs)
        t0 = time.perf_counter()
        seed_depth = min(self.config.max_depth, self.config.seed_max_depth)
        samples = frame_samples(inputs, self.device, seed_depth, self.num_classes, self.config.semantic_init_logit,
                                self.config.pixel_stride, self.config.normal_offset)
        with self.lock:
            fused = self._fuse(inputs, noise) if self.fusion is not None else {}
            slots = self.voxels.capacity
            new = new_voxel_points(samples, self.voxels, self._occupied_voxels(inputs.frame))
            if self.region is not None and len(new):  # a frame's new rows by ground cell: one chunk a cell
                new = _permuted(new, cell_order(new.points, self.config.active_cell_size))
            self.insertions.current = frame.index
            start = len(self.map)
            added = self._add_gaussians(new)
            if self.fusion is not None and added:
                self.fusion.set_new(start, self._seed_variance(inputs.frame, new.points, noise))
            self.frames_added += 1
            self.last_frame_index = frame.index
        self.keyframes.add(keyframe)  # the buffer locks itself
        t1 = time.perf_counter()
        self.timings["frontend_s"] += t1 - t0
        self.timings["frames"] += 1
        if optimise and self.config.mode == "sync" and self.config.iterations_per_frame:
            self.optimize(self.config.iterations_per_frame)
        row = {"frame": frame.index, "dense_pixels": new.num_dense, "added": added, "gaussians": len(self.map),
               "frontend_s": t1 - t0, "iteration": self.iteration, **fused,
               "voxel_slots": self.voxels.capacity, "voxel_load": self.voxels.load_factor}
        if self.voxels.capacity != slots:  # said, not silent: the run prints it (mapping.run)
            row["note"] = (f"frame {frame.index}: the voxel hash grew from {slots:,} to {self.voxels.capacity:,} "
                           f"slots ({len(self.voxels):,} voxels, load factor {self.voxels.load_factor:.2f})")
        self.frame_log.append(row)
        return row

    def _depth_noise(self, depth_given: bool, disparity_sigma: Optional[float]) -> float:
        """The disparity noise (px; 0: exact) of a frame's depth: the caller's, the config's, else exact
        for the frame's own ground truth and the stereo default for a depth given."""
        for value in (disparity_sigma, self.config.fusion.disparity_sigma):
            if value is not None:
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < float("inf"):
                    raise ValueError(f"disparity_sigma must be a finite number >= 0 (0: exact depth), got {value!r}")
                return float(value)
        return self.config.fusion.stereo_sigma if depth_given else 0.0

    def _check_in_world(self, frame: Frame) -> None:
        """ValueError naming the frame when its camera lies outside the world the map can hold (the
        voxel hash's coordinate range less the mapping range, at most WORLD_MAX_EXTENT on each axis)."""
        limit = min(WORLD_MAX_EXTENT, VOXEL_COORD_MAX * self.config.voxel_size - self.config.max_depth)
        centre = frame.c2w[:3, 3].double()
        if not bool(torch.isfinite(centre).all()) or float(centre.abs().max()) > limit:
            x, y, z = centre.tolist()
            raise ValueError(f"frame {frame.index}: camera at ({x:.6g}, {y:.6g}, {z:.6g}) m lies outside the world's "
                             f"bounds (|x|, |y|, |z| <= {limit:g} m at voxel_size {self.config.voxel_size:g}); "
                             "is its pose in metres and in the traverse's frame?")

    def _fuse(self, inputs: FrameInputs, noise: float) -> dict:
        """Multi-view depth fusion (``fusion.fuse_depth``) of the map's Gaussians with a new frame's
        depth, before it seeds: agreeing Gaussians move along its rays (their new voxels are marked
        seen), those it sees through often enough are removed. Returns the counts for the frame log."""
        fc, f = self.config.fusion, inputs.frame
        if len(self.map) == 0:
            return {"fused": 0, "culled": 0}
        with torch.no_grad():
            viewmat = viewmat_from_c2w(f.c2w.float()).to(self.device)
            rows = None if self.region is None else self._frame_rows(f)
            pick = (lambda t: t) if rows is None else (lambda t: t.index_select(0, rows))
            votes = fuse_depth(pick(self.map.means.detach()), pick(self.fusion.variance), inputs.depth.to(self.device),
                               f.K.float(), viewmat, f.baseline, noise, fc.min_sigma, fc.gate,
                               self.config.max_depth)
            if fc.semantics and inputs.labels is not None:
                self._fuse_labels(inputs, votes, rows)
            v, s = pick(self.fusion.violations) + votes.violated.int(), pick(self.fusion.support) + votes.agreed.int()
            cull = (v >= fc.cull_violations) & (v > s)
            if rows is None:
                self.map.means.copy_(votes.means)
                self.fusion.variance = votes.variance
                self.fusion.support += votes.agreed.int()
                self.fusion.violations += votes.violated.int()
                keep = ~cull
            else:  # outside the frame's reach nothing votes: only the region's rows change
                self.map.means.detach().index_copy_(0, rows, votes.means)
                self.fusion.variance.index_copy_(0, rows, votes.variance)
                self.fusion.support.index_copy_(0, rows, s)
                self.fusion.violations.index_copy_(0, rows, v)
                keep = torch.ones(len(self.map), dtype=torch.bool, device=self.device).index_copy_(0, rows, ~cull)
            self.voxels.insert(votes.means[votes.agreed])
            culled = self.map.prune(keep)
        return {"fused": int(votes.agreed.sum()), "culled": culled}

    def _fuse_labels(self, inputs: FrameInputs, votes: FusionVotes, rows: Optional[torch.Tensor]) -> None:
        """The agreeing Gaussians' semantic logits take the frame's label at their pixel as one more view
        (``fusion.fuse_semantics``) where the four pixels around it are of that class and in the map (a
        class edge, sky or no depth: no vote). ``votes`` are of ``rows`` of the map (None: every row)."""
        labels = inputs.labels.to(self.device)
        dense, _ = dense_and_empty_masks(inputs.depth.to(self.device), labels, self.config.max_depth)
        classes = torch.where(dense, hard_labels(labels), torch.full_like(dense, -1, dtype=torch.long))
        voting = votes.agreed & uniform_cell(classes, votes.u, votes.v) & (pixel_values(classes, votes.u, votes.v) >= 0)
        at = voting.nonzero().squeeze(1)  # none voting: every update below is empty
        observed = semantic_logits_of(pixel_values(labels, votes.u[at], votes.v[at]), self.num_classes,
                                      self.config.semantic_init_logit)
        target = at if rows is None else rows.index_select(0, at)
        logits, views = self.map.semantic_logits.detach(), self.fusion.label_views
        logits.index_copy_(0, target, fuse_semantics(logits.index_select(0, target), views.index_select(0, target),
                                                     observed))
        views.index_add_(0, target, torch.ones_like(target, dtype=views.dtype))

    def _region_rows(self, centres: list, mark: bool = True, wedges=None, fars=None) -> torch.Tensor:
        """The active region's rows [M] int64 on the map's device within reach of ``centres`` ([x, y] each)
        and of their views' ``wedges`` and ``fars`` (one ``View.wedge`` / ``View.far`` or None each; None:
        discs alone)."""
        rows = self.region.rows(centres, self.config.reach, mark=mark, wedges=wedges, fars=fars)
        return torch.from_numpy(rows).to(self.device, non_blocking=True)

    def _frame_rows(self, frame: Frame, mark: bool = True) -> torch.Tensor:
        """The active region's rows [M] within reach of ``frame``'s camera and inside its frustum."""
        return self._region_rows([frame.c2w[:2, 3].tolist()], mark=mark, wedges=[self._wedge(frame)],
                                 fars=[self._far(frame)])

    def _occupied_voxels(self, frame: Frame) -> Optional[VoxelHashSet]:
        """The voxels the map's means lie in now, when emptied voxels are seeded again (``reseed_empty``).
        With the active region, those of the region's means in ``frame``'s reach and frustum only: the
        frame's samples lie in its frustum, so no other mean can share their voxels (up to the boxes' pad),
        and the set costs the frame's region, not the map."""
        if not self.config.reseed_empty or len(self.map) == 0:
            return None
        means = self.map.means.detach()
        if self.region is not None:
            means = means.index_select(0, self._frame_rows(frame, mark=False))
        occupied = VoxelHashSet(self.config.voxel_size, device=self.device, capacity=max(2 * len(means), 64))
        occupied.insert(means)
        return occupied

    def _seed_variance(self, frame: Frame, points: torch.Tensor, noise: float) -> torch.Tensor:
        """Depth variance [n] of seeds ``points [n, 3]`` back-projected from ``frame``: 0 for exact depth."""
        fc = self.config.fusion
        if noise == 0:
            return torch.zeros(points.shape[0], device=points.device)
        viewmat = viewmat_from_c2w(frame.c2w.float()).to(points)
        z = (points @ viewmat[:3, :3].T + viewmat[:3, 3])[:, 2].clamp_min(1e-6)
        return depth_sigma(z, float(frame.K[0, 0]), frame.baseline, noise, fc.min_sigma) ** 2

    def _add_gaussians(self, new) -> int:
        n = len(new)
        if n == 0:
            return 0
        means = self.map.means.detach()
        reference = None
        if len(means):  # neighbours among existing Gaussians near the new points
            lo = new.points.min(0).values - 4 * self.config.voxel_size
            hi = new.points.max(0).values + 4 * self.config.voxel_size
            if self.region is not None:  # those of the cells about the new points' box
                box = torch.stack([lo, hi]).cpu()
                reach = float((box[1, :2] - box[0, :2]).norm()) / 2
                rows = self.region.rows([box[:, :2].mean(0).tolist()], reach, mark=False)
                means = means.index_select(0, torch.from_numpy(rows).to(self.device))
            near = ((means >= lo) & (means <= hi)).all(dim=1)
            reference = means[near]
        dist = knn_mean_distance(new.points, self.config.knn, reference=reference, radius=2 * self.config.voxel_size,
                                 fallback=self.config.voxel_size)
        sigma = (self.config.scale_factor * dist).clamp_min(self.config.min_initial_scale)
        log_scales = torch.log(sigma)[:, None].repeat(1, 3)
        quats = None
        if new.normals is not None:  # flat discs: local z = the normal, thin along it
            has_normal = new.normals.abs().sum(1) > 0
            quats = flat_rotations(torch.where(has_normal[:, None], new.normals,
                                               torch.tensor([0.0, 0.0, 1.0], device=new.normals.device)))
            thin = torch.log(torch.clamp_min(sigma * self.config.flat_ratio, self.config.min_initial_scale))
            log_scales[:, 2] = torch.where(has_normal, thin, log_scales[:, 2])
        p = self.config.initial_opacity
        self.map.add(new.points, new.colors, log_scales, new.semantic_logits, opacity_logits=math.log(p / (1 - p)),
                     quats=quats)
        return n

    # -- optimisation ---------------------------------------------------------------------------

    def optimize(self, iterations: int, section: Callable[[str], ContextManager] = contextlib.nullcontext,
                 on_step: Optional[Callable[[], None]] = None) -> list[dict]:
        """Run ``iterations`` optimiser steps over sampled keyframes; returns their loss rows. Their loss
        terms are read back from the device once, at the end. ``section(name)`` wraps each part of an
        iteration ("keyframes", "render", "loss", "backward", "adam", "prune"; a profiler's timer);
        ``on_step()`` is called after each (a progress bar)."""
        rows = []
        for _ in range(int(iterations)):
            with self.lock:
                t0 = time.perf_counter()
                if len(self.map) == 0 or len(self.keyframes) == 0:
                    break
                row = self._step(section)
                if self.config.prune.every and self.iteration % self.config.prune.every == 0:
                    with section("prune"):
                        row["pruned"] = self.prune()
                row["seconds"] = time.perf_counter() - t0  # host time; the device may still run it
                self.timings["optimise_s"] += row["seconds"]
                self.timings["iterations"] += 1
            rows.append(row)
            if on_step is not None:
                on_step()
        with self.lock:
            t0 = time.perf_counter()
            self._flush_log()
            self.timings["optimise_s"] += time.perf_counter() - t0  # what the device had left
        return rows

    def _flush_log(self) -> None:
        """Read the pending rows' loss terms back (one host sync) and append the rows to the log."""
        if not self._pending:
            return
        pending, self._pending = self._pending, []
        flat = torch.cat([values for _, _, values in pending]).tolist()  # rows may log different terms
        start = 0
        for row, names, _ in pending:
            row.update(zip(names, flat[start:start + len(names)]))
            start += len(names)
            self.loss_log.append(row)

    def _step(self, section: Callable[[str], ContextManager] = contextlib.nullcontext) -> dict:
        """One Adam step on ``views_per_iteration`` sampled keyframes (the caller holds the lock); the
        row's loss terms are None until :meth:`_flush_log`."""
        c = self.config
        with section("keyframes"):
            views = self.keyframes.sample_prepared(c.views_per_iteration, self.generator)
            rows, leaves = None, None
            if self.region is not None:  # the active region: gathered leaf copies of its rows
                rows = self._region_rows([v.centre for v in views], wedges=[v.wedge for v in views],
                                         fars=[v.far for v in views])
                leaves = {name: p.detach().index_select(0, rows).requires_grad_(True)
                          for name, p in self.map.named_parameters().items()}
        total, logged = None, []
        for view in views:
            with section("render"):
                if leaves is None:
                    out = render_map(self.map, view.camera, validate=False, depth_mode=c.depth_mode,
                                     tile_size=self.tile_size)
                else:
                    out = render_rows(leaves, view.camera, c.depth_mode, self.tile_size)
            with section("loss"):
                terms = loss_terms(out, view.target, c.loss)
                total = terms["total"] if total is None else total + terms["total"]
                logged.append({k: v.detach().float() for k, v in terms.items()})
        names = list(logged[0])  # views without labels or depth log fewer terms: each averages where it is
        with section("loss"):
            per_name = [[t[k] for t in logged if k in t] for k in names]
            values = torch.stack([v[0] if len(v) == 1 else torch.stack(v).mean() for v in per_name])
            if c.loss.scale_ratio_weight > 0:  # a map-wide term: once per step, not per view
                if leaves is None:
                    ratio = scale_ratio_loss(self.map.log_scales, c.loss.max_scale_ratio)
                else:  # the region's part of the map's mean: each row's gradient is the dense one's
                    ratio = scale_ratio_loss(leaves["log_scales"], c.loss.max_scale_ratio) * (len(rows) / len(self.map))
                total = total + len(views) * c.loss.scale_ratio_weight * ratio
                r = ratio.detach().float()[None]
                values = torch.cat([values[:-1], values[-1:] + c.loss.scale_ratio_weight * r, r])
                names.append("scale_ratio")
        with section("backward"):
            total.backward()
        with section("adam"):
            if leaves is None:
                self._dense_step()
            else:
                masked_adam_step(self.optimizer, rows, {name: t.grad for name, t in leaves.items()},
                                 after=self._after_step(rows))
        self.iteration += 1
        row = {"iteration": self.iteration, "frames_added": self.frames_added, "gaussians": len(self.map),
               "views": [v.index for v in views], **dict.fromkeys(names)}
        if rows is not None:
            row["active"] = len(rows)
        self._pending.append((row, names, values))
        return row

    def _dense_step(self) -> None:
        """torch's Adam over every row, each mean's step scaled by its depth variance, colours clamped."""
        before = self.map.means.detach().clone() if self.fusion is not None else None
        self.optimizer.step()
        self.optimizer.zero_grad(set_to_none=True)  # no stale gradients to carry through add/prune
        if before is not None:  # each mean takes the part of its step its depth's uncertainty allows
            gain = step_gain(self.fusion.variance, self.config.fusion.anchor_sigma)[:, None]
            with torch.no_grad():
                self.map.means.lerp_(before, 1.0 - gain)
        self.map.clamp_colors_()

    def _after_step(self, rows: torch.Tensor) -> Callable:
        """What the masked step's ``rows`` become: :meth:`_dense_step`'s mean gain and colour clamp, on them."""
        gain = None
        if self.fusion is not None:
            gain = step_gain(self.fusion.variance.index_select(0, rows), self.config.fusion.anchor_sigma)[:, None]

        def after(name: str, before: torch.Tensor, stepped: torch.Tensor) -> torch.Tensor:
            if name == "means" and gain is not None:
                return stepped.lerp_(before, 1.0 - gain)
            if name == "colors":
                return stepped.clamp_(0.0, 1.0)
            return stepped

        return after

    def prune(self) -> int:
        """Remove faint, huge and DEM-inconsistent Gaussians; returns how many went. With the active
        region, only the rows of the cells worked on since the last prune are looked at (the others
        have not changed since they were), and those cells' boxes are refreshed."""
        with self.lock:
            m = self.map
            if self.region is None:
                keep = keep_mask(m.means, m.log_scales, m.opacity_logits, self.config.prune, self.prior_height)
                return m.prune(keep)
            rows = torch.from_numpy(self.region.dirty_rows()).to(self.device)
            sub = keep_mask(m.means.detach().index_select(0, rows), m.log_scales.detach().index_select(0, rows),
                            m.opacity_logits.detach().index_select(0, rows), self.config.prune, self.prior_height)
            keep = torch.ones(len(m), dtype=torch.bool, device=self.device).index_copy_(0, rows, sub)
            removed = m.prune(keep)
            self.region.refresh()
            return removed

    def finish(self, on_step: Optional[Callable[[], None]] = None) -> None:
        """The final optimisation pass after the traverse (``on_step()`` after each iteration), then a
        prune (once: a resumed finished mapper does nothing)."""
        if self.finished:
            return
        self.optimize(self.config.final_iterations, on_step=on_step)
        self.prune()
        self.prune_unseen()
        self.finished = True

    def prune_unseen(self) -> int:
        """Remove the Gaussians no held keyframe draws (``PruneConfig.min_visibility``, of those seeded by
        a keyframe still held: ``visibility.unseen_mask``); returns how many went."""
        threshold = self.config.prune.min_visibility
        with self.lock:
            if threshold <= 0 or len(self.map) == 0 or len(self.keyframes) == 0:
                return 0
            cameras = (self.camera_for(f.c2w, f.K, f.width, f.height) for f in self.keyframes)
            best, _ = max_blend_weights(self.map.named_parameters(), cameras, self.config.depth_mode, self.tile_size)
            variance = None if self.fusion is None else self.fusion.variance  # exact seeds are not judged
            unseen = unseen_mask(best, self.insertions.frames, self.keyframes.frame_indices, threshold,
                                 variance=variance)
            return self.map.prune(~unseen)

    # -- views ----------------------------------------------------------------------------------

    def render(self, camera: Camera, background: Optional[torch.Tensor] = None) -> RenderOutput:
        """Render the current map (no gradients)."""
        with self.lock, torch.no_grad():
            return render_map(self.map, camera, background, depth_mode=self.config.depth_mode, tile_size=self.tile_size)

    def camera_for(self, c2w: torch.Tensor, K: torch.Tensor, width: int, height: int) -> Camera:
        check_rigid(c2w, "c2w")
        return Camera(viewmat_from_c2w(c2w.float()), K.float(), int(width), int(height))

    def depth_variance(self):
        """Each Gaussian's depth variance ``[N]`` float32 numpy (m^2, the fusion state) as ``map.ply``
        carries it; None with fusion off."""
        return None if self.fusion is None else self.fusion.variance.detach().cpu().numpy().astype("float32")

    def export_ply(self, path) -> None:
        """The map's 3DGS PLY (:meth:`GaussianMap.export_ply`) plus each Gaussian's insertion ``frame`` and
        its depth variance (``mapfile.VARIANCE_COLUMN``, with fusion on)."""
        from ..mapfile import VARIANCE_COLUMN
        from ..ply import write_ply

        with self.lock:
            columns = self.map.ply_columns()
            columns["frame"] = self.insertions.frames.numpy().astype("int32")
            variance = self.depth_variance()
            if variance is not None:
                columns[VARIANCE_COLUMN] = variance
        write_ply(path, columns)

    def memory_report(self) -> dict:
        """The map's (:meth:`GaussianMap.memory_report`) plus the voxel hash (bytes, slots, load factor),
        the prepared keyframes on the device and the active region's index (host bytes)."""
        report = self.map.memory_report()
        report["voxel_hash_bytes"] = self.voxels.nbytes()
        report["voxel_hash_slots"] = self.voxels.capacity
        report["voxel_hash_load_factor"] = self.voxels.load_factor
        report["keyframe_view_bytes"] = self.keyframes.views_nbytes
        report["region_index_bytes"] = None if self.region is None else self.region.nbytes()
        return report

    # -- checkpoints ----------------------------------------------------------------------------

    def state_dict(self) -> dict:
        with self.lock:
            self._flush_log()
            return {
                "format": _CHECKPOINT_FORMAT, "version": _CHECKPOINT_VERSION,
                "config": self.config.to_dict(), "num_classes": self.num_classes,
                "map": self.map.state_dict(), "voxels": self.voxels.state_dict(),
                "keyframes": self.keyframes.state_dict(), "optimizer": self.optimizer.state_dict(),
                "generator": self.generator.get_state(), "iteration": self.iteration,
                "frames_added": self.frames_added, "last_frame_index": self.last_frame_index,
                "finished": self.finished, "loss_log": [dict(r) for r in self.loss_log],
                "frame_log": [dict(r) for r in self.frame_log], "timings": dict(self.timings),
                "insertion_frames": self.insertions.frames.clone(),
                "fusion": None if self.fusion is None else self.fusion.state_dict(),
                "region": None if self.region is None else self.region.state_dict(),
            }

    def load_state_dict(self, state: dict) -> None:
        """Become the checkpointed mapper. All or nothing: the state is loaded into a fresh mapper
        first, so a bad checkpoint leaves this one unchanged."""
        if not isinstance(state, dict) or state.get("format") != _CHECKPOINT_FORMAT:
            raise ValueError(f"not a {_CHECKPOINT_FORMAT} checkpoint")
        if state.get("version") != _CHECKPOINT_VERSION:
            raise ValueError(f"checkpoint version {state.get('version')!r}, this code reads {_CHECKPOINT_VERSION}")
        fresh = Mapper(MapperConfig.from_dict(state["config"]), self.device, self.prior_height,
                       int(state["num_classes"]))
        fresh.map.load_state_dict(state["map"])
        fresh.voxels.load_state_dict(state["voxels"])
        if "insertion_frames" in state:  # absent in older checkpoints: frames stay unknown
            fresh.insertions.load(state["insertion_frames"])
        if fresh.fusion is not None and state.get("fusion") is not None:  # absent: default variances
            fresh.fusion.load_state_dict(state["fusion"])
        if fresh.region is not None:  # absent (None) before issue 31: the index rebuilt from the map
            fresh.region.load_state_dict(state.get("region"))
        fresh.keyframes.load_state_dict(state["keyframes"])
        flags = fresh._optimizer_flags()  # this device's Adam, whichever device saved the state
        fresh.optimizer.load_state_dict({**state["optimizer"],
                                         "param_groups": [{**g, **flags} for g in state["optimizer"]["param_groups"]]})
        fresh.generator.set_state(state["generator"])
        fresh.iteration = int(state["iteration"])
        fresh.frames_added = int(state["frames_added"])
        fresh.last_frame_index = int(state["last_frame_index"])
        fresh.finished = bool(state.get("finished", False))
        fresh.loss_log = [dict(r) for r in state["loss_log"]]
        fresh.frame_log = [dict(r) for r in state["frame_log"]]
        fresh.timings = dict(state["timings"])
        with self.lock:
            self._optimizer_handle.remove()
            self.__dict__.update({k: v for k, v in fresh.__dict__.items() if k not in ("lock", "tile_size")})
            self.keyframes.prepare = self._prepare_view  # not the fresh mapper's

    @classmethod
    def from_state_dict(cls, state: dict, device="cpu", prior_height=None) -> "Mapper":
        if not isinstance(state, dict) or "config" not in state:
            raise ValueError(f"not a {_CHECKPOINT_FORMAT} checkpoint")
        mapper = cls(MapperConfig.from_dict(state["config"]), device=device, prior_height=prior_height,
                     num_classes=int(state.get("num_classes", NUM_CLASSES)))
        mapper.load_state_dict(state)
        return mapper

    def save_checkpoint(self, path) -> Path:
        """Write the whole mapper state atomically (a crash mid-write leaves the old checkpoint)."""
        return save_atomic(self.state_dict(), path)

    @classmethod
    def from_checkpoint(cls, path, device="cpu", prior_height=None) -> "Mapper":
        return cls.from_state_dict(load_checkpoint(path), device, prior_height)
