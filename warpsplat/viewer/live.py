"""The viewer following a running mapper.

- Out of process: ``warpsplat map --live-every N`` writes ``RUN/live.npz`` (the map's splat arrays in
  float16/float32, insertion frames, keyframe poses; written to a temporary file and renamed, so a
  reader never sees half a file) every N frames; ``warpsplat view RUN --live`` polls its modification
  time (:class:`SnapshotFollower`). The mapper pays only the copy and the write.
- In process: ``serve_mapper(mapper)`` (one call) starts the viewer in this process; a daemon thread
  copies the map under the mapper's lock every ``interval`` seconds when it changed.
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path
from typing import Optional

import numpy as np

from ..constants import VIEWER_POLL_SECONDS
from .scene import Keyframe, RunScene, Splats, splats_from_arrays

LIVE_FILE = "live.npz"


def mapper_arrays(mapper) -> dict:
    """The arrays of a snapshot, copied under the mapper's lock (CPU numpy)."""
    with mapper.lock:
        m = mapper.map
        arrays = {name: getattr(m, name).detach().cpu().numpy().copy()
                  for name in ("means", "quats", "log_scales", "opacity_logits", "colors")}
        arrays["labels"] = m.labels().cpu().numpy().astype(np.uint8)
        arrays["frames"] = mapper.insertions.frames.cpu().numpy().astype(np.int32)
    buf = mapper.keyframes
    kf = [buf[i] for i in range(len(buf))]
    arrays["kf_index"] = np.array([f.index for f in kf], np.int32)
    arrays["kf_c2w"] = np.stack([f.c2w.double().cpu().numpy() for f in kf]) if kf else np.zeros((0, 4, 4))
    arrays["kf_K"] = np.stack([f.K.double().cpu().numpy() for f in kf]) if kf else np.zeros((0, 3, 3))
    arrays["kf_size"] = np.array([[f.width, f.height] for f in kf], np.int32).reshape(-1, 2)
    return arrays


def write_snapshot(path, mapper) -> Path:
    """Write ``path`` (an .npz) atomically from the mapper's current map."""
    path = Path(path)
    arrays = mapper_arrays(mapper)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
    os.replace(tmp, path)
    return path


def scene_from_arrays(a: dict, source: str) -> RunScene:
    """The viewer scene of snapshot arrays (map, keyframes, camera path from the keyframes)."""
    splats = splats_from_arrays(a["means"], a["quats"], a["log_scales"], a["opacity_logits"], a["colors"],
                                a["labels"], a["frames"])
    keyframes = [Keyframe(int(i), c2w, K, int(s[0]), int(s[1]))
                 for i, c2w, K, s in zip(a["kf_index"], a["kf_c2w"], a["kf_K"], a["kf_size"])]
    path = np.stack([k.c2w[:3, 3] for k in sorted(keyframes, key=lambda k: k.index)]) if keyframes else None
    return RunScene(splats, source, path, keyframes)


class SnapshotFollower:
    """Reads ``live.npz`` again whenever it changes (modification time, inode or size)."""

    def __init__(self, path):
        self.path = Path(path)
        self.mtime: Optional[tuple] = None

    def read(self) -> Optional[RunScene]:
        """The snapshot's scene if it changed since the last read, else None."""
        try:
            st = self.path.stat()
        except FileNotFoundError:
            return None
        mtime = (st.st_mtime_ns, st.st_ino, st.st_size)  # timestamps are coarse (a few ms): inode and size too
        if mtime == self.mtime:
            return None
        with np.load(self.path) as z:
            arrays = {k: z[k] for k in z.files}
        self.mtime = mtime
        return scene_from_arrays(arrays, str(self.path)) if len(arrays["means"]) else None

    def wait_for_scene(self, timeout: Optional[float] = None) -> RunScene:
        """Block until the first non-empty snapshot exists."""
        start = time.time()
        while True:
            scene = self.read()
            if scene is not None:
                return scene
            if timeout is not None and time.time() - start > timeout:
                raise FileNotFoundError(f"{self.path}: no live snapshot appeared in {timeout:g} s "
                                        "(run 'warpsplat map ... --live-every N')")
            time.sleep(VIEWER_POLL_SECONDS)

    def update(self, viewer) -> bool:
        """Show a new snapshot in ``viewer`` if there is one."""
        scene = self.read()
        if scene is None:
            return False
        viewer.set_scene(scene)
        return True


def serve_mapper(mapper, port: int = 8080, host: str = "127.0.0.1", interval: float = 2.0):
    """Start the viewer on ``mapper``'s map in this process and keep it current from a daemon thread;
    returns the :class:`~.app.MapViewer` (``viewer.stop()`` ends both). Needs a non-empty map."""
    from .app import MapViewer

    from .render import map_renderer

    viewer = MapViewer(scene_from_arrays(mapper_arrays(mapper), "live mapper"), host=host, port=port,
                       render_map=map_renderer(mapper.device))
    stop = threading.Event()
    seen = [mapper.frames_added, mapper.iteration]

    def follow():
        while not stop.wait(interval):
            now = [mapper.frames_added, mapper.iteration]
            if now != seen:
                seen[:] = now
                viewer.set_scene(scene_from_arrays(mapper_arrays(mapper), "live mapper"))

    threading.Thread(target=follow, name="warpsplat-viewer-follow", daemon=True).start()
    original_stop = viewer.stop

    def stop_all():
        stop.set()
        original_stop()

    viewer.stop = stop_all
    return viewer
