"""Write sequence folders in the layout of :mod:`warpsplat.dataset` (meta.json last, so an interrupted
run leaves a folder the reader refuses)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..dataset import (DATASET_ENTRIES, FRAME_FOLDERS, META_FILE, POSES_FILE, frame_file, write_json,  # noqa: F401
                       write_png)
from ..folders import prepare_output

PROGRESS_FILE = "simulate_progress.json"  # settings of a traverse being written (removed when complete)
FRAMES_LOG = "frames_written.log"  # one line per frame whose four files are complete (removed at the end)
KNOWN_ENTRIES = DATASET_ENTRIES + (PROGRESS_FILE, FRAMES_LOG)


def prepare_folder(root, overwrite: bool) -> Path:
    """Create ``root``; refuse a non-empty one unless ``overwrite`` (which removes only data-set entries)."""
    return prepare_output(root, KNOWN_ENTRIES, overwrite,
                          hint="--resume goes on with an interrupted simulation in it, --overwrite replaces the data set "
                               "in it")


class SequenceWriter:
    """Frames of one sequence folder, then its poses and meta. ``resume``: the frames listed in
    ``FRAMES_LOG`` (written by an interrupted writer) are complete and count as written."""

    def __init__(self, root: Path, resume: bool = False):
        self.root = Path(root)
        for folder in FRAME_FOLDERS:
            (self.root / folder).mkdir(parents=True, exist_ok=True)
        self.frames: list[dict] = []
        log = self.root / FRAMES_LOG
        done = log.read_text().split() if resume and log.is_file() else []
        self.complete = 0  # frames 0 .. complete - 1 are on disk
        while str(self.complete) in done:
            self.complete += 1
        if not resume:
            log.write_text("")

    def skip_frame(self, timestamp: float, c2w_left: np.ndarray) -> None:
        """Record a frame already on disk (from an interrupted run) without writing it again."""
        self._record(timestamp, c2w_left)

    def write_frame(self, timestamp: float, c2w_left: np.ndarray, left: np.ndarray, right: np.ndarray,
                    depth: np.ndarray, labels: np.ndarray) -> None:
        i = len(self.frames)
        write_png(self.root / frame_file("left", i), left)
        write_png(self.root / frame_file("right", i), right)
        np.save(self.root / frame_file("depth", i), np.ascontiguousarray(depth, dtype=np.float32))
        write_png(self.root / frame_file("labels", i), np.ascontiguousarray(labels, dtype=np.uint8))
        self._record(timestamp, c2w_left)
        with open(self.root / FRAMES_LOG, "a") as log:
            log.write(f"{i}\n")

    def _record(self, timestamp: float, c2w_left: np.ndarray) -> None:
        self.frames.append({"index": len(self.frames), "timestamp": float(timestamp),
                            "c2w": np.asarray(c2w_left, dtype=np.float64).tolist()})

    def finish(self, meta: dict) -> Path:
        write_json(self.root / POSES_FILE, {"frames": self.frames})
        write_json(self.root / META_FILE, {**meta, "num_frames": len(self.frames)})
        (self.root / FRAMES_LOG).unlink(missing_ok=True)
        return self.root
