"""Write sequence folders in the layout of :mod:`warpsplat.dataset` (meta.json last, so an interrupted
run leaves a folder the reader refuses)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..dataset import (DATASET_ENTRIES, FRAME_FOLDERS, META_FILE, POSES_FILE, frame_file,  # noqa: F401
                       refuse_run_folder, write_json, write_png)
from ..folders import prepare_output

PROGRESS_FILE = "simulate_progress.json"  # settings of a traverse being written (removed when complete)
FRAMES_LOG = "frames_written.log"  # one line per frame whose four files are complete (removed at the end)
KNOWN_ENTRIES = DATASET_ENTRIES + (PROGRESS_FILE, FRAMES_LOG)


# the settings of a simulation a resumed one is compared against, as its options ("config": the preset's sizes)
SETTING_OPTIONS = {"preset": "--preset", "seed": "--seed", "config.scenes": "--scenes",
                   "config.frames_per_scene": "--frames-per-scene"}


def is_complete(root, progress_file: str = PROGRESS_FILE) -> bool:
    """Whether ``root`` holds a finished data set: its ``meta.json`` (written last) and no ``progress_file``
    of a simulation still going on (a traverse's :data:`PROGRESS_FILE`, or the spirals' own)."""
    root = Path(root)
    return (root / META_FILE).is_file() and not (root / progress_file).is_file()


def prepare_folder(root, overwrite: bool, resume: bool = False, kind: str = "traverse") -> Path:
    """Create ``root``; refuse a non-empty one unless ``overwrite`` (which removes only data-set entries).
    ``resume``: the caller found nothing of ``kind`` to resume in ``root``, which the refusal says."""
    hint = "--resume goes on with an interrupted simulation in it, --overwrite replaces the data set in it"
    if resume:
        hint = f"it holds no interrupted {kind} simulation for --resume to go on with; --overwrite replaces it"
    refuse_run_folder(root)
    return prepare_output(root, KNOWN_ENTRIES, overwrite, hint=hint)


def check_same_settings(root: Path, saved: dict, settings: dict, what: str, same_kind: bool = True) -> None:
    """A resumed simulation goes on with the settings it was started with (``saved``, of a data set of
    the same kind): other ones are a ``ValueError`` naming each that differs (the preset's own sizes
    only when the preset is the same)."""
    from ..checkpoint import setting_differences

    if not same_kind:
        raise ValueError(f"--out: {root} holds a data set of another kind, not {what}; use another --out")

    if saved.get("preset") != settings.get("preset"):
        saved, settings = ({k: s.get(k) for k in ("preset", "seed")} for s in (saved, settings))
    differ = setting_differences(saved, settings, SETTING_OPTIONS)
    if differ:
        raise ValueError(f"--out: {root} holds {what} of other settings: {', '.join(differ)}; resume with the same "
                         "settings, or use another --out")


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
