"""Worker processes for jobs split into independent tasks (the demo's cells, the spirals' scenes).

Warp's CPU backend runs a kernel on one thread, so a second process is how a job uses a second core.
:func:`in_workers` runs the tasks in spawned processes (the parent may hold a CUDA context) and keeps
a job's ends clean:

- a worker that dies (killed for memory, say) ends the job with :class:`WorkerDied`, not a wait for
  ever; Ctrl-C ends it with ``KeyboardInterrupt``;
- a stopped task (SIGTERM, Ctrl-C) ends its worker after it has kept what it was writing (see
  :func:`~warpsplat.stages.terminate_as_exit`), instead of going on to the next task;
- a job killed outright (``kill -9``) takes its workers with it (:func:`exit_with_parent`).
"""

from __future__ import annotations

import os
import signal
import threading
import time
from typing import Callable, Iterable, Iterator

from . import constants

WORKER_DIED = ("a worker process died (exit code {code}) before its task ended: out of memory? Re-run the same "
               "command to resume with fewer at once (--workers 1). From a script of your own, call it under "
               "`if __name__ == \"__main__\":` (worker processes import the script again)")
INTERRUPTED_CODES = (128 + signal.SIGINT, -signal.SIGINT)  # a worker that Ctrl-C ended


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity where the system tells it)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


class WorkerDied(ChildProcessError):
    """A worker process ended before its task did."""


def exit_with_parent(parent_pid: int) -> None:
    """In a worker process: once ``parent_pid`` is gone, SIGTERM this process's main thread and exit
    ``WORKER_STOP_GRACE_SECONDS`` later, whatever it does meanwhile. Polls from a daemon thread (an
    orphan's parent becomes another pid)."""

    def watch():
        while os.getppid() == parent_pid:
            time.sleep(constants.WORKER_PARENT_POLL_SECONDS)
        # to the main thread: a signal that another thread takes would not wake its blocking reads
        signal.pthread_kill(threading.main_thread().ident, signal.SIGTERM)
        time.sleep(constants.WORKER_STOP_GRACE_SECONDS)
        os._exit(128 + signal.SIGTERM)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _task(fn: Callable, args: tuple):
    """``fn(*args)`` in a worker; SIGTERM or Ctrl-C ends the worker (the pool would catch either and
    hand the worker its next task)."""
    from .stages import terminate_as_exit

    terminate_as_exit()  # SIGTERM -> SystemExit: `finally` blocks keep stage times, checkpoints
    try:
        return fn(*args)
    except KeyboardInterrupt:
        _end_worker(128 + signal.SIGINT)
    except SystemExit as exc:
        _end_worker(exc.code if isinstance(exc.code, int) else 1)


def _end_worker(code: int) -> None:
    """End this worker now with exit code ``code`` (not on to its next task), after multiprocessing's
    exit handlers, as a worker's normal end runs them: they unlink the semaphores it made (tqdm's lock,
    say), which the resource tracker would report at the job's end as leaked."""
    from multiprocessing import util

    util._exit_function()
    os._exit(code)


def in_workers(fn: Callable, calls: Iterable[tuple], workers: int) -> Iterator:
    """``fn(*args)`` for each ``args`` of ``calls`` in ``workers`` spawned processes, started at once;
    yields the results in the order of ``calls`` (each as soon as it and those before it are done)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    calls = list(calls)
    pool = ProcessPoolExecutor(max(1, min(workers, len(calls))), mp_context=multiprocessing.get_context("spawn"),
                               initializer=exit_with_parent, initargs=(os.getpid(),))
    try:
        futures = [pool.submit(_task, fn, args) for args in calls]
    except BaseException:
        _stop(pool)
        raise
    return _results(pool, futures, list(pool._processes.values()))


def _results(pool, futures: list, processes: list) -> Iterator:
    """The futures' results in order; the pool shut down after the last, stopped on any error."""
    from concurrent.futures.process import BrokenProcessPool

    try:
        try:
            for f in futures:
                yield f.result()
        except BrokenProcessPool as exc:
            # the pool's manager thread fails the futures first and then joins the workers itself: a
            # join here at the same time can lose the race for a worker's exit status (waitpid: ECHILD,
            # its exit code reads None), so the codes are read once that thread is done
            manager = getattr(pool, "_executor_manager_thread", None)
            if manager is not None:
                manager.join(constants.WORKER_STOP_GRACE_SECONDS)
            for p in processes:  # their exit codes
                p.join(constants.WORKER_STOP_GRACE_SECONDS)
            codes = sorted({p.exitcode for p in processes if p.exitcode not in (None, 0, -signal.SIGTERM)})
            if codes and all(c in INTERRUPTED_CODES for c in codes):  # Ctrl-C reached the workers first
                raise KeyboardInterrupt from None
            raise WorkerDied(WORKER_DIED.format(code=", ".join(map(str, codes)) or "unknown")) from exc
        pool.shutdown()
    except BaseException:
        _stop(pool)
        raise


def _stop(pool) -> None:
    """SIGTERM every worker still running, give each ``WORKER_STOP_GRACE_SECONDS`` to keep what it was
    writing, kill those still there, and wait for the pool."""
    processes = list((pool._processes or {}).values())
    for p in processes:
        p.terminate()
    deadline = time.monotonic() + constants.WORKER_STOP_GRACE_SECONDS
    for p in processes:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.kill()
    pool.shutdown(wait=True, cancel_futures=True)
