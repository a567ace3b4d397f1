"""Output folders the commands write into: created when new, refused when they hold something else."""

from __future__ import annotations

import contextlib
import shutil
from pathlib import Path


def prepare_output(root, entries: tuple, overwrite: bool = False, reuse: bool = False,
                   hint: str = "--overwrite replaces it") -> Path:
    """Create the folder ``root``. A non-empty one is refused (``ValueError`` naming ``out`` and
    ending in ``hint``) unless ``reuse`` (kept as it is) or ``overwrite`` (its ``entries``, the
    names this job writes, are removed; nothing else is touched)."""
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise ValueError(f"out: {root} exists and is not a folder")
    if root.is_dir() and any(root.iterdir()) and not reuse:
        if not overwrite:
            raise ValueError(f"out: {root} is not empty ({hint})")
        for name in entries:
            entry = root / name
            if entry.is_dir():
                shutil.rmtree(entry)
            elif entry.exists():
                entry.unlink()
    root.mkdir(parents=True, exist_ok=True)
    return root


@contextlib.contextmanager
def no_empty_folder_left(folder):
    """Meanwhile: if the block fails (any exception, Ctrl-C included) and ``folder``, new before it,
    is there and empty, it is removed, so a failed command leaves no empty ``--out`` behind."""
    folder = Path(folder)
    new = not folder.exists()
    try:
        yield folder
    except BaseException:
        if new and folder.is_dir() and not any(folder.iterdir()):
            folder.rmdir()
        raise
