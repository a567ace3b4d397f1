"""The front-end's perception of the next frames while the mapper works on this one (issue 30, point 3).

:func:`perceived_frames` yields, for each frame index of a run in order, a :class:`Perceived`: the
frame as read from the data set, its depth (``depth_of(frame)``) and its semantics
(``semantics_of(frame)``). With ``ahead = 0`` each is computed when asked for (the sequential run);
with ``ahead >= 1``, ``ahead`` background threads read and perceive the next frames side by side, each
taking the next frame not started, up to ``ahead + 1`` frames past the one the caller holds, so that
frame k+1's stereo matching and segmentation run while frame k is mapped, and a source slower than the
mapper (SGBM on the paper camera: about 0.7 s a frame) keeps up with it on as many cores.

Why threads: OpenCV's matchers (SGBM, BM), image decoding, torch's operators and Warp's kernel
launches release the GIL, so the host work overlaps; the sources are called from several threads at
once (each frame's result is its own: the OpenCV matchers are per thread); a source on a GPU runs each
thread's work on a CUDA stream of its own (its results come back to the host as the sources return them, and any CUDA
tensor is marked in use by the caller's stream). What the caller sees is what the sequential run
gives, in the same order: a frame whose files are damaged comes as ``Perceived.error`` (the caller
skips it or stops, as before); an error of a source is raised from the caller's ``next()`` at that
frame, the frame named in a note, after every earlier frame was handed over. Closing the iterator
(the run ends, stops early, or Ctrl-C) stops the threads after the frame each is on and waits for them: a
Ctrl-C takes effect at most one frame's perception later (a source's native call cannot be stopped
halfway, in the sequential run either).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Callable, Iterator, Optional, Sequence

import torch

from ..constants import PREFETCH_POLL_SECONDS
from ..dataset import DatasetError
from ..frame import Frame
from ..perception.semantic_base import Semantics


@dataclass
class Perceived:
    """One frame of a run with what the front-end's sources made of it.

    ``frame`` None: its files could not be read, ``error`` says why (the others are None then);
    ``depth [H, W]`` float32 metres (NaN: none); ``semantics`` labels ``[H, W]`` and probabilities
    ``[H, W, K]``."""

    index: int
    frame: Optional[Frame] = None
    depth: Optional[torch.Tensor] = None
    semantics: Optional[Semantics] = None
    error: Optional[DatasetError] = None


def perceive(dataset, index: int, depth_of: Callable, semantics_of: Callable) -> Perceived:
    """Frame ``index`` of ``dataset`` read and perceived; a :class:`DatasetError` of the read is returned in
    ``Perceived.error``, an error of a source is raised."""
    try:
        frame = dataset[index]
    except DatasetError as exc:
        return Perceived(index, error=exc)
    return Perceived(index, frame, depth_of(frame), semantics_of(frame))


def perceived_frames(dataset, indices: Sequence[int], depth_of: Callable, semantics_of: Callable,
                     ahead: int = 0, cuda_device=None) -> Iterator[Perceived]:
    """:func:`perceive` for each of ``indices`` in order, computed in advance by ``ahead`` background
    threads side by side (0: when asked for). ``cuda_device``: the CUDA device whose work each thread
    puts on a stream of its own (None: the threads use the current stream). Close the iterator (or let
    it run out) to stop the threads."""
    if not isinstance(ahead, int) or isinstance(ahead, bool) or ahead < 0:
        raise ValueError(f"prefetch must be an int >= 0 (frames computed ahead; 0: none), got {ahead!r}")
    if ahead == 0:
        return (perceive(dataset, i, depth_of, semantics_of) for i in indices)
    return _prefetched(dataset, list(indices), depth_of, semantics_of, ahead, cuda_device)


class _Failed:
    """A source's error at frame ``index``, to be raised in the caller's thread."""

    def __init__(self, index: int, exc: BaseException):
        self.index, self.exc = index, exc


class _Prefetcher:
    """The background threads of :func:`perceived_frames`: ``ahead`` of them, each perceiving the next
    frame not yet started, none starting more than ``ahead + 1`` frames past the one the caller holds;
    the caller takes the frames in order, each once it is done."""

    def __init__(self, dataset, indices: list, depth_of, semantics_of, ahead: int, cuda_device):
        self.dataset, self.indices, self.depth_of, self.semantics_of = dataset, indices, depth_of, semantics_of
        self.cuda_device = None if cuda_device is None else torch.device(cuda_device)
        self.ahead = ahead
        self.done: dict = {}  # position in indices -> Perceived or _Failed, until handed over
        self.started = 0  # positions handed to a thread so far
        self.handed = 0  # positions the caller has taken
        self.failed = False  # a source failed: no position after it is started
        self.changed = threading.Condition()
        self.stopping = threading.Event()
        self.threads = [threading.Thread(target=self._work, name="warpsplat-prefetch", daemon=True)
                        for _ in range(ahead)]
        for t in self.threads:
            t.start()

    def _claim(self):
        """The next position to perceive, once the bound allows it; None when there is none or on stop."""
        with self.changed:
            while not self.stopping.is_set():
                if self.failed or self.started >= len(self.indices):
                    return None
                if self.started <= self.handed + self.ahead:
                    self.started += 1
                    return self.started - 1
                self.changed.wait(PREFETCH_POLL_SECONDS)
            return None

    def _perceive(self, position: int, stream):
        i = self.indices[position]
        try:
            if stream is None:
                return perceive(self.dataset, i, self.depth_of, self.semantics_of)
            with torch.cuda.stream(stream):
                item = perceive(self.dataset, i, self.depth_of, self.semantics_of)
            stream.synchronize()  # the results are ready before the caller's stream reads them
            return item
        except BaseException as exc:  # noqa: BLE001 (raised again in the caller's thread, at its frame)
            return _Failed(i, exc)

    def _work(self) -> None:
        stream, failure = None, None
        try:
            if self.cuda_device is not None and self.cuda_device.type == "cuda":
                stream = torch.cuda.Stream(self.cuda_device)  # each thread's work on a stream of its own
        except BaseException as exc:  # noqa: BLE001 (raised again in the caller's thread, at its first frame)
            failure = exc
        while True:
            position = self._claim()
            if position is None:
                return
            item = self._perceive(position, stream) if failure is None else _Failed(self.indices[position], failure)
            with self.changed:
                self.done[position] = item
                self.failed |= isinstance(item, _Failed)
                self.changed.notify_all()

    def get(self):
        """The next position's item in order (waiting for it), or ``_DONE`` after the last."""
        with self.changed:
            if self.handed >= len(self.indices):
                return _DONE
            while self.handed not in self.done:
                self.changed.wait(PREFETCH_POLL_SECONDS)
            item = self.done.pop(self.handed)
            self.handed += 1
            self.changed.notify_all()
            return item

    def close(self) -> None:
        """Stop the threads (each after the frame it is on) and wait for them."""
        self.stopping.set()
        with self.changed:
            self.changed.notify_all()
        for t in self.threads:
            while t.is_alive():
                t.join(PREFETCH_POLL_SECONDS)


_DONE = object()


def _in_use_here(item: Perceived) -> Perceived:
    """Mark ``item``'s CUDA tensors as used by the caller's current stream (they were made on the thread's)."""
    sem = item.semantics
    tensors = [item.depth, sem, getattr(sem, "labels", None), getattr(sem, "probs", None)]
    for t in tensors:
        if isinstance(t, torch.Tensor) and t.is_cuda:
            t.record_stream(torch.cuda.current_stream(t.device))
    return item


def _prefetched(dataset, indices: list, depth_of, semantics_of, ahead: int, cuda_device) -> Iterator[Perceived]:
    """The generator of :func:`perceived_frames`: its threads start at the first ``next`` (a generator
    never advanced starts none, so none is left behind) and stop when the generator closes."""
    worker = _Prefetcher(dataset, indices, depth_of, semantics_of, ahead, cuda_device)
    try:
        while True:
            item = worker.get()
            if item is _DONE:
                return
            if isinstance(item, _Failed):
                note = f"(raised by the front-end on frame {item.index}, perceived ahead of the mapper)"
                if hasattr(item.exc, "add_note"):
                    item.exc.add_note(note)
                raise item.exc
            yield _in_use_here(item)
    finally:
        worker.close()
