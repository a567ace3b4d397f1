"""A capped buffer of past frames for the optimiser to replay, kept off the GPU (their prepared views
may be kept on it).

Eviction (when a frame arrives at a full buffer): the newest ``recent_window`` keyframes always
stay; among the older ones, drop the one the others cover best: the smallest sum of pose distances
(``d = |t_a - t_b| + rotation_weight * angle(R_a, R_b)``) to its two nearest older keyframes, the
oldest on ties. The newest window is left out of that sum on purpose: it is dense (consecutive
frames), and counting it would make the frames that just left it look redundant, so the map would
keep its start and forget its middle. Measured among themselves, the old keyframes are thinned
uniformly along a traverse (their spacing grows as it does; the start stays represented), a place
seen again loses its older copy, and a stationary rover keeps one.

Sampling: each draw is, with probability ``recent_prob``, uniform over the newest ``recent_window``
keyframes, else uniform over all of them, so recent frames come often and every old one keeps being
replayed with probability ``(1 - recent_prob) / len`` per draw. Draws come from a ``torch.Generator``.

The buffer locks itself: a background optimiser may sample while the main thread adds frames.

Prepared keyframes: given ``prepare(frame) -> view`` (anything with an ``nbytes``), the buffer keeps
each keyframe's view (the mapper's: its targets and camera on the GPU) beside it while their bytes
stay within ``prepared_bytes``, so :meth:`KeyframeBuffer.sample_prepared` uploads nothing; a keyframe
past that budget is prepared again whenever drawn. Views are dropped with their keyframe and rebuilt
on load; they are never saved.

Class probabilities (a segmentation network's, ``Frame.probs``) are kept quantised to uint8
(:func:`quantize_probs`, 1 byte per class and pixel) and turned back into probabilities that sum to
1 for the semantic loss (:func:`dequantize_probs`).
"""

from __future__ import annotations

import threading
from typing import Any, Callable, Optional

import torch

from ..constants import KEYFRAME_DEVICE_BYTES, SEG_PROB_LEVELS
from ..frame import Frame

_FORMAT = "warpsplat.KeyframeBuffer"
_VERSION = 1
_TENSOR_FIELDS = ("rgb", "c2w", "K", "depth", "labels", "probs")


def quantize_probs(probs: torch.Tensor) -> torch.Tensor:
    """Probabilities as uint8 ``round(p * 255)``.  # [..., K] float in [0, 1] -> [..., K] uint8"""
    return (probs.float().clamp(0.0, 1.0) * SEG_PROB_LEVELS).round().to(torch.uint8)


def dequantize_probs(q: torch.Tensor) -> torch.Tensor:
    """Quantised probabilities back to float32, renormalised to sum to 1 over K.  # [..., K] uint8 -> float32"""
    if q.dtype != torch.uint8:
        return q.float()
    p = q.float()
    return p / p.sum(dim=-1, keepdim=True).clamp_min(1.0)


def rotation_angles(Ra: torch.Tensor, Rb: torch.Tensor) -> torch.Tensor:
    """Geodesic angles (rad) between every pair of rotations.  # [A, 3, 3], [B, 3, 3] -> [A, B]"""
    cos = (torch.einsum("aij,bij->ab", Ra, Rb) - 1.0) / 2.0  # trace(Ra^T Rb) = sum_ij Ra_ij Rb_ij
    return torch.arccos(cos.clamp(-1.0, 1.0))


def pose_distances(c2w: torch.Tensor, rotation_weight: float) -> torch.Tensor:
    """``|t_a - t_b| + rotation_weight * angle(R_a, R_b)`` for every pair.  # [M, 4, 4] -> [M, M]"""
    c2w = c2w.to(torch.float64)
    t, R = c2w[:, :3, 3], c2w[:, :3, :3]
    return torch.cdist(t, t) + rotation_weight * rotation_angles(R, R)


def eviction_choice(c2w: torch.Tensor, candidates: int, rotation_weight: float) -> int:
    """Position (in ``[0, candidates)``) of the keyframe to drop; ``c2w [M, 4, 4]`` in insertion order,
    the first ``candidates`` of them may go. The candidate with the smallest sum of distances to its
    two nearest other candidates goes (the one the others cover best), the oldest on ties."""
    if candidates <= 1:
        return 0
    d = pose_distances(c2w[:candidates], rotation_weight)
    d.fill_diagonal_(float("inf"))
    cost = torch.topk(d, k=min(2, candidates - 1), dim=1, largest=False).values.sum(dim=1)
    return int(torch.argmin(cost))  # argmin returns the first (oldest) of equal minima


def moved(frame: Frame, device, non_blocking: bool = False) -> Frame:
    """A keyframe with its tensors on ``device`` (``non_blocking``: asynchronous from pinned memory)."""
    def move(t):
        return None if t is None else t.to(device, non_blocking=non_blocking)

    return Frame(index=frame.index, timestamp=frame.timestamp, **{name: move(getattr(frame, name)) for name in _TENSOR_FIELDS})


