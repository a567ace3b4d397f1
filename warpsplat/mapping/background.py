"""The background optimiser: a worker thread that refines the map at time intervals while frames arrive.

Each wake-up runs ``iterations`` steps through :meth:`Mapper.optimize`, which holds the mapper's lock
for each step, so frame insertion (which takes the same lock) interleaves between steps. An exception
in the worker stops it and is raised again by :meth:`BackgroundOptimizer.stop`.
"""

from __future__ import annotations

import threading
from typing import Optional


class BackgroundOptimizer:
    """Run ``mapper.optimize(iterations)`` every ``interval`` seconds on a daemon thread.

    Use as a context manager (``with BackgroundOptimizer(mapper): ...``) or with start()/stop().
    """

    def __init__(self, mapper, interval: Optional[float] = None, iterations: Optional[int] = None):
        self.mapper = mapper
        self.interval = mapper.config.background_interval if interval is None else float(interval)
        self.iterations = mapper.config.background_iterations if iterations is None else int(iterations)
        if not self.interval > 0 or self.iterations < 1:
            raise ValueError(f"interval must be > 0 and iterations >= 1, got {self.interval}, {self.iterations}")
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self.error: Optional[BaseException] = None
        self.wakeups = 0

    def start(self) -> "BackgroundOptimizer":
        if self._thread is not None and self._thread.is_alive():
            raise RuntimeError("the background optimiser is already running")
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="warpsplat-optimiser", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        try:
            while not self._stop.wait(self.interval):
                self.mapper.optimize(self.iterations)
                self.wakeups += 1
        except BaseException as exc:  # surfaced by stop()
            self.error = exc

    def stop(self) -> None:
        """Stop after the current step and wait; re-raise a failure of the worker."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if self.error is not None:
            err, self.error = self.error, None
            raise RuntimeError("the background optimiser failed") from err

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def __enter__(self) -> "BackgroundOptimizer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
