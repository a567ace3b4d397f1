"""Write a :class:`~.recording.Recording` as a warpsplat data set (docs/dataset.md): into a temporary
folder beside ``out``, moved into place only once complete, so a failed import leaves nothing behind."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Optional

import numpy as np

from .. import __version__
from ..constants import CLASS_NAMES
from ..dataset import (DATASET_ENTRIES, FORMAT, FRAME_FOLDERS_KEY, META_FILE, POSES_FILE, VERSION, frame_file,
                       refuse_run_folder, write_json, write_png)
from ..folders import check_output, prepare_output
from .poses import check_rigid_pose
from .recording import FrameImages, Recording

KIND = "imported"


def check_out(out, overwrite: bool) -> Path:
    """``out`` if it is new, an empty folder, or (``overwrite``) one whose data set may be replaced."""
    refuse_run_folder(out)
    return check_output(out, overwrite, "--overwrite replaces the data set in it", name="--out")


def _move_into_place(tmp: Path, out: Path, overwrite: bool) -> None:
    if not out.exists():
        os.replace(tmp, out)
        return
    prepare_output(out, DATASET_ENTRIES, overwrite=overwrite)
    entries = sorted(tmp.iterdir(), key=lambda p: p.name == META_FILE)  # meta.json last: the reader's mark
    for entry in entries:
        os.replace(entry, out / entry.name)
    tmp.rmdir()


def _check_size(image: Optional[np.ndarray], shape: tuple, what: str, where: str) -> None:
    if image is not None and tuple(image.shape) != shape:
        raise ValueError(f"{where}: {what} has shape {tuple(image.shape)}, expected {shape} (the left camera's "
                         "size: both cameras and the depth must have one size)")


def write_recording(rec: Recording, out, source: dict, every: int = 1, max_frames: Optional[int] = None,
                    overwrite: bool = False, progress: bool = False) -> Path:
    """Write the frames ``rec.select(every, max_frames)`` of ``rec`` to the data set folder ``out``;
    ``source`` (path, format, options) goes to meta.json. Returns ``out``."""
    out = check_out(out, overwrite)
    chosen = rec.select(every, max_frames)
    if not chosen:
        raise ValueError(f"{source['path']}: no frame to import (the recording has {len(rec)} usable frames)")
    for i in chosen:
        check_rigid_pose(rec.c2w[i], f"{rec.where[i] if rec.where else f'frame {i}'}: camera pose")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.import-", dir=out.parent))
    try:
        folders = ["left"] + (["right"] if rec.baseline is not None else []) + (["depth"] if rec.has_depth else [])
        for folder in folders:
            (tmp / folder).mkdir()
        W, H = rec.size
        frames = []
        bar = _progress(len(chosen), progress)
        for n, (i, images) in enumerate(zip(chosen, rec.read(chosen))):
            _write_frame(tmp, n, images, (H, W), rec)
            frames.append({"index": n, "timestamp": float(rec.stamps[i]), "c2w": rec.c2w[i].tolist()})
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        write_json(tmp / POSES_FILE, {"frames": frames})
        write_json(tmp / META_FILE, {
            "format": FORMAT, "version": VERSION, "kind": KIND, "image": {"width": W, "height": H},
            "K": np.asarray(rec.K, dtype=np.float64).tolist(), "baseline": rec.baseline, "num_frames": len(frames),
            "class_names": list(CLASS_NAMES), FRAME_FOLDERS_KEY: folders,
            "camera_axes": "OpenCV: x right, y down, z forward; poses are camera-to-world of the left camera",
            "pixel_centres": "(u + 0.5, v + 0.5): the source's principal point moved by half a pixel",
            "depth": ("z-depth of the left camera in metres from the source's depth images, 0 = no value"
                      if rec.has_depth else "absent: no depth in the source (estimate it: map --depth sgbm)"),
            "world": rec.world, "source": {**source, "frames_kept": chosen, **rec.facts,
                                           "every": every, "max_frames": max_frames},
            "warpsplat_version": __version__})
        _move_into_place(tmp, out, overwrite)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _write_frame(root: Path, n: int, images: FrameImages, shape: tuple, rec: Recording) -> None:
    H, W = shape
    _check_size(images.left, (H, W, 3), "the left image", images.where)
    write_png(root / frame_file("left", n), images.left)
    if rec.baseline is not None:
        if images.right is None:
            raise ValueError(f"{images.where}: no right image")
        _check_size(images.right, (H, W, 3), "the right image", images.where)
        write_png(root / frame_file("right", n), images.right)
    if rec.has_depth:
        _check_size(images.depth, (H, W), "the depth image", images.where)
        np.save(root / frame_file("depth", n), np.ascontiguousarray(images.depth, dtype=np.float32))


def _progress(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="importing", unit="frame")