class KeyframeBuffer:
    """At most ``capacity`` keyframes (``Frame``s without the right image) on ``storage_device``.

    ``recent_window`` newest keyframes are never evicted and are drawn with probability
    ``recent_prob``; ``rotation_weight`` (m per rad) weighs rotation against translation in the pose
    distance. ``storage_device`` defaults to the CPU, where tensors are pinned when CUDA is available
    (or as ``pin_memory`` says) so that :meth:`sample` can copy them to the GPU asynchronously.
    ``prepare`` and ``prepared_bytes``: the prepared views (module docstring).
    """

    def __init__(self, capacity: int, recent_window: int = 8, recent_prob: float = 0.5,
                 rotation_weight: float = 1.0, storage_device="cpu", pin_memory: Optional[bool] = None,
                 prepare: Optional[Callable[[Frame], Any]] = None, prepared_bytes: int = KEYFRAME_DEVICE_BYTES):
        self._configure(capacity, recent_window, recent_prob, rotation_weight)
        if isinstance(prepared_bytes, bool) or not isinstance(prepared_bytes, int) or prepared_bytes < 0:
            raise ValueError(f"prepared_bytes must be an int >= 0, got {prepared_bytes!r}")
        self.prepare, self.prepared_bytes = prepare, prepared_bytes
        self.storage_device = torch.device(storage_device)
        if pin_memory is None:
            pin_memory = self.storage_device.type == "cpu" and torch.cuda.is_available()
        if pin_memory and (self.storage_device.type != "cpu" or not torch.cuda.is_available()):
            raise ValueError("pin_memory needs storage_device 'cpu' and an available CUDA device")
        self.pin_memory = bool(pin_memory)
        self._lock = threading.RLock()
        self._frames: list[Frame] = []
        self._views: list = []  # the prepared view of each keyframe, None past the budget
        self.num_added = 0
        self.num_evicted = 0

    def _configure(self, capacity, recent_window, recent_prob, rotation_weight) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"capacity must be an int >= 1, got {capacity!r}")
        if isinstance(recent_window, bool) or not isinstance(recent_window, int) or not 1 <= recent_window <= capacity:
            raise ValueError(f"recent_window must be an int in [1, capacity={capacity}], got {recent_window!r}")
        if not isinstance(recent_prob, (int, float)) or not 0.0 <= recent_prob <= 1.0:
            raise ValueError(f"recent_prob must lie in [0, 1], got {recent_prob!r}")
        if not isinstance(rotation_weight, (int, float)) or not 0.0 <= rotation_weight < float("inf"):
            raise ValueError(f"rotation_weight must be a finite number >= 0 (m per rad), got {rotation_weight!r}")
        self.capacity, self.recent_window = capacity, recent_window
        self.recent_prob, self.rotation_weight = float(recent_prob), float(rotation_weight)

    # -- contents -------------------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self._frames)

    def __getitem__(self, position: int) -> Frame:
        return self._frames[position]

    @property
    def frame_indices(self) -> list[int]:
        """``Frame.index`` of every keyframe, oldest first."""
        return [f.index for f in self._frames]

    def _stored(self, t: Optional[torch.Tensor]) -> Optional[torch.Tensor]:
        if t is None:
            return None
        out = t.detach().to(self.storage_device).contiguous()
        if self.pin_memory:
            return out.pin_memory()  # always a copy
        return out.clone() if out.data_ptr() == t.data_ptr() else out  # never alias the caller's tensor

    def add(self, frame: Frame) -> Optional[int]:
        """Store a copy of ``frame`` (validated; its right image is not kept). Returns the
        ``Frame.index`` of the keyframe evicted to make room, or None."""
        if not isinstance(frame, Frame):
            raise TypeError(f"frame must be a warpsplat Frame, got {type(frame).__name__}")
        frame.validate()
        stored = Frame(index=frame.index, timestamp=frame.timestamp,
                       **{name: self._stored(getattr(frame, name)) for name in _TENSOR_FIELDS})
        with self._lock:
            self._frames.append(stored)
            self._views.append(None)
            self.num_added += 1
            dropped = None
            if len(self._frames) > self.capacity:
                poses = torch.stack([f.c2w.to(torch.float64).cpu() for f in self._frames])
                drop = eviction_choice(poses, len(self._frames) - self.recent_window, self.rotation_weight)
                self.num_evicted += 1
                self._views.pop(drop)
                dropped = self._frames.pop(drop).index
            self._fill_views()
            return dropped

    # -- prepared views ---------------------------------------------------------------------------

    @property
    def views_nbytes(self) -> int:
        """Bytes of the prepared views kept."""
        return sum(v.nbytes for v in self._views if v is not None)

    @property
    def num_views(self) -> int:
        """How many keyframes have their prepared view kept."""
        return sum(v is not None for v in self._views)

    def _fill_views(self) -> None:
        """Prepare the keyframes without a view, newest first, while the budget allows (caller locks).
        A kept view's size stands for the next one's (keyframes share a camera), so a view that would
        not fit is not prepared only to be dropped."""
        if self.prepare is None or self.prepared_bytes == 0:
            return
        used = self.views_nbytes
        size = next((v.nbytes for v in self._views if v is not None), 0)
        for i in range(len(self._frames) - 1, -1, -1):
            if self._views[i] is None:
                if used + size > self.prepared_bytes:
                    return
                view = self.prepare(self._frames[i])
                if used + view.nbytes > self.prepared_bytes:
                    return
                self._views[i] = view
                used += view.nbytes

    # -- sampling -------------------------------------------------------------------------------

    def sample_positions(self, n: int, generator: Optional[torch.Generator] = None) -> torch.Tensor:
        """``n`` buffer positions drawn with replacement from the recent/uniform mixture.  # [n] int64"""
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise ValueError(f"n must be an int >= 0, got {n!r}")
        with self._lock:
            size = len(self._frames)
        if n and not size:
            raise ValueError("cannot sample from an empty KeyframeBuffer")
        window = min(self.recent_window, size)
        recent = torch.rand(n, generator=generator) < self.recent_prob
        in_window = torch.randint(size - window, size, (n,), generator=generator) if n else torch.zeros(0, dtype=torch.long)
        anywhere = torch.randint(0, size, (n,), generator=generator) if n else torch.zeros(0, dtype=torch.long)
        return torch.where(recent, in_window, anywhere)

    def sample(self, n: int, generator: Optional[torch.Generator] = None, device=None) -> list[Frame]:
        """``n`` keyframes from the mixture (see the module docstring), moved to ``device`` if given."""
        with self._lock:  # positions and lookup see the same contents
            frames = [self._frames[int(i)] for i in self.sample_positions(n, generator)]
        if device is None:
            return frames
        return [moved(f, device, non_blocking=self.pin_memory) for f in frames]

    def sample_prepared(self, n: int, generator: Optional[torch.Generator] = None) -> list:
        """``n`` prepared views drawn like :meth:`sample` (the same positions for the same generator
        state); a keyframe without a kept view is prepared now."""
        if self.prepare is None:
            raise ValueError("sample_prepared needs a KeyframeBuffer built with prepare")
        with self._lock:
            positions = self.sample_positions(n, generator).tolist()  # a CPU tensor: no device sync
            kept = [self._views[i] for i in positions]
            frames = [self._frames[i] for i in positions]
        return [self.prepare(f) if v is None else v for v, f in zip(kept, frames)]

    # -- checkpoints ----------------------------------------------------------------------------

    def state_dict(self) -> dict:
        """Configuration, counters and every keyframe (tensors on the CPU)."""
        with self._lock:
            frames = [{"index": f.index, "timestamp": f.timestamp,
                       **{name: None if getattr(f, name) is None else getattr(f, name).cpu().clone()
                          for name in _TENSOR_FIELDS}} for f in self._frames]
        return {"format": _FORMAT, "version": _VERSION,
                "config": {"capacity": self.capacity, "recent_window": self.recent_window,
                           "recent_prob": self.recent_prob, "rotation_weight": self.rotation_weight},
                "num_added": self.num_added, "num_evicted": self.num_evicted, "frames": frames}

    def load_state_dict(self, state: dict) -> None:
        """Become the saved buffer (configuration included); storage device and pinning stay this one's."""
        if not isinstance(state, dict) or state.get("format") != _FORMAT or state.get("version") != _VERSION:
            raise ValueError(f"state must be a {_FORMAT} state dict of version {_VERSION}")
        config, frames = state.get("config"), state.get("frames")
        if not isinstance(config, dict) or not isinstance(frames, list):
            raise ValueError("state must hold a 'config' dict and a 'frames' list")
        self._configure(**config)
        if len(frames) > self.capacity:
            raise ValueError(f"state holds {len(frames)} frames, more than its capacity {self.capacity}")
        restored = []
        for i, f in enumerate(frames):
            frame = Frame(index=int(f["index"]), timestamp=float(f["timestamp"]),  # older states hold no probs
                          **{name: self._stored(f.get(name)) for name in _TENSOR_FIELDS})
            try:
                frame.validate()
            except (TypeError, ValueError) as err:
                raise type(err)(f"state['frames'][{i}]: {err}") from err
            restored.append(frame)
        with self._lock:
            self._frames = restored
            self._views = [None] * len(restored)
            self.num_added, self.num_evicted = int(state["num_added"]), int(state["num_evicted"])
            self._fill_views()
