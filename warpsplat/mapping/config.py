"""Configuration of the incremental mapper: every tunable of the method, with its default, in one place."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from typing import Optional

from ..constants import (ACTIVE_CELL_SIZE, ACTIVE_RANGE_FACTOR, DSSIM_LAMBDA, KEYFRAME_DEVICE_BYTES, KNN_NEIGHBOURS,
                         MAPPING_MAX_DEPTH, SEMANTIC_PROB_EPS, STEREO_DISPARITY_SIGMA)


@dataclass
class LossConfig:
    """Weights and thresholds of :func:`total_loss`; a term whose weight is 0 is not computed."""

    rgb_weight: float = 1.0  # L1 + D-SSIM reconstruction
    dssim_lambda: float = DSSIM_LAMBDA  # (1 - lambda) L1 + lambda (1 - SSIM) / 2
    depth_weight: float = 1.0  # depth L1 / max depth on the dense mask
    # compare depth / alpha (what the evaluation reads), not the expected sum w_i z_i, which is short
    # of the surface wherever alpha < 1 and so pulls the means away from the camera: ``tiny``, ground
    # truth, plane depth, means step 1e-3: precision of the means 81.0% -> 83.8%, held-out depth MAE
    # 0.157 -> 0.135 m
    use_normalized_depth: bool = True
    empty_weight: float = 0.1  # mean(alpha^a) on the empty mask
    dense_weight: float = 0.1  # mean((1 - alpha)^a) on the dense mask
    alpha_exponent: float = 2.0  # a
    semantic_weight: float = 0.1  # NLL of the target class on the dense mask
    semantic_eps: float = SEMANTIC_PROB_EPS  # probabilities are clamped to [eps, 1]
    scale_ratio_weight: float = 1.0  # mean(relu(max_scale / min_scale - r))
    max_scale_ratio: float = 10.0  # r
    max_depth: float = MAPPING_MAX_DEPTH  # m, the mapping range of the masks

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "use_normalized_depth":
                if not isinstance(value, bool):
                    raise TypeError(f"LossConfig.{f.name} must be a bool, got {value!r}")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0 or value == float("inf"):
                raise ValueError(f"LossConfig.{f.name} must be a finite number >= 0, got {value!r}")
        if not 0.0 <= self.dssim_lambda <= 1.0:
            raise ValueError(f"LossConfig.dssim_lambda must lie in [0, 1], got {self.dssim_lambda}")
        for name in ("alpha_exponent", "max_depth", "semantic_eps"):
            if getattr(self, name) <= 0:
                raise ValueError(f"LossConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.semantic_eps >= 1.0:
            raise ValueError(f"LossConfig.semantic_eps must be < 1, got {self.semantic_eps}")


@dataclass
class LearningRates:
    """Adam step sizes per Gaussian attribute: 3DGS's defaults, but larger steps for means and scales,
    because an incremental mapper gives each Gaussian far fewer iterations than 3DGS's 30k.

    Tuned on the demo traverse (first 10 frames, every 2nd held out, 10 iterations a frame + 50 final;
    held-out depth MAE / PSNR): means 2e-4 -> 1e-3 -> 4e-3 (8e-3 no better) and log-scales 5e-3 -> 2e-2
    took 0.12 m / 20.5 dB to 0.063 m / 22.3 dB; larger opacity, colour or semantic steps did not help.
    On the whole traverse (16 frames mapped, 15 held out, 260 iterations) these rates with
    ``scale_factor`` 0.5 reach 0.065 m / 21.9 dB, against 0.160 m / 21.2 dB before the tuning.

    The means step was held at 1e-3, not 4e-3: the larger step bought novel-view depth by moving the
    means off the surface (F-score at 5 cm 22% against 45% with ground-truth depth). Now 3e-4 (issue
    10): Adam moves a mean about one step per iteration whatever the gradient's size, so the step sets
    the drift off the surface. ``tiny`` traverse, ground-truth depth, CLI defaults, every 2nd frame held
    out, plane depth and flat seeding: precision at 5 cm of the means 81.0% (1e-3), 98.7% (3e-4), 99.2%
    (1e-4), held-out depth MAE 0.157 / 0.156 / 0.159 m. Demo traverse (``warpsplat demo`` settings),
    SGBM depth: F-score 24.0% (3e-4) against 23.9% (1e-4), accuracy 10.60 / 10.62 cm; 3e-4 wins both.
    """

    means: float = 3.0e-4  # m; 3DGS: 1.6e-4 times the scene extent, ~1.6e-3 for a 10 m traverse
    quats: float = 1.0e-3
    log_scales: float = 2.0e-2
    opacity_logits: float = 5.0e-2
    colors: float = 2.5e-3
    semantic_logits: float = 1.0e-2


@dataclass
class PruneConfig:
    """Map management: no opacity reset, no split or clone; prune these."""

    # Gaussians fainter than this are removed. Demo traverse, SGBM depth (35 steps): 0.3 (0.2 with an
    # opacity step of 0.1) removes the floaters the views see through: accuracy 10.60 -> 10.33 (10.13)
    # cm, precision 44.3% -> 45.0% (45.5%), held-out depth MAE 0.51 -> 0.48 (0.45) m, but recall 16.5%
    # -> 16.2% (15.7%) and the F-score 24.0% -> 23.8% (23.3%), below the point cloud's 23.9%; 0.1 prunes
    # nothing more than 0.005 in that budget
    min_opacity: float = 0.005
    max_scale: float = 1.0  # m; Gaussians with a larger axis are removed
    # against the prior elevation model: nothing real lies under the ground, and nothing on the
    # scene stands higher than a lander above it
    dem_below_margin: float = 0.5  # m; removed when z < prior(x, y) - margin
    dem_above_margin: float = 8.0  # m; removed when z > prior(x, y) + margin
    every: int = 50  # optimiser iterations between prunes (0: only when asked and at the end)
    # px; at the end (``Mapper.finish``) the Gaussians that no held keyframe draws with at least this
    # blend weight summed over its pixels are removed, of those seeded by a keyframe still held
    # (``mapping.visibility``): seeds hidden behind the surface in every view (stereo smeared past a
    # rock's edge, seeds left under the drawn surface), which no loss can move or fade. 0: off.
    # Finished maps before / after (``benchmarks/bench_unseen_prune.py``): paper slice, SGBM + MANet,
    # 2.6 % removed: accuracy 2.51 -> 2.38 cm (point cloud 3.98), precision 88.8 -> 90.0 %, recall 85.27
    # -> 85.20 %, F 87.00 -> 87.54 %, height 1.82 -> 1.71 cm, DEM LAC 91.9 -> 92.4 %; ground-truth depth:
    # nothing removed. Demo, SGBM + gt labels: accuracy 6.38 -> 6.32 cm, precision 68.4 -> 69.1 %, but
    # recall 21.33 -> 21.08 %, F 32.51 -> 32.31 %, LAC 38.1 -> 37.7 % (hidden seeds near the surface the
    # demo's coarse stereo draws too near). Sparing the seeds a second view confirmed: slice accuracy
    # 2.44 cm, F 87.27 %, LAC 92.3 %; demo recall 21.27 %, F 32.48 %, LAC 37.9 %. 0.1 px: slice accuracy
    # 2.27 cm, recall 84.7 %, F 87.7 %; demo recall 20.5 %, F 31.8 %
    min_visibility: float = 0.03


@dataclass
class FusionConfig:
    """Multi-view depth fusion of the seeds (``warpsplat.mapping.fusion``, issue 18): each new frame
    moves the Gaussians it sees along its rays to the inverse-variance weighted depth, and removes those
    it sees through. Stereo depth noise: ``sigma_z = disparity_sigma z^2 / (f b)``, at least ``min_sigma``.

    Demo traverse, SGBM depth, every 5th frame held out, the front end alone (no optimiser steps): the
    seeds' error is their range (point cloud: precision 93 % under 3 m, 81 % at 3-5 m, 32-46 % beyond 5 m,
    where 86 % of its points lie). Fusion: accuracy 9.84 -> 6.98 cm, precision 46.4 -> 64.4 %, recall
    33.6 -> 33.5 %, F 39.0 -> 44.1 %, height error 12.6 -> 7.1 cm, 24 % fewer Gaussians.
    ``disparity_sigma`` 0.3 / 1.0: F 44.7 / 41.2 %, accuracy 7.17 / 7.81 cm; ``gate`` 2: F 44.6 %,
    accuracy 7.12 cm. SGBM's disparity error on that traverse: median 0.17-0.37 px, 68th percentile
    0.25-0.71 px. Removing what only one view supports or what stays uncertain (sigma > 0.5 m) at
    the end raised precision (62-64 %) but cost recall (29 / 18 %): not done.
    """

    enabled: bool = True
    # px; None: the depth source's own noise model (``for_depth_source``: ground truth 0, exact; SGBM, BM
    # and the learned models STEREO_DISPARITY_SIGMA), STEREO_DISPARITY_SIGMA where no source is named.
    # 0: exact depth: seeds keep their measured depth (variance 0) and min_sigma only gates the votes.
    # With ground-truth depth the stereo model's wide gates fused across depth edges (demo, front end:
    # accuracy 1.66 -> 2.39 cm, precision 100 -> 94.9 %)
    disparity_sigma: Optional[float] = None
    min_sigma: float = 0.01  # m
    gate: float = 3.0  # sigmas: agreement within, seen through beyond
    # removed with this many see-through votes and more of them than agreements (the seed's counts as
    # one), so 1 removes what 2 does
    cull_violations: int = 2
    # m; the optimiser moves a mean by var / (var + anchor_sigma^2) of its Adam step (``var`` its depth
    # variance): a seed of exact depth stays where it was measured, an uncertain one moves freely
    anchor_sigma: float = 0.01
    # an agreeing view's label (not sky) joins the Gaussian's semantic logits as a running mean over its
    # agreeing views (fusion.fuse_semantics); off: a Gaussian keeps its seed frame's label until the
    # optimiser's semantic loss moves it
    semantics: bool = True

    @property
    def stereo_sigma(self) -> float:
        """The disparity noise in force (px): the config's, else the stereo default."""
        return STEREO_DISPARITY_SIGMA if self.disparity_sigma is None else float(self.disparity_sigma)


