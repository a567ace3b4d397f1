"""The Gaussian map: growable per-Gaussian parameters on one device, with prune, memory report,
checkpoints and the standard 3DGS PLY export.

Storage: every attribute is a leaf ``torch.nn.Parameter`` of ``len(map)`` rows that is a view of a
larger buffer (capacity grows by ``MAP_GROWTH_FACTOR`` when full), so appending thousands of small
batches costs amortised O(1) per row instead of a full copy per batch. ``add`` and ``prune`` replace
the Parameter objects (their shapes change); an optimiser follows through :func:`attach_optimizer`,
which moves its per-row state (Adam's moments) along with the rows. Old Parameter objects are stale
after a change: fetch ``map.means`` etc. again. The map does not lock; a caller that optimises in a
background thread serialises ``add``/``prune`` against forward/backward/step itself.

Colours are stored **raw**: linear RGB in ``[0, 1]`` (not a logit). A logit parametrisation slows the
darkest and brightest colours (sigmoid' -> 0), which lunar images are full of; raw colours get the
same step everywhere, and :meth:`GaussianMap.clamp_colors_` projects them back into ``[0, 1]`` after an
optimiser step. The PLY export writes ``f_dc = (rgb - 0.5) / SH_C0`` (what 3DGS viewers invert).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np
import torch
from torch.utils.hooks import RemovableHandle

from ..constants import INITIAL_OPACITY, MAP_GROWTH_FACTOR, MAP_MIN_CAPACITY, NUM_CLASSES, SH_C0, SKY
from ..ply import read_ply, write_ply

PARAM_NAMES = ("means", "quats", "log_scales", "opacity_logits", "colors", "semantic_logits")
_FORMAT = "warpsplat.GaussianMap"
_VERSION = 1


# ---------------------------------------------------------------------------------------------
# Rows with spare capacity (shared by the map, the point cloud and the optimiser-state remap)
# ---------------------------------------------------------------------------------------------


def row_capacity(t: torch.Tensor) -> int:
    """How many rows ``t``'s storage holds from ``t``'s first row (``t`` contiguous).  # t [N, ...]"""
    row_numel = math.prod(t.shape[1:])
    if row_numel == 0:
        return t.shape[0]
    return (t.untyped_storage().nbytes() // t.element_size() - t.storage_offset()) // row_numel


def _headroom(rows: int) -> int:
    return max(MAP_MIN_CAPACITY, math.ceil(MAP_GROWTH_FACTOR * rows))


def resize_rows(t: torch.Tensor, rows: int) -> torch.Tensor:
    """A detached ``[rows, ...]`` tensor whose first ``min(rows, len(t))`` rows are ``t``'s.

    Reuses ``t``'s storage (no copy) when it has room; otherwise allocates ``MAP_GROWTH_FACTOR`` times
    the rows (at least ``MAP_MIN_CAPACITY``) and copies. Rows past ``len(t)`` are uninitialised.
    """
    t = t.detach()
    tail = tuple(t.shape[1:])
    if t.is_contiguous() and rows <= row_capacity(t):
        strides = t.new_empty((0, *tail)).stride()
        return t.as_strided((rows, *tail), strides, t.storage_offset())
    buf = t.new_empty((_headroom(rows), *tail))
    n = min(rows, t.shape[0])
    buf[:n].copy_(t[:n])
    return buf[:rows]


def select_rows(t: torch.Tensor, keep: torch.Tensor) -> torch.Tensor:
    """``t[keep]`` for ``keep [N]`` bool or ``[M]`` int64 row indices (on any device)."""
    keep = keep.to(t.device)
    return t[keep] if keep.dtype == torch.bool else t.index_select(0, keep)


def compact_rows(t: torch.Tensor, keep: Optional[torch.Tensor] = None) -> torch.Tensor:
    """A fresh detached copy of ``t[keep]`` (all rows when ``keep`` is None) with spare capacity.

    ``t [N, ...]``, ``keep [N]`` bool or ``[M]`` int64 row indices -> ``[M, ...]``. Never writes into
    ``t``'s storage, so tensors that still alias ``t`` (an old Parameter saved by autograd) keep their
    values. Indices gather without the host sync a boolean mask costs on CUDA (its nonzero).
    """
    t = t.detach()
    src = t if keep is None else select_rows(t, keep)
    buf = t.new_empty((_headroom(src.shape[0]), *t.shape[1:]))
    buf[: src.shape[0]].copy_(src)
    return buf[: src.shape[0]]


def memory_report_of(tensors: dict, item: str) -> dict:
    """Bytes and value count per attribute, their total and bytes per row (``item`` names a row).

    Returns ``{"num_<item>s", "attributes": {name: {"shape", "dtype", "count", "bytes"}},
    "total_bytes", "bytes_per_<item>", "allocated_bytes"}``; ``count`` is the number of stored values,
    ``allocated_bytes`` what the buffers hold including their spare capacity.
    """
    rows = {int(t.shape[0]) for t in tensors.values()}
    n = rows.pop() if len(rows) == 1 else 0
    attributes = {
        name: {
            "shape": list(t.shape),
            "dtype": str(t.dtype).replace("torch.", ""),
            "count": t.numel(),
            "bytes": t.numel() * t.element_size(),
        }
        for name, t in tensors.items()
    }
    total = sum(a["bytes"] for a in attributes.values())
    return {
        f"num_{item}s": n,
        "attributes": attributes,
        "total_bytes": total,
        f"bytes_per_{item}": total / n if n else 0.0,
        "allocated_bytes": sum(row_capacity(t) * math.prod(t.shape[1:]) * t.element_size()
                               for t in tensors.values()),
    }


# ---------------------------------------------------------------------------------------------
# Input validation
# ---------------------------------------------------------------------------------------------


def _shape(x) -> str:
    return str(tuple(x.shape)) if hasattr(x, "shape") else type(x).__name__


def check_rows(name: str, x, rows: Optional[int], tail: tuple, floating: bool = True) -> torch.Tensor:
    """``x`` as a detached tensor of shape ``(rows, *tail)`` (rows taken from ``x`` when None).

    Raises ``TypeError`` for a non-tensor or a wrong dtype kind, ``ValueError`` for a wrong shape or
    (floating point) non-finite values; every message names ``name``.
    """
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if floating and not x.dtype.is_floating_point:
        raise TypeError(f"{name} must be a floating-point tensor, got {x.dtype}")
    if not floating and (x.dtype.is_floating_point or x.dtype.is_complex or x.dtype == torch.bool):
        raise TypeError(f"{name} must be an integer tensor, got {x.dtype}")
    want_rows = rows if rows is not None else (x.shape[0] if x.dim() >= 1 else -1)
    if tuple(x.shape) != (want_rows, *tail):
        want = ", ".join(["N" if rows is None else str(rows), *map(str, tail)])
        raise ValueError(f"{name} must have shape [{want}], got {_shape(x)}")
    x = x.detach()
    if floating and not torch.isfinite(x).all():
        raise ValueError(f"{name} contains non-finite values")
    return x


def check_unit_interval(name: str, x: torch.Tensor) -> None:
    """Raise ``ValueError`` naming ``name`` unless every value of ``x`` lies in ``[0, 1]``."""
    if x.numel() and (x.min() < 0 or x.max() > 1):
        raise ValueError(f"{name} must lie in [0, 1], got values in [{x.min().item():.4g}, {x.max().item():.4g}]")


def colors_to_uint8(colors: torch.Tensor) -> torch.Tensor:
    """Float colours in ``[0, 1]`` (clamped) to uint8 by rounding.  # [N, 3] -> [N, 3]"""
    return (colors.detach().clamp(0.0, 1.0) * 255.0).round().to(torch.uint8)


def write_points_ply(path, xyz: torch.Tensor, rgb: torch.Tensor, labels: torch.Tensor) -> None:
    """Coloured, labelled point cloud PLY: ``x y z`` float, ``red green blue`` uchar, ``label`` uchar.

    ``xyz [N, 3]`` float, ``rgb [N, 3]`` uint8, ``labels [N]`` integer (< 256).
    """
    xyz = xyz.detach().cpu().numpy().astype(np.float32)
    rgb = rgb.detach().cpu().numpy().astype(np.uint8)
    columns = {"x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2],
               "red": rgb[:, 0], "green": rgb[:, 1], "blue": rgb[:, 2],
               "label": labels.detach().cpu().numpy().astype(np.uint8)}
    write_ply(path, columns)


SPLAT_PROPERTIES = ("x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2",
                    "rot_0", "rot_1", "rot_2", "rot_3")  # what every 3DGS PLY holds (nx..nz, f_rest_* optional)


def surface_class(scores: torch.Tensor) -> torch.Tensor:
    """The class of a map element (or a rendered surface pixel) from its class scores ``[..., K]``
    (logits or probabilities): the argmax over the last dimension, and with the project's classes
    (``K == NUM_CLASSES``) the best of the surface classes, never sky. (A map holds surfaces. No frame
    seeds, votes or renders sky onto a Gaussian, but where the views disagree every surface class's
    logit can fall below the sky logit a Gaussian started with: 13 of 54k Gaussians on the demo's
    SGBM + MANet map, each entering the 3-D mIoU as a sky class of IoU 0.)  # [...] int64"""
    if scores.shape[-1] == NUM_CLASSES:
        sky = torch.tensor([SKY], device=scores.device)
        scores = scores.index_fill(-1, sky, -math.inf)
    return scores.argmax(dim=-1)


def read_map_ply(path) -> dict:
    """The Gaussians of a 3DGS PLY (ours or another tool's; SH degree 0 is used, ``f_rest_*`` ignored) in
    the map's parametrisation, float64 CPU tensors: ``means [N, 3]``, ``quats [N, 4]`` (w, x, y, z from
    ``rot_0..3``), ``log_scales [N, 3]``, ``opacity_logits [N]``, ``colors [N, 3]`` (``f_dc * SH_C0 + 0.5``
    clamped to ``[0, 1]``), ``semantic_logits [N, K]`` (None without ``sem_*``), ``labels [N]`` int64
    (:func:`surface_class` of ``sem_*``, else the ``label`` column, else None) and ``columns`` (every
    property as read, e.g. ``frame``). The one reader of map PLYs (the map, the products, the viewer); ValueError naming the file."""
    try:
        cols = read_ply(path)
    except (UnicodeDecodeError, KeyError, IndexError) as exc:
        raise ValueError(f"{path}: not a readable 3DGS PLY ({exc})") from exc
    missing = [name for name in SPLAT_PROPERTIES if name not in cols]
    if missing:
        raise ValueError(f"{path}: not a 3DGS PLY, missing properties {missing}")

    def stack(names):
        return torch.from_numpy(np.stack([cols[name].astype(np.float64) for name in names], axis=1))

    num_classes = sum(1 for name in cols if name.startswith("sem_"))
    sem_names = [f"sem_{k}" for k in range(num_classes)]
    if any(name not in cols for name in sem_names):
        raise ValueError(f"{path}: semantic properties must be sem_0..sem_{num_classes - 1}")
    semantic = stack(sem_names) if num_classes else None
    if semantic is not None:
        labels = surface_class(semantic)
    elif "label" in cols:
        labels = torch.from_numpy(cols["label"].astype(np.int64))
    else:
        labels = None
    return {"means": stack(["x", "y", "z"]), "quats": stack(["rot_0", "rot_1", "rot_2", "rot_3"]),
            "log_scales": stack(["scale_0", "scale_1", "scale_2"]),
            "opacity_logits": torch.from_numpy(cols["opacity"].astype(np.float64)),
            "colors": (stack(["f_dc_0", "f_dc_1", "f_dc_2"]) * SH_C0 + 0.5).clamp(0.0, 1.0),
            "semantic_logits": semantic, "labels": labels, "columns": cols}


# ---------------------------------------------------------------------------------------------
# Change events and the optimiser-state remap
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MapChange:
    """What a resize hook learns: ``new`` rows are ``old[keep]`` (all of ``old`` when ``keep`` is
    None) followed by appended rows; ``reset`` means the contents were replaced (load) and no row
    carries over."""

    old: dict  # name -> the stale nn.Parameter
    new: dict  # name -> the nn.Parameter now in the map
    keep: Optional[torch.Tensor] = None  # [M] int64: the old rows kept, in order (or [N_old] bool)
    reset: bool = False


def remap_optimizer_state(optimizer: torch.optim.Optimizer, old: torch.Tensor, new: torch.Tensor,
                          keep: Optional[torch.Tensor] = None, reset: bool = False) -> bool:
    """Put ``new`` in place of ``old`` in ``optimizer`` and move its per-row state along.

    Per-row state is every state tensor shaped like ``old`` (Adam/AdamW ``exp_avg``, ``exp_avg_sq``,
    ``max_exp_avg_sq``; SGD ``momentum_buffer``): its rows become ``state[keep]`` followed by zeros for
    appended rows (they start with no history, as in 3DGS densification); masked Adam's per-row step
    counts ``row_step [N]`` move alike, appended rows taking ``step`` (``masked_adam``); other state
    (``step``) is kept. Appending reuses the state's spare capacity, so it is amortised O(1) per row. ``reset``
    drops the state (re-initialised lazily by the optimiser). Returns False when ``old`` is not one
    of the optimiser's parameters (nothing changes).
    """
    found = False
    for group in optimizer.param_groups:
        params = group["params"]
        for i, p in enumerate(params):
            if p is old:
                params[i] = new
                found = True
    if not found:
        return False
    state = optimizer.state.pop(old, None)
    if state is None or reset:
        return True
    moved = {}
    for key, value in state.items():
        row_step = key == "row_step"  # masked Adam's per-row step counts [N]: new rows take the tensor's count
        if torch.is_tensor(value) and (value.shape == old.shape or row_step):
            kept = value if keep is None else compact_rows(value, keep)
            value = resize_rows(kept, new.shape[0])
            if row_step:
                value[kept.shape[0]:] = state["step"].to(value)
            else:
                value[kept.shape[0]:].zero_()
        moved[key] = value
    optimizer.state[new] = moved
    return True


def attach_optimizer(gmap: "GaussianMap", optimizer: torch.optim.Optimizer) -> RemovableHandle:
    """Keep ``optimizer`` (built over some of ``gmap``'s parameters) in step with every add, prune and
    load of ``gmap``. Returns a handle; ``handle.remove()`` detaches it."""

    def follow(change: MapChange) -> None:
        for name in PARAM_NAMES:
            remap_optimizer_state(optimizer, change.old[name], change.new[name], change.keep, change.reset)

    return gmap.add_change_hook(follow)


# ---------------------------------------------------------------------------------------------
# The map
# ---------------------------------------------------------------------------------------------


class GaussianMap:
    """Semantic 3D Gaussians on one device.

    Attributes (``nn.Parameter``, ``N = len(map)`` rows): ``means [N, 3]`` (m, world),
    ``quats [N, 4]`` (w, x, y, z; stored as given, the renderer normalises), ``log_scales [N, 3]``,
    ``opacity_logits [N]``, ``colors [N, 3]`` (raw linear RGB in ``[0, 1]``), ``semantic_logits [N, K]``.
    """

    def __init__(self, num_classes: int = NUM_CLASSES, device="cpu", dtype: torch.dtype = torch.float32):
        if not isinstance(num_classes, int) or isinstance(num_classes, bool) or not 1 <= num_classes <= 256:
            raise ValueError(f"num_classes must be an int in [1, 256], got {num_classes!r}")
        if dtype not in (torch.float32, torch.float64):
            raise TypeError(f"dtype must be torch.float32 or torch.float64, got {dtype}")
        self.num_classes = num_classes
        self.device = torch.device(device)
        self.dtype = dtype
        self._hooks: OrderedDict = OrderedDict()
        empty = {name: torch.empty((MAP_MIN_CAPACITY, *self._tail(name)), device=self.device, dtype=dtype)[:0]
                 for name in PARAM_NAMES}
        self._params = {name: torch.nn.Parameter(t) for name, t in empty.items()}

    # -- access ---------------------------------------------------------------------------------

    def _tail(self, name: str) -> tuple:
        return {"means": (3,), "quats": (4,), "log_scales": (3,), "opacity_logits": (),
                "colors": (3,), "semantic_logits": (self.num_classes,)}[name]

    def __len__(self) -> int:
        return int(self._params["means"].shape[0])

    @property
    def capacity(self) -> int:
        """Rows the current buffers hold before the next reallocation."""
        return min(row_capacity(p) for p in self._params.values())

    means = property(lambda self: self._params["means"])
    quats = property(lambda self: self._params["quats"])
    log_scales = property(lambda self: self._params["log_scales"])
    opacity_logits = property(lambda self: self._params["opacity_logits"])
    colors = property(lambda self: self._params["colors"])
    semantic_logits = property(lambda self: self._params["semantic_logits"])

    def named_parameters(self) -> dict:
        """``{name: nn.Parameter}`` in ``PARAM_NAMES`` order (the current objects)."""
        return dict(self._params)

    def parameters(self) -> list:
        return list(self._params.values())

    def add_change_hook(self, hook: Callable[[MapChange], None]) -> RemovableHandle:
        """Call ``hook(MapChange)`` after every add, prune and load (see :func:`attach_optimizer`)."""
        handle = RemovableHandle(self._hooks)
        self._hooks[handle.id] = hook
        return handle

    # -- changes --------------------------------------------------------------------------------

    def _install(self, rows: dict, keep: Optional[torch.Tensor] = None, reset: bool = False) -> None:
        """Wrap ``rows`` as the new Parameters (carrying requires_grad and pending grads), call hooks."""
        old = self._params
        new = {}
        for name in PARAM_NAMES:
            p = torch.nn.Parameter(rows[name], requires_grad=old[name].requires_grad)
            grad = old[name].grad
            if grad is not None and not reset:
                grad = grad if keep is None else select_rows(grad, keep)
                pad = grad.new_zeros((p.shape[0] - grad.shape[0], *grad.shape[1:]))
                p.grad = torch.cat([grad, pad])
            new[name] = p
        self._params = new
        change = MapChange(old=old, new=new, keep=keep, reset=reset)
        for hook in list(self._hooks.values()):
            hook(change)

    def add(self, means: torch.Tensor, colors: torch.Tensor, log_scales: torch.Tensor,
            semantic_logits: torch.Tensor, opacity_logits=None, quats: Optional[torch.Tensor] = None) -> range:
        """Append ``n`` Gaussians; returns their index range ``range(len_before, len_before + n)``.

        ``means [n, 3]``, ``colors [n, 3]`` in ``[0, 1]``, ``log_scales [n, 3]``, ``semantic_logits [n, K]``,
        ``opacity_logits`` a float or ``[n]`` (default ``logit(INITIAL_OPACITY)``), ``quats [n, 4]``
        (w, x, y, z; default identity; must be non-zero). Inputs are copied to the map's device/dtype.
        """
        means = check_rows("means", means, None, (3,))
        n = means.shape[0]
        values = {
            "means": means,
            "colors": check_rows("colors", colors, n, (3,)),
            "log_scales": check_rows("log_scales", log_scales, n, (3,)),
            "semantic_logits": check_rows("semantic_logits", semantic_logits, n, (self.num_classes,)),
            "opacity_logits": self._opacity_rows(opacity_logits, n),
            "quats": self._quat_rows(quats, n),
        }
        check_unit_interval("colors", values["colors"])
        start = len(self)
        if n == 0:
            return range(start, start)
        rows = {}
        with torch.no_grad():
            for name in PARAM_NAMES:
                buf = resize_rows(self._params[name], start + n)
                buf[start:].copy_(values[name].to(device=self.device, dtype=self.dtype))
                rows[name] = buf
        self._install(rows)
        return range(start, start + n)

    def _opacity_rows(self, opacity_logits, n: int) -> torch.Tensor:
        if opacity_logits is None:
            opacity_logits = math.log(INITIAL_OPACITY / (1.0 - INITIAL_OPACITY))
        if isinstance(opacity_logits, (int, float)) and not isinstance(opacity_logits, bool):
            if not math.isfinite(opacity_logits):
                raise ValueError(f"opacity_logits must be finite, got {opacity_logits}")
            return torch.full((n,), float(opacity_logits), dtype=self.dtype)
        return check_rows("opacity_logits", opacity_logits, n, ())

    def _quat_rows(self, quats, n: int) -> torch.Tensor:
        if quats is None:
            identity = torch.zeros((n, 4), dtype=self.dtype)
            identity[:, 0] = 1.0
            return identity
        quats = check_rows("quats", quats, n, (4,))
        if n and quats.norm(dim=1).min() <= 1e-12:
            raise ValueError("quats must be non-zero quaternions (w, x, y, z)")
        return quats

    def prune(self, keep_mask: torch.Tensor) -> int:
        """Keep the rows where ``keep_mask [N]`` (bool) is True, in order; returns how many were removed."""
        if not isinstance(keep_mask, torch.Tensor) or keep_mask.dtype != torch.bool:
            raise TypeError(f"keep_mask must be a bool tensor, got {getattr(keep_mask, 'dtype', type(keep_mask).__name__)}")
        if tuple(keep_mask.shape) != (len(self),):
            raise ValueError(f"keep_mask must have shape [{len(self)}], got {_shape(keep_mask)}")
        # one nonzero (one host sync) for every attribute, its gradient and each optimiser state
        keep = torch.nonzero(keep_mask.detach().to(self.device)).squeeze(1)
        removed = len(self) - keep.shape[0]
        if removed == 0:
            return 0
        with torch.no_grad():
            rows = {name: compact_rows(p, keep) for name, p in self._params.items()}
        self._install(rows, keep=keep)
        return removed

    def clamp_colors_(self) -> None:
        """Project colours back into ``[0, 1]`` in place (call after an optimiser step)."""
        with torch.no_grad():
            self._params["colors"].clamp_(0.0, 1.0)

    # -- reports --------------------------------------------------------------------------------

    def memory_report(self) -> dict:
        """Bytes and count per attribute, total and bytes per Gaussian (see :func:`memory_report_of`)."""
        return memory_report_of({n: p.detach() for n, p in self._params.items()}, "gaussian")

    def labels(self) -> torch.Tensor:
        """Each Gaussian's class: :func:`surface_class` of its semantic logits.  # [N] int64"""
        return surface_class(self._params["semantic_logits"].detach())

    # -- checkpoints ----------------------------------------------------------------------------

    def state_dict(self) -> dict:
        """A self-contained copy: ``{"format", "version", "num_classes", "params": {name: tensor}}``."""
        return {"format": _FORMAT, "version": _VERSION, "num_classes": self.num_classes,
                "params": {name: p.detach().clone() for name, p in self._params.items()}}

    def load_state_dict(self, state: dict) -> None:
        """Replace the contents by ``state`` (from :meth:`state_dict`). Hooks see a reset: an attached
        optimiser keeps the new Parameters but starts their state afresh (load its own state after)."""
        if not isinstance(state, dict) or state.get("format") != _FORMAT:
            raise ValueError(f"state must be a {_FORMAT} state dict")
        if state.get("version") != _VERSION:
            raise ValueError(f"state has version {state.get('version')!r}, this code reads {_VERSION}")
        if state.get("num_classes") != self.num_classes:
            raise ValueError(f"state has num_classes {state.get('num_classes')!r}, this map {self.num_classes}")
        params = state.get("params")
        if not isinstance(params, dict) or set(params) != set(PARAM_NAMES):
            raise ValueError(f"state['params'] must hold exactly {PARAM_NAMES}")
        n = check_rows("state['params']['means']", params["means"], None, (3,)).shape[0]
        rows = {}
        for name in PARAM_NAMES:
            t = check_rows(f"state['params'][{name!r}]", params[name], n, self._tail(name))
            rows[name] = compact_rows(t.to(device=self.device, dtype=self.dtype))
        self._install(rows, reset=True)

    @classmethod
    def from_state_dict(cls, state: dict, device="cpu", dtype: torch.dtype = torch.float32) -> "GaussianMap":
        if not isinstance(state, dict) or "num_classes" not in state:
            raise ValueError(f"state must be a {_FORMAT} state dict")
        gmap = cls(num_classes=state["num_classes"], device=device, dtype=dtype)
        gmap.load_state_dict(state)
        return gmap

    def save(self, path) -> None:
        """Native checkpoint (``torch.save`` of :meth:`state_dict` on the CPU)."""
        state = self.state_dict()
        state["params"] = {name: t.cpu() for name, t in state["params"].items()}
        torch.save(state, Path(path))

    @classmethod
    def load(cls, path, device="cpu", dtype: torch.dtype = torch.float32) -> "GaussianMap":
        """A map from a :meth:`save` checkpoint."""
        return cls.from_state_dict(torch.load(Path(path), map_location="cpu", weights_only=True), device, dtype)

    # -- PLY ------------------------------------------------------------------------------------

    def ply_columns(self) -> dict:
        """The standard 3DGS vertex properties (SH degree 0), then ``sem_0..sem_{K-1}`` and ``label``."""
        p = {name: t.detach().cpu().to(torch.float64).numpy() for name, t in self._params.items()}
        f32 = np.float32
        cols = {"x": p["means"][:, 0], "y": p["means"][:, 1], "z": p["means"][:, 2]}
        cols.update({axis: np.zeros(len(self), f32) for axis in ("nx", "ny", "nz")})
        cols.update({f"f_dc_{i}": (p["colors"][:, i] - 0.5) / SH_C0 for i in range(3)})
        cols["opacity"] = p["opacity_logits"]
        cols.update({f"scale_{i}": p["log_scales"][:, i] for i in range(3)})
        cols.update({f"rot_{i}": p["quats"][:, i] for i in range(4)})
        cols.update({f"sem_{k}": p["semantic_logits"][:, k] for k in range(self.num_classes)})
        cols = {name: np.asarray(c, dtype=f32) for name, c in cols.items()}
        cols["label"] = self.labels().cpu().numpy().astype(np.uint8)
        return cols

    def export_ply(self, path) -> None:
        """Write the map as a 3DGS PLY that common viewers open (opacity as logit, scales as log)."""
        write_ply(path, self.ply_columns())

    @classmethod
    def load_ply(cls, path, device="cpu", dtype: torch.dtype = torch.float32) -> "GaussianMap":
        """The map of a 3DGS PLY, read by :func:`read_map_ply`; a file without ``sem_*`` gets
        ``NUM_CLASSES`` zero logits (uniform)."""
        return cls.from_map_rows(read_map_ply(path), device, dtype)

    @classmethod
    def from_map_rows(cls, rows: dict, device="cpu", dtype: torch.dtype = torch.float32) -> "GaussianMap":
        """The map of :func:`read_map_ply`'s rows; without ``semantic_logits``, ``NUM_CLASSES`` zero logits."""
        if rows["semantic_logits"] is None:
            rows["semantic_logits"] = torch.zeros((len(rows["means"]), NUM_CLASSES), dtype=torch.float64)
        gmap = cls(num_classes=rows["semantic_logits"].shape[1], device=device, dtype=dtype)
        gmap.add(**{name: rows[name] for name in PARAM_NAMES})
        return gmap

    def export_points_ply(self, path) -> None:
        """Write the means as a coloured, labelled point cloud (x, y, z, red, green, blue, label)."""
        write_points_ply(path, self.means, colors_to_uint8(self.colors), self.labels())
