"""Output folders the commands write into: created when new, refused when they hold something else."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path


def prepare_output(root, entries: tuple, overwrite: bool = False, reuse: bool = False,
                   hint: str = "--overwrite replaces it", name: str = "--out") -> Path:
    """Create the folder ``root``. A non-empty one is refused (``ValueError`` naming ``name``, the option, and
    ending in ``hint``) unless ``reuse`` (kept as it is) or ``overwrite`` (its ``entries``, the
    names this job writes, are removed; nothing else is touched)."""
    root = check_output(root, overwrite or reuse, hint, name)
    if overwrite and not reuse and root.is_dir():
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


def foreign_entries(root, is_own) -> str:
    """The names in the folder ``root`` that ``is_own(name)`` does not claim, as a short list for a
    message (``"a, b, c, ..."``); empty when there are none or ``root`` is no folder."""
    root = Path(root)
    other = sorted(p.name for p in root.iterdir() if not is_own(p.name)) if root.is_dir() else []
    return ", ".join(other[:3]) + (", ..." if len(other) > 3 else "")


def check_output(root, overwrite: bool = False, hint: str = "--overwrite replaces it", name: str = "--out") -> Path:
    """``root`` if a job may write into it: new, or an empty folder, or (``overwrite``) a folder of
    anything; otherwise a ``ValueError`` naming ``name`` (the argument) and ending in ``hint``. Creates
    nothing."""
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise ValueError(f"{name}: {root} exists and is not a folder")
    if root.is_dir() and any(root.iterdir()) and not overwrite:
        raise ValueError(f"{name}: {root} is not empty ({hint})")
    return root


@contextlib.contextmanager
def written_in_place(root):
    """Meanwhile a fresh temporary folder beside ``root`` to write into; when the block ends well, its
    files move into ``root`` (created if new; files of the same names replaced, others kept), and
    when it fails it is removed, so ``root`` never holds half of a job's files."""
    root = Path(root)
    root.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{root.name}.partial-", dir=root.parent))
    try:
        yield staging
        root.mkdir(exist_ok=True)
        for entry in sorted(staging.iterdir()):
            target = root / entry.name
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            os.replace(entry, target)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