def for_depth_source(config: "MapperConfig", depth_source: str) -> "MapperConfig":
    """``config`` for a run on ``depth_source``: a fusion noise left open (``disparity_sigma`` None) becomes
    the source's own (``DepthEstimator.disparity_sigma``: ground truth 0, exact); one set is kept."""
    from ..perception.depth import source_disparity_sigma

    if config.fusion.disparity_sigma is not None:
        return config
    return replace(config, fusion=replace(config.fusion, disparity_sigma=source_disparity_sigma(depth_source)))


@dataclass
class MapperConfig:
    """The method's settings. ``mode`` "sync" runs ``iterations_per_frame`` after every frame;
    "background" runs a worker thread that wakes every ``background_interval`` seconds."""

    voxel_size: float = 0.05  # m; one new Gaussian per voxel never seen before
    max_depth: float = MAPPING_MAX_DEPTH  # m; the mapping range (the dense/empty masks)
    pixel_stride: int = 1  # back-project every n-th pixel in x and y
    knn: int = KNN_NEIGHBOURS  # neighbours that size a new Gaussian
    # initial sigma = factor * mean distance to the k nearest neighbours. An isotropic blob seeded on
    # ground seen at a grazing angle renders it too near by about sigma * depth / camera height, so
    # smaller is better for depth, until holes open: on the demo traverse 0.5 nearly halved the held-out
    # depth error of 1.0 (0.12 m against 0.21 m), raised PSNR and made an iteration ~10% faster; 0.3
    # lost PSNR and coverage
    scale_factor: float = 0.5
    min_initial_scale: float = 1.0e-3  # m
    # depth the renderer draws (and the losses and the evaluation read): "plane" = where each pixel's
    # ray meets the Gaussian's plane (normal = its shortest axis), "center" = its centre's depth (3DGS).
    # The centre depth draws ground seen at a grazing angle too near (-25 cm at 4-6 m on ``tiny`` right
    # after seeding) and the depth loss then pulls the means under the ground. Measured together with
    # flat seeding (below; plane depth needs a shortest axis, flat seeding needs plane depth to draw
    # a disc's depth right), with the means step at 1e-3: ``tiny``, ground truth, precision of the
    # means 56.9% -> 81.0%, accuracy 4.89 -> 3.67 cm, held-out depth MAE 0.203 -> 0.157 m
    depth_mode: str = "plane"
    # new Gaussians are seeded as flat discs along the depth image's normal (normal_offset: the pixel
    # distance of the neighbour differences, 0 = isotropic blobs), their thin axis flat_ratio times the
    # in-plane sigma (0.1: at the scale-ratio loss's bound of 10); pixels without a normal (all
    # neighbours without depth) stay isotropic, and an isotropic Gaussian draws its centre depth.
    # Demo, SGBM depth: offset 4 against 2 changed little (F-score 24.1% / 24.0%, views the same)
    normal_offset: int = 2
    flat_ratio: float = 0.1
    # new Gaussians are seeded only from pixels nearer than this (m; the losses still use max_depth),
    # so that a voxel first seen from afar is seeded later from nearer, where stereo depth is more
    # precise. Off (= max_depth): on the demo traverse 10 m raised SGBM precision (44.3% -> 48.6%) but
    # lost recall (16.5% -> 12.9%, F-score 24.0% -> 20.4%; with ground truth F 47.6% -> 29.6%)
    seed_max_depth: float = MAPPING_MAX_DEPTH
    # a voxel seen before but holding no Gaussian now (fusion moved its Gaussian into a neighbour, or a
    # prune removed it) is seeded again from the next frame that sees a surface in it. Demo (demo
    # settings), SGBM depth, gt labels: recall 16.7 -> 21.3 % (point cloud 16.4), F 26.5 -> 32.5 % (23.9),
    # accuracy 7.23 -> 6.38 cm (10.73), precision 63.6 -> 68.4 %, height error 7.55 -> 6.25 cm, 36k -> 56k
    # Gaussians; ground-truth depth: the same map (exact seeds do not move; recall 31.1 %, F 47.4 %)
    reseed_empty: bool = True
    initial_opacity: float = 0.5
    semantic_init_logit: float = 3.0  # a label l becomes logits (L at l, 0 elsewhere)
    mode: str = "sync"
    iterations_per_frame: int = 10
    background_interval: float = 0.05  # s between the worker's bursts
    background_iterations: int = 1  # iterations per burst
    final_iterations: int = 100  # after the traverse
    views_per_iteration: int = 1  # keyframes rendered and summed into one step
    keyframe_capacity: int = 64
    keyframe_recent_window: int = 8
    keyframe_recent_prob: float = 0.5
    keyframe_device_bytes: int = KEYFRAME_DEVICE_BYTES  # prepared keyframes kept on the map's device (0: none)
    seed: int = 0
    # the active region (issue 31, ``mapping.active_region``): an iteration renders and Adam steps only the
    # Gaussians whose ground cell (active_cell_size m squares) lies within active_range m (x, y; None:
    # ACTIVE_RANGE_FACTOR * max_depth) of a drawn keyframe's camera, the rest untouched (masked Adam,
    # ``mapping.masked_adam``); fusion and pruning look at that region too. Off: every iteration projects
    # and steps the whole map (its cost grows with the map)
    active_region: bool = False
    # ... and of those, only the cells not wholly outside the drawn keyframe's frustum: its wedge on the
    # ground (``active_region.view_wedge``: a view culls what lies behind or beside it, so leaving those rows
    # out changes none of its renders) and its far plane at max_depth z-depth (``active_region.far_plane``:
    # the view scores no surface beyond it)
    active_frustum: bool = True
    active_range: Optional[float] = None
    active_cell_size: float = ACTIVE_CELL_SIZE
    lr: LearningRates = field(default_factory=LearningRates)
    loss: LossConfig = field(default_factory=LossConfig)
    prune: PruneConfig = field(default_factory=PruneConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)

    def __post_init__(self):
        if self.mode not in ("sync", "background"):
            raise ValueError(f"MapperConfig.mode must be 'sync' or 'background', got {self.mode!r}")
        for name in ("voxel_size", "max_depth", "seed_max_depth", "scale_factor", "min_initial_scale",
                     "background_interval"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < float("inf"):
                raise ValueError(f"MapperConfig.{name} must be a positive finite number, got {v!r}")
        for name in ("pixel_stride", "knn", "keyframe_capacity", "keyframe_recent_window", "views_per_iteration",
                     "background_iterations"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"MapperConfig.{name} must be an int >= 1, got {v!r}")
        for name in ("iterations_per_frame", "final_iterations", "keyframe_device_bytes"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"MapperConfig.{name} must be an int >= 0, got {v!r}")
        for name in ("active_region", "active_frustum"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"MapperConfig.{name} must be True or False, got {getattr(self, name)!r}")
        for name in ("active_range", "active_cell_size"):
            v = getattr(self, name)
            if name == "active_range" and v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < float("inf"):
                raise ValueError(f"MapperConfig.{name} must be a positive finite number, got {v!r}")
        if not isinstance(self.reseed_empty, bool):
            raise ValueError(f"MapperConfig.reseed_empty must be True or False, got {self.reseed_empty!r}")
        if self.depth_mode not in ("plane", "center"):
            raise ValueError(f"MapperConfig.depth_mode must be 'plane' or 'center', got {self.depth_mode!r}")
        if isinstance(self.normal_offset, bool) or not isinstance(self.normal_offset, int) or self.normal_offset < 0:
            raise ValueError(f"MapperConfig.normal_offset must be an int >= 0, got {self.normal_offset!r}")
        ratio = self.flat_ratio
        if isinstance(ratio, bool) or not isinstance(ratio, (int, float)) or not 0 < ratio <= 1:
            raise ValueError(f"MapperConfig.flat_ratio must lie in (0, 1], got {self.flat_ratio!r}")
        if not 0 < self.initial_opacity < 1:
            raise ValueError(f"MapperConfig.initial_opacity must lie in (0, 1), got {self.initial_opacity!r}")
        fu = self.fusion
        for name in ("disparity_sigma", "min_sigma", "gate", "anchor_sigma"):
            v = getattr(fu, name)
            if name == "disparity_sigma" and v is None:  # the depth source's
                continue
            zero_ok = name == "disparity_sigma"  # 0: exact depth
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 < v < float("inf") or (zero_ok and v == 0)):
                kind = "a finite number >= 0" if zero_ok else "a positive finite number"
                raise ValueError(f"MapperConfig.fusion.{name} must be {kind}, got {v!r}")
        if isinstance(fu.cull_violations, bool) or not isinstance(fu.cull_violations, int) or fu.cull_violations < 1:
            raise ValueError(f"MapperConfig.fusion.cull_violations must be an int >= 1, got {fu.cull_violations!r}")
        for name in ("enabled", "semantics"):
            if not isinstance(getattr(fu, name), bool):
                raise ValueError(f"MapperConfig.fusion.{name} must be True or False, got {getattr(fu, name)!r}")
        mv = self.prune.min_visibility
        if isinstance(mv, bool) or not isinstance(mv, (int, float)) or not 0 <= mv < float("inf"):
            raise ValueError(f"MapperConfig.prune.min_visibility must be a finite number >= 0 (px), got {mv!r}")
        if self.loss.max_depth != self.max_depth:
            self.loss = LossConfig(**{**asdict(self.loss), "max_depth": self.max_depth})

    @property
    def reach(self) -> float:
        """m (x, y) from a drawn keyframe's camera within which the active region takes a cell."""
        return ACTIVE_RANGE_FACTOR * self.max_depth if self.active_range is None else float(self.active_range)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "MapperConfig":
        d = dict(d)
        nested = {"lr": LearningRates, "loss": LossConfig, "prune": PruneConfig, "fusion": FusionConfig}
        for key, kind in nested.items():
            if isinstance(d.get(key), dict):
                d[key] = kind(**d[key])
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown MapperConfig fields: {sorted(unknown)}")
        return cls(**d)
