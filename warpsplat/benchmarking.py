"""What every benchmark script records beside its numbers (the machine, the card and the versions), and
their instruments: a section timer and a counter of host reads."""

from __future__ import annotations

import contextlib
import json
import platform
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Iterator

import torch


def environment(**extra) -> dict:
    """Versions, machine, GPU name (None on CPU), torch threads and the date, plus ``extra``."""
    meta = dict(torch=torch.__version__, python=platform.python_version(), machine=platform.machine(),
                gpu=torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
                torch_threads=torch.get_num_threads(), date=time.strftime("%Y-%m-%d"))
    try:
        import warp

        meta["warp"] = warp.__version__
    except ImportError:
        pass
    meta.update(extra)
    return meta


def write_results(path, **results) -> Path:
    """Write ``{"meta": environment(), **results}`` as JSON and say where."""
    path = Path(path)
    with open(path, "w") as f:
        json.dump(dict(meta=environment(), **results), f, indent=2)
    print(f"wrote {path}")
    return path


# Tensor methods that read values back to the host: on a GPU each one waits for the device
HOST_READS = ("item", "tolist", "__bool__", "__int__", "__float__", "__index__", "nonzero", "cpu", "numpy", "unique")


@contextlib.contextmanager
def counting_host_reads() -> Iterator[Counter]:
    """Count, by calling function's name, the calls of :data:`HOST_READS` and boolean-mask indexing
    made meanwhile (by every thread). Yields the ``Counter``; the methods are restored on exit."""
    calls: Counter = Counter()
    originals = {name: getattr(torch.Tensor, name) for name in (*HOST_READS, "__getitem__")}

    def counted(original):
        def call(self, *args, **kw):
            calls[sys._getframe(1).f_code.co_name] += 1
            return original(self, *args, **kw)
        return call

    def indexed(self, key):
        if isinstance(key, torch.Tensor) and key.dtype == torch.bool:
            calls[sys._getframe(1).f_code.co_name] += 1
        return originals["__getitem__"](self, key)

    try:
        for name in HOST_READS:
            setattr(torch.Tensor, name, counted(originals[name]))
        torch.Tensor.__getitem__ = indexed
        yield calls
    finally:
        for name, original in originals.items():
            setattr(torch.Tensor, name, original)


def sync(device) -> None:
    """Wait for ``device``'s queued work (CUDA); nothing on the CPU."""
    device = torch.device(device)
    if device.type == "cuda":
        torch.cuda.synchronize(device)


@contextlib.contextmanager
def counting_cuda_syncs(device) -> Iterator[list]:
    """On CUDA, the messages of the host syncs torch reports meanwhile (``set_sync_debug_mode("warn")``),
    collected into the yielded list once the block ends; on the CPU the list stays empty."""
    found: list = []
    if torch.device(device).type != "cuda":
        yield found
        return
    import warnings

    sync(device)
    torch.cuda.set_sync_debug_mode("warn")
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            yield found
    finally:
        torch.cuda.set_sync_debug_mode("default")
    found += [str(w.message) for w in caught if "synchroniz" in str(w.message)]


class SectionTimer:
    """Device time of named sections: ``with timer.section("render"): ...``. CUDA: events recorded on
    the current stream (no host sync until :meth:`totals`); CPU: wall time."""

    def __init__(self, device):
        self.device = torch.device(device)
        self._cuda = self.device.type == "cuda"
        self._marks: dict[str, list] = {}

    @contextlib.contextmanager
    def section(self, name: str):
        if self._cuda:
            start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
            start.record()
            yield
            end.record()
            self._marks.setdefault(name, []).append((start, end))
        else:
            t = time.perf_counter()
            yield
            self._marks.setdefault(name, []).append(time.perf_counter() - t)

    def totals(self) -> dict:
        """``{name: {"calls", "seconds"}}`` (synchronises the device once)."""
        if self._cuda:
            torch.cuda.synchronize(self.device)
        out = {}
        for name, marks in self._marks.items():
            seconds = sum(s.elapsed_time(e) / 1e3 for s, e in marks) if self._cuda else sum(marks)
            out[name] = {"calls": len(marks), "seconds": seconds}
        return out
