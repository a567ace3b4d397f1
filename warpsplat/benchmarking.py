"""What every benchmark script records beside its numbers: the machine, the card and the versions."""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import torch


def environment(**extra) -> dict:
    """Versions, machine, GPU name (None on CPU), torch threads and the date, plus ``extra``."""
    meta = dict(torch=torch.__version__, python=platform.python_version(), machine=platform.machine(),
                gpu=torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
                torch_threads=torch.get_num_threads(), date=time.strftime("%Y-%m-%d"))
    try:
        import warp

        meta["warp"] = warp.__version__
    except ImportError:
        pass
    meta.update(extra)
    return meta


def write_results(path, **results) -> Path:
    """Write ``{"meta": environment(), **results}`` as JSON and say where."""
    path = Path(path)
    with open(path, "w") as f:
        json.dump(dict(meta=environment(), **results), f, indent=2)
    print(f"wrote {path}")
    return path
