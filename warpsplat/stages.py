"""Wall time and peak memory of the stages of a long job, kept in a JSON file across the invocations
that resume it (a job cut off by a time limit and run again sums its stages' times).

Peak host memory is the process's resident-set high-water mark (``getrusage``) when the stage ends;
peak GPU memory is the larger of torch's allocator peak and Warp's memory-pool peak during the stage;
CPU time is the process's user + system time during the stage (on a shared machine the wall time
also counts the other jobs' turns). A stage run in a worker process is timed there, into its own
log, and merged into the job's (:meth:`StageLog.merge`).
"""

from __future__ import annotations

import contextlib
import json
import os
import resource
import sys
import time
from pathlib import Path

import torch

GIB = 1024.0 ** 3


def host_peak_bytes() -> int:
    """Peak resident memory of this process so far (bytes)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak if sys.platform == "darwin" else peak * 1024)  # macOS: bytes, Linux: KiB


def cpu_seconds() -> float:
    """User + system CPU time of this process so far (s)."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _gpu_reset() -> None:
    if torch.cuda.is_available():
        torch.cuda.reset_peak_memory_stats()


def gpu_peak_bytes() -> int:
    """Peak GPU memory since the last reset: torch's allocator and Warp's memory pool (0 without CUDA)."""
    if not torch.cuda.is_available():
        return 0
    peak = torch.cuda.max_memory_allocated()
    try:
        import warp as wp

        if wp.is_cuda_available() and wp.is_mempool_enabled("cuda:0"):
            peak = max(peak, int(wp.get_mempool_used_mem_high("cuda:0")))
    except (AttributeError, RuntimeError):
        pass
    return int(peak)


class StageLog:
    """``{stage: {"seconds", "cpu_seconds", "runs", "host_peak_gib", "gpu_peak_gib", "done"}}`` in ``path``."""

    def __init__(self, path):
        self.path = Path(path)
        self.stages: dict = json.loads(self.path.read_text()) if self.path.is_file() else {}

    def done(self, name: str) -> bool:
        return bool(self.stages.get(name, {}).get("done"))

    @contextlib.contextmanager
    def stage(self, name: str):
        """Time the block as stage ``name``; the time is kept even if the block fails or is cut off
        by SIGTERM (see :func:`terminate_as_exit`); ``done`` only when it ends normally."""
        _gpu_reset()
        start, cpu_start = time.perf_counter(), cpu_seconds()
        ok = False
        try:
            yield
            ok = True
        finally:
            entry = self.stages.setdefault(name, {"seconds": 0.0, "cpu_seconds": 0.0, "runs": 0,
                                                  "host_peak_gib": 0.0, "gpu_peak_gib": 0.0, "done": False})
            entry["seconds"] += time.perf_counter() - start
            entry["cpu_seconds"] = entry.get("cpu_seconds", 0.0) + cpu_seconds() - cpu_start
            entry["runs"] += 1
            entry["host_peak_gib"] = max(entry["host_peak_gib"], host_peak_bytes() / GIB)
            entry["gpu_peak_gib"] = max(entry["gpu_peak_gib"], gpu_peak_bytes() / GIB)
            entry["done"] = entry["done"] or ok
            self.save()

    def merge(self, other: "StageLog") -> None:
        """Add the stages of ``other`` (a worker process's log of one invocation) to this log's."""
        for name, e in other.stages.items():
            mine = self.stages.setdefault(name, {"seconds": 0.0, "cpu_seconds": 0.0, "runs": 0, "host_peak_gib": 0.0,
                                                 "gpu_peak_gib": 0.0, "done": False})
            for key in ("seconds", "cpu_seconds", "runs"):
                mine[key] = mine.get(key, 0) + e.get(key, 0)
            for key in ("host_peak_gib", "gpu_peak_gib"):
                mine[key] = max(mine[key], e[key])
            mine["done"] = mine["done"] or e["done"]
        self.save()

    def save(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.stages, indent=1) + "\n")
        os.replace(tmp, self.path)

    def table(self) -> str:
        """A markdown table of the stages, with the total."""
        rows = ["| stage | wall time (s) | CPU time (s) | invocations | host memory, running peak (GiB) | "
                "GPU memory, the stage's peak (GiB) |", "| --- | ---: | ---: | ---: | ---: | ---: |"]
        for name, e in self.stages.items():
            rows.append(f"| {name}{'' if e['done'] else ' (not finished)'} | {e['seconds']:.1f} | "
                        f"{e.get('cpu_seconds', float('nan')):.1f} | {e['runs']} | "
                        f"{e['host_peak_gib']:.2f} | {e['gpu_peak_gib']:.2f} |")
        total = sum(e["seconds"] for e in self.stages.values())
        cpu = sum(e.get("cpu_seconds", 0.0) for e in self.stages.values())
        host = max((e["host_peak_gib"] for e in self.stages.values()), default=0.0)
        gpu = max((e["gpu_peak_gib"] for e in self.stages.values()), default=0.0)
        rows.append(f"| **all stages** | **{total:.1f}** | **{cpu:.1f}** | | **{host:.2f}** | **{gpu:.2f}** |")
        return "\n".join(rows)


def terminate_as_exit() -> None:
    """Turn SIGTERM (what ``timeout`` sends) into ``SystemExit(143)``, so ``finally`` blocks run: stage
    times are kept and files being written are closed."""
    import signal

    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))
