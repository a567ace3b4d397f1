"""The front-end's perception of the next frames while the mapper works on this one (issue 30, point 3).

:func:`perceived_frames` yields, for each frame index of a run in order, a :class:`Perceived`: the
frame as read from the data set, its depth (``depth_of(frame)``) and its semantics
(``semantics_of(frame)``). With ``ahead = 0`` each is computed when asked for (the sequential run);
with ``ahead >= 1`` a background thread reads and perceives up to ``ahead`` frames past the one the
caller holds, so that frame k+1's stereo matching and segmentation run while frame k is mapped.

Why a thread: OpenCV's matchers (SGBM, BM), image decoding, torch's operators and Warp's kernel
launches release the GIL, so the host work of the two overlaps; a source on a GPU runs its work on a
CUDA stream of its own (its results come back to the host as the sources return them, and any CUDA
tensor is marked in use by the caller's stream). What the caller sees is what the sequential run
gives, in the same order: a frame whose files are damaged comes as ``Perceived.error`` (the caller
skips it or stops, as before); an error of a source is raised from the caller's ``next()`` at that
frame, the frame named in a note, after every earlier frame was handed over. Closing the iterator
(the run ends, stops early, or Ctrl-C) stops the thread after the frame it is on and waits for it: a
Ctrl-C takes effect at most one frame's perception later (a source's native call cannot be stopped
halfway, in the sequential run either).
"""

from __future__ import annotations

import queue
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
    """:func:`perceive` for each of ``indices`` in order, computed ``ahead`` frames in advance by a
    background thread (0: when asked for). ``cuda_device``: the CUDA device whose work the thread puts
    on a stream of its own (None: the thread uses the current stream). Close the iterator (or let it
    run out) to stop the thread."""
    if not isinstance(ahead, int) or isinstance(ahead, bool) or ahead < 0:
        raise ValueError(f"prefetch must be an int >= 0 (frames computed ahead; 0: none), got {ahead!r}")
    if ahead == 0:
        return (perceive(dataset, i, depth_of, semantics_of) for i in indices)
    return _prefetched(dataset, list(indices), depth_of, semantics_of, ahead, cuda_device)


class _Failed:
    """A source's error at frame ``index``, to be raised in the caller's thread."""

    def __init__(self, index: int, exc: BaseException):
        self.index, self.exc = index, exc


_DONE = object()


class _Prefetcher:
    """The background thread of :func:`perceived_frames` and its bounded queue of ``ahead`` items."""

    def __init__(self, dataset, indices: list, depth_of, semantics_of, ahead: int, cuda_device):
        self.dataset, self.indices, self.depth_of, self.semantics_of = dataset, indices, depth_of, semantics_of
        self.cuda_device = None if cuda_device is None else torch.device(cuda_device)
        self.queue: queue.Queue = queue.Queue(maxsize=ahead)
        self.stopping = threading.Event()
        self.thread = threading.Thread(target=self._work, name="warpsplat-prefetch", daemon=True)
        self.thread.start()

    def _put(self, item) -> bool:
        """Put ``item`` once there is room; False if stopped meanwhile."""
        while not self.stopping.is_set():
            try:
                self.queue.put(item, timeout=PREFETCH_POLL_SECONDS)
                return True
            except queue.Full:
                continue
        return False

    def _work(self) -> None:
        try:
            stream = None
            if self.cuda_device is not None and self.cuda_device.type == "cuda":
                stream = torch.cuda.Stream(self.cuda_device)
        except BaseException as exc:  # noqa: BLE001 (raised again in the caller's thread, at the first frame)
            self._put(_Failed(self.indices[0] if self.indices else -1, exc))
            return
        for i in self.indices:
            if self.stopping.is_set():
                return
            try:
                if stream is None:
                    item = perceive(self.dataset, i, self.depth_of, self.semantics_of)
                else:
                    with torch.cuda.stream(stream):
                        item = perceive(self.dataset, i, self.depth_of, self.semantics_of)
                    stream.synchronize()  # the results are ready before the caller's stream reads them
            except BaseException as exc:  # noqa: BLE001 (raised again in the caller's thread)
                self._put(_Failed(i, exc))
                return
            if not self._put(item):
                return
        self._put(_DONE)

    def get(self):
        return self.queue.get()

    def close(self) -> None:
        """Stop the thread (after the frame it is on) and wait for it."""
        self.stopping.set()
        while self.thread.is_alive():
            try:  # make room, so that a put waiting for it sees the stop
                self.queue.get_nowait()
            except queue.Empty:
                pass
            self.thread.join(PREFETCH_POLL_SECONDS)


def _in_use_here(item: Perceived) -> Perceived:
    """Mark ``item``'s CUDA tensors as used by the caller's current stream (they were made on the thread's)."""
    sem = item.semantics
    tensors = [item.depth, sem, getattr(sem, "labels", None), getattr(sem, "probs", None)]
    for t in tensors:
        if isinstance(t, torch.Tensor) and t.is_cuda:
            t.record_stream(torch.cuda.current_stream(t.device))
    return item


def _prefetched(dataset, indices: list, depth_of, semantics_of, ahead: int, cuda_device) -> Iterator[Perceived]:
    """The generator of :func:`perceived_frames`: its thread starts at the first ``next`` (a generator
    never advanced starts none, so none is left behind) and stops when the generator closes."""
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
