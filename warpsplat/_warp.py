"""The one place where torch tensors meet Warp: initialisation, devices, streams, zero-copy views."""

from __future__ import annotations

import contextlib
import os
import threading

import torch
import warp as wp

# quiet unless asked: set before anything can initialise Warp implicitly
if not os.environ.get("WARPSPLAT_VERBOSE"):
    if hasattr(wp, "LOG_WARNING"):  # warp >= 1.19
        wp.config.log_level = wp.LOG_WARNING
    else:
        wp.config.quiet = True
_init_lock = threading.Lock()
_initialised = False


def init() -> None:
    """Initialise Warp once (quietly), honouring ``WARP_CACHE_PATH`` for the kernel cache."""
    global _initialised
    if _initialised:
        return
    with _init_lock:
        if _initialised:
            return
        cache = os.environ.get("WARP_CACHE_PATH")
        if cache:
            wp.config.kernel_cache_dir = cache
        wp.init()
        _initialised = True


def device_of(t: torch.Tensor):
    """The Warp device of a torch tensor (``cpu`` or ``cuda:N``)."""
    init()
    return wp.device_from_torch(t.device)


@contextlib.contextmanager
def on_torch_stream(device: torch.device):
    """Run Warp launches on torch's current stream of ``device`` (no-op on CPU)."""
    init()
    if device.type == "cuda":
        with wp.ScopedStream(wp.stream_from_torch(device)):
            yield
    else:
        yield


def to_wp(t: torch.Tensor, dtype=None) -> wp.array:
    """Zero-copy Warp view of a contiguous tensor (``dtype`` e.g. ``wp.vec3`` for ``[N, 3]``)."""
    init()
    if not t.is_contiguous():
        t = t.contiguous()
    return wp.from_torch(t, dtype=dtype, requires_grad=False)
