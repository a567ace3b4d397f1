"""torch.distributed for warpsplat's commands launched with ``torchrun --nproc-per-node N``.

One process (no torchrun) is the plain single-device run: every helper here is then a no-op
(rank 0 of 1, no process group). Under torchrun, :func:`init` joins the group from the launcher's
environment (``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``, ``MASTER_ADDR``/``PORT``): NCCL when the
device is CUDA (each process on ``cuda:LOCAL_RANK``), gloo on the CPU. NVLink multicast stays off
(``NCCL_NVLS_ENABLE=0``, as the project's machines require), whatever the environment says.
"""

from __future__ import annotations

import datetime
import importlib
import os
from contextlib import contextmanager

import torch
import torch.distributed as dist

from .constants import DIST_TIMEOUT_MINUTES


def world_size() -> int:
    """Processes of the group (1 without one: a process that did not :func:`init` works alone)."""
    return dist.get_world_size() if dist.is_initialized() else 1


def rank() -> int:
    """This process's rank, 0 .. world_size() - 1."""
    return dist.get_rank() if dist.is_initialized() else 0


def local_rank() -> int:
    """This process's rank on its host (its GPU index), from torchrun's environment."""
    return int(os.environ.get("LOCAL_RANK", "0")) if dist.is_initialized() else 0


def is_main() -> bool:
    """Whether this process writes the outputs (rank 0)."""
    return rank() == 0


def active() -> bool:
    """Whether a process group of more than one process is running."""
    return dist.is_initialized() and dist.get_world_size() > 1


def init(device: str | torch.device = "cpu") -> str:
    """Join torchrun's process group (when launched by it with more than one process) and return this
    process's device: ``cuda:LOCAL_RANK`` for a CUDA ``device``, else ``device`` unchanged."""
    device = torch.device(device)
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1:
        return str(device)
    os.environ["NCCL_NVLS_ENABLE"] = "0"  # never on (read when NCCL makes its communicator)
    if device.type == "cuda":
        device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
        torch.cuda.set_device(device)
    if not dist.is_initialized():
        # first, while no group exists: torch.distributed.nn.functional binds group.WORLD as a default
        # argument when imported, so an import after init_process_group (timm and torch._dynamo import it,
        # e.g. with the segmentation models) would keep the group alive past destroy_process_group, its
        # gloo threads running into interpreter shutdown, where one can abort the process (SIGABRT,
        # "terminate called without an active exception")
        importlib.import_module("torch.distributed.nn.functional")
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo",
                                timeout=datetime.timedelta(minutes=DIST_TIMEOUT_MINUTES),
                                **({"device_id": device} if device.type == "cuda" else {}))
    return str(device)


def shutdown() -> None:
    """Leave the process group (if any)."""
    if dist.is_initialized():
        dist.destroy_process_group()


@contextmanager
def session(device: str | torch.device = "cpu"):
    """``with session(device) as device:`` :func:`init` on entry, :func:`shutdown` on exit."""
    try:
        yield init(device)
    finally:
        shutdown()


def barrier() -> None:
    """Wait until every process gets here."""
    if active():
        dist.barrier()


def _collective_device() -> torch.device:
    return torch.device("cuda", torch.cuda.current_device()) if dist.get_backend() == "nccl" else torch.device("cpu")


def broadcast_flags(flags: list) -> list[bool]:
    """Rank 0's ``flags`` on every process, in one broadcast (decisions all must take together, e.g. stop
    now; one host sync, none with one process)."""
    if not active():
        return [bool(f) for f in flags]
    t = torch.tensor([1 if f else 0 for f in flags], device=_collective_device())
    dist.broadcast(t, 0)
    return [bool(v) for v in t.tolist()]


def sum_over_processes(values: list[float]) -> list[float]:
    """Element-wise sum of ``values`` over every process (float64)."""
    if not active():
        return [float(v) for v in values]
    t = torch.tensor(values, dtype=torch.float64, device=_collective_device())
    dist.all_reduce(t)
    return t.tolist()


def broadcast_object(obj):
    """Rank 0's (picklable) ``obj`` on every process."""
    if not active():
        return obj
    box = [obj]
    dist.broadcast_object_list(box, 0)
    return box[0]


def all_devices(device) -> list[str]:
    """Every process's device, in rank order."""
    if not active():
        return [str(device)]
    box = [None] * dist.get_world_size()
    dist.all_gather_object(box, str(device))
    return box


def unwrap(model: torch.nn.Module) -> torch.nn.Module:
    """The module inside a DistributedDataParallel wrapper (or ``model`` itself)."""
    return model.module if isinstance(model, torch.nn.parallel.DistributedDataParallel) else model


def launch() -> dict:
    """What the launch was: processes and each one's device kind, for reports."""
    return {"processes": world_size(), "launcher": "torchrun" if "TORCHELASTIC_RUN_ID" in os.environ else "python",
            "backend": dist.get_backend() if dist.is_initialized() else None}
