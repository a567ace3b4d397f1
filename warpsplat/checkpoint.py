"""Checkpoint files: nested state dicts written atomically, so a crash mid-write keeps the last one;
the settings a resumed job is compared against."""

from __future__ import annotations

import os
from pathlib import Path

import torch


def to_cpu(obj):
    """The same nested dicts/lists with every tensor detached and on the CPU."""
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu()
    if isinstance(obj, dict):
        return {k: to_cpu(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(to_cpu(v) for v in obj)
    return obj


def save_atomic(state: dict, path) -> Path:
    """``torch.save`` to a temporary file beside ``path``, then rename over it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(to_cpu(state), tmp)
    os.replace(tmp, path)
    return path


def load(path) -> dict:
    """Read a checkpoint (on the CPU); ``ValueError`` naming the file if it is not one."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no checkpoint there")
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # truncated or foreign file
        raise ValueError(f"{path}: not a readable checkpoint ({exc})") from exc
    if not isinstance(state, dict):
        raise ValueError(f"{path}: not a warpsplat checkpoint")
    return state


def flat_settings(settings: dict, prefix: str = "") -> dict:
    """A nested settings dict as ``{"lr.means": 3e-4, ...}``."""
    out = {}
    for k, v in settings.items():
        out.update(flat_settings(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out


def setting_differences(before: dict, now: dict, options: dict | None = None) -> list[str]:
    """``"NAME OLD (now NEW)"`` for each setting of the nested dicts ``before`` (what a saved job was
    started with) and ``now`` that differs, NAME being the command-line option ``options`` gives for a
    setting (dotted key), else the key; the same text twice (two settings of one option) once."""
    options = options or {}
    a, b = flat_settings(before), flat_settings(now)
    differ = [f"{options.get(k, k)} {a.get(k)!r} (now {b.get(k)!r})" for k in sorted(set(a) | set(b))
              if a.get(k) != b.get(k)]
    return list(dict.fromkeys(differ))
