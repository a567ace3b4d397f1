"""The one place where torch tensors meet Warp: initialisation, devices, streams, zero-copy views."""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import threading
from typing import Optional

import torch
import warp as wp

from .constants import CPU_TORCH_THREADS

# quiet unless asked: set before anything can initialise Warp implicitly
VERBOSE = bool(os.environ.get("WARPSPLAT_VERBOSE"))
if not VERBOSE:
    if hasattr(wp, "LOG_WARNING"):  # warp >= 1.19
        wp.config.log_level = wp.LOG_WARNING
    else:
        wp.config.quiet = True
# what Warp's native library prints at init on a machine without a CUDA driver: dropped, since nobody
# asked for CUDA then (a request for a CUDA device that is not there fails in check_device instead)
NO_CUDA_DRIVER = "Could not find or load the NVIDIA CUDA driver"
_init_lock = threading.Lock()
_initialised = False


@contextlib.contextmanager
def _native_stderr(collected: list):
    """Collect what is written to file descriptor 2 (native code included) meanwhile into ``collected``."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            collected.append(tmp.read().decode(errors="replace"))


def init() -> None:
    """Initialise Warp once (quietly), honouring ``WARP_CACHE_PATH`` for the kernel cache. Warp's
    "no CUDA driver" warning is dropped unless ``WARPSPLAT_VERBOSE`` is set; anything else it prints
    is passed on."""
    global _initialised
    if _initialised:
        return
    with _init_lock:
        if _initialised:
            return
        cache = os.environ.get("WARP_CACHE_PATH")
        if cache:
            wp.config.kernel_cache_dir = cache
        printed = []
        try:
            with _native_stderr(printed):
                wp.init()
        except OSError:  # no file descriptor 2 to redirect: initialise as is
            wp.init()
        kept = passed_on("".join(printed))
        if kept:
            sys.stderr.write(kept)
        _initialised = True


def passed_on(printed: str) -> str:
    """What Warp printed at init, less its "no CUDA driver" line (all of it if ``WARPSPLAT_VERBOSE``)."""
    return "".join(line for line in printed.splitlines(keepends=True) if VERBOSE or NO_CUDA_DRIVER not in line)


def available_devices() -> list[str]:
    """``cpu`` and every CUDA device that torch and Warp can both use, e.g. ``["cpu", "cuda:0"]``.
    Asks Warp only when torch sees a CUDA device (so a CPU machine hears nothing about CUDA)."""
    n = torch.cuda.device_count() if torch.cuda.is_available() else 0
    if n:
        init()
        n = min(n, wp.get_cuda_device_count())
    return ["cpu"] + [f"cuda:{i}" for i in range(n)]


def default_device() -> str:
    """``cuda`` when a CUDA device is usable, else ``cpu``."""
    return "cuda" if len(available_devices()) > 1 else "cpu"


def check_device(device: Optional[str], name: str = "device") -> str:
    """``device`` (``cpu``, ``cuda`` or ``cuda:N``; None: :func:`default_device`) if it exists on this
    machine; otherwise a ``ValueError`` naming the argument and the devices there are."""
    if device is None:
        return default_device()
    if not isinstance(device, (str, torch.device)):
        raise TypeError(f"{name} must be a device name such as 'cpu' or 'cuda:0', got {type(device).__name__}")
    devices = available_devices()
    try:
        d = torch.device(device)
    except (RuntimeError, ValueError):
        d = None
    if d is None or d.type not in ("cpu", "cuda"):
        raise ValueError(f"{name}: {str(device)!r} is not a device name (devices on this machine: {', '.join(devices)})")
    if d.type == "cuda" and f"cuda:{d.index or 0}" not in devices:
        raise ValueError(f"{name}: {str(device)!r} is not available on this machine (devices here: {', '.join(devices)})")
    return str(device)


@contextlib.contextmanager
def cpu_threads(device):
    """On the CPU device, hold torch to ``CPU_TORCH_THREADS`` intra-op threads meanwhile (restored
    after): Warp's CPU backend runs each kernel on one thread, and torch's other threads then spin
    against it (and against other processes) instead of helping. Measured: benchmarks/RESULTS.md."""
    if torch.device(device).type != "cpu":
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(CPU_TORCH_THREADS)
    try:
        yield
    finally:
        torch.set_num_threads(before)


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


_cpu_blocks_lock = threading.Lock()


def cpu_blocks_supported() -> bool:
    """Whether this Warp runs blocks of several threads on the CPU (cooperative fibers, warp >= 1.20)."""
    return hasattr(wp.config, "enable_cpu_blocks")


def launch_tiled(kernel, num_blocks: int, block_dim: int, inputs, outputs, device) -> None:
    """``wp.launch_tiled`` of ``num_blocks`` blocks of ``block_dim`` threads. On the CPU it turns on
    ``wp.config.enable_cpu_blocks`` for this launch only (restored after; other CPU launches keep one
    thread per block), and raises ``RuntimeError`` where this Warp cannot run such blocks there."""
    init()
    if not device.is_cpu:
        wp.launch_tiled(kernel, dim=num_blocks, block_dim=block_dim, inputs=inputs, outputs=outputs, device=device)
        return
    if not cpu_blocks_supported():
        raise RuntimeError(f"warp {wp.__version__} runs one thread per block on the CPU; tiled kernels need >= 1.20")
    with _cpu_blocks_lock:
        before = wp.config.enable_cpu_blocks
        wp.config.enable_cpu_blocks = True
        try:
            wp.launch_tiled(kernel, dim=num_blocks, block_dim=block_dim, inputs=inputs, outputs=outputs,
                            device=device)
        finally:
            wp.config.enable_cpu_blocks = before


def to_wp(t: torch.Tensor, dtype=None) -> wp.array:
    """Zero-copy Warp view of a contiguous tensor (``dtype`` e.g. ``wp.vec3`` for ``[N, 3]``)."""
    init()
    if not t.is_contiguous():
        t = t.contiguous()
    return wp.from_torch(t, dtype=dtype, requires_grad=False)
