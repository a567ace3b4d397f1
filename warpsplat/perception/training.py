"""The one resumable training loop of warpsplat's learned models (segmentation, RAFT-Stereo, mono).

A model family brings a :class:`Recipe`: its model, optimiser and schedule, its data set, which
frames each optimiser step sees (a pure function of the step, so a resumed run continues exactly),
its loss, and its epoch-end work (validation, best model, curves). The loop does the rest, the same
for all: micro-batches and gradient accumulation, fp16 loss scaling and gradient clipping where the
recipe asks, the time budget, the progress bar, and ``OUT/train_state.pt`` (model, optimiser,
schedule, scaler, RNG, step and the recipe's own state), written atomically every so many steps or
minutes, at each epoch end and when the call stops; re-running the same command continues from it.

Under ``torchrun --nproc-per-node N`` (:mod:`warpsplat.distributed`) the model is wrapped in
DistributedDataParallel and each optimiser step's frames are split into N contiguous shares, each
process taking its share in micro-batches of the recipe's batch size: the step still sees the
recipe's frames (the effective batch and the schedule do not change with N), and each micro-batch's
loss is weighted so that the averaged gradient equals the single-process one. Rank 0 decides when to
stop (every process stops at the same step), keeps the logs, writes the state and the model folder;
BatchNorm running statistics are rank 0's (DDP broadcasts its buffers).
"""

from __future__ import annotations

import contextlib
import functools
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np
import torch

from .. import distributed as dist
from ..constants import LOSS_READ_STEPS
from ..checkpoint import load as load_checkpoint
from ..checkpoint import flat_settings, save_atomic, setting_differences
from ..folders import check_output
from .model_card import CARD_FILE

STATE_FILE = "train_state.pt"
STATE_FORMAT = "warpsplat.Training"
STATE_VERSION = 1


class Recipe:
    """What a model family brings to the loop; subclasses set the attributes and override the methods."""

    name = "train"  # progress bar label
    model: torch.nn.Module
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LRScheduler
    dataset: torch.utils.data.Dataset  # indexed by the step's frame indices
    total_steps: int
    batch_size: int  # frames per micro-batch (one forward pass)
    fp16_scaling: bool = False  # GradScaler loss scaling (for fp16 autocast on CUDA)
    clip_grad_norm: Optional[float] = None
    num_workers: int = 0  # data loader worker processes
    pin_memory: bool = False
    # the command-line option of an identity setting whose name is not its last part as an option
    # ("loss.ce_weight" is --ce-weight): a refused resume names options, not fields
    option_names: dict = {}
    card_kind: Optional[str] = None  # the kind of model card its folder holds (a folder of another kind is refused)
    restart_hint = "another --out"  # how to start over instead of resuming a state of other settings

    @staticmethod
    def collate(items):
        return torch.utils.data.default_collate(items)

    def step_frames(self, step: int) -> list[int]:
        """The dataset indices of optimiser step ``step`` (0-based), all processes together."""
        raise NotImplementedError

    def loss(self, model, batch) -> torch.Tensor:
        """Mean loss of one micro-batch (``model`` may be DDP-wrapped: call it, read attributes of
        :func:`~warpsplat.distributed.unwrap`)."""
        raise NotImplementedError

    def identity(self) -> dict:
        """The settings a resumed run must share (JSON-like); a saved state with others is refused."""
        raise NotImplementedError

    def after_step(self, loop: "TrainingLoop", step: int, loss: float, frames: int) -> None:
        """Log optimiser step ``step`` (1-based; its mean loss over its ``frames``); rank 0 only. The loop
        reads the losses back from the device every ``LOSS_READ_STEPS`` steps (``read_every``), at each
        epoch end and save (one host sync for them all), so this comes a few steps late, in step order."""

    def ends_epoch(self, steps_done: int) -> bool:
        """Whether the step that brings the count to ``steps_done`` closes an epoch."""
        return False

    def end_epoch(self, loop: "TrainingLoop") -> None:
        """Validation, best model, curves; rank 0 only."""

    def postfix(self) -> dict:
        """Shown beside the progress bar."""
        return {}

    def state_dict(self) -> dict:
        """The recipe's own state kept in the training state (its logs)."""
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass

    def upgrade_state(self, state: dict) -> dict:
        """A training state saved by this family's loop before the shared one, in this loop's layout
        (unchanged when it already is)."""
        return state

    def decorrelate(self, rank: int) -> None:
        """Give process ``rank`` (> 0) its own random stream beside the global one (augmentation)."""


@dataclass(frozen=True)
class Budget:
    """When a call stops: ``max_minutes`` of wall time since ``started`` (a ``time.perf_counter()``;
    it stops before a step that would end past it, once ``min_steps`` were made), ``stop_after`` steps;
    and how often it saves: every ``checkpoint_every`` steps and ``checkpoint_minutes`` minutes."""

    max_minutes: Optional[float] = None
    min_steps: int = 0
    stop_after: Optional[int] = None
    checkpoint_every: Optional[int] = None
    checkpoint_minutes: Optional[float] = None
    started: Optional[float] = None


def device_name(device: torch.device) -> str:
    device = torch.device(device)
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    return f"cpu ({platform.processor() or platform.machine()}, {torch.get_num_threads()} threads)"


def process_share(frames: list[int], batch_size: int, rank: int, world: int) -> list[tuple[list[int], float]]:
    """This process's micro-batches of one step and the weight of each one's mean loss, such that the
    gradient averaged over ``world`` processes equals the step's frame-weighted mean: the frames are
    split into ``world`` near-equal contiguous shares, each cut into ``batch_size`` pieces. A process
    whose share is empty runs the step's first frame with weight 0 (DDP needs every process's pass)."""
    count = len(frames)
    if count == 0:
        raise ValueError("a training step must see at least one frame")
    lo, hi = -(-count * rank // world), -(-count * (rank + 1) // world)  # ceil: rank 0 never has an empty share
    share = frames[lo:hi]
    if not share:
        return [([frames[0]], 0.0)]
    return [(share[i:i + batch_size], len(share[i:i + batch_size]) * world / count)
            for i in range(0, len(share), batch_size)]


class _ShareSampler(torch.utils.data.Sampler):
    """This process's micro-batches of steps ``start`` .. ``recipe.total_steps - 1``, in order."""

    def __init__(self, recipe: Recipe, start: int, rank: int, world: int):
        self.recipe, self.start, self.rank, self.world = recipe, start, rank, world

    def __iter__(self):
        for step in range(self.start, self.recipe.total_steps):
            for part, _ in process_share(self.recipe.step_frames(step), self.recipe.batch_size, self.rank, self.world):
                yield part

    def __len__(self):
        return sum(len(process_share(self.recipe.step_frames(s), self.recipe.batch_size, self.rank, self.world))
                   for s in range(self.start, self.recipe.total_steps))


def check_model_out(out, kind: Optional[str] = None) -> Path:
    """``out`` if a training may write its model folder there: new, empty, or a model folder already
    (its card or its saved state: the training goes on from it), of ``kind`` (a card's kind, when given);
    a folder of anything else (a data set, a mapping run, another kind of model) is a ``ValueError``
    naming ``--out``, before any file is written."""
    out = Path(out)
    if kind is not None and (out / CARD_FILE).is_file():
        held = _card_kind(out / CARD_FILE)
        if held != kind:
            raise ValueError(f"--out: {out} holds a {held} model ({CARD_FILE}), not a {kind} one; use another --out")
    model_folder = (out / STATE_FILE).is_file() or (out / CARD_FILE).is_file()
    return check_output(out, model_folder, f"and holds no model ({CARD_FILE}) or training state ({STATE_FILE}) to go "
                                           "on from; use a new or empty folder")


def _card_kind(path: Path) -> str:
    """The kind of the model card at ``path`` (of any format this version reads), or 'unreadable'."""
    import json

    from .model_card import upgrade

    try:
        return str(upgrade(json.loads(path.read_text())).get("kind", "unknown"))
    except (OSError, ValueError, AttributeError):
        return "unreadable"


class TrainingLoop:
    """One call of the loop on ``recipe``, saving into ``out_dir``; :meth:`run` trains."""

    def __init__(self, out_dir, recipe: Recipe, device, budget: Budget = Budget(), progress: bool = True,
                 read_every: int = LOSS_READ_STEPS):
        self.out = Path(out_dir)
        self.recipe, self.budget = recipe, budget
        # steps between loss read-backs (host syncs); 1: every step ends with its loss on the host, so
        # ``step_seconds`` are device times (benchmarks)
        self.read_every = int(read_every)
        self.device = torch.device(device)
        self.rank, self.world = dist.rank(), dist.world_size()
        self.main = self.rank == 0
        self.progress = progress and self.main
        self.scaler = torch.amp.GradScaler("cuda", enabled=recipe.fp16_scaling and self.device.type == "cuda")
        self.step, self.seconds = 0, 0.0  # optimiser steps and training seconds over every call
        self.step_seconds: list[float] = []  # each step's wall time in this call (benchmarks)
        self.seconds_now = 0.0  # training seconds in this call
        self.state_path = check_model_out(self.out, recipe.card_kind) / STATE_FILE

    # -- state -------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        r = self.recipe
        return {"format": STATE_FORMAT, "version": STATE_VERSION, "recipe": r.identity(), "step": self.step,
                "seconds": self.seconds, "model": r.model.state_dict(), "optimizer": r.optimizer.state_dict(),
                "scheduler": r.scheduler.state_dict(), "scaler": self.scaler.state_dict(),
                "rng": torch.get_rng_state(),
                "cuda_rng": torch.cuda.get_rng_state(self.device) if self.device.type == "cuda" else None,
                **r.state_dict()}

    def resume(self) -> None:
        """Load ``OUT/train_state.pt`` when there is one (refusing one of other settings)."""
        if not self.state_path.is_file():
            return
        path, r = self.state_path, self.recipe
        state = r.upgrade_state(load_checkpoint(path))  # ValueError naming the file if truncated or foreign
        if state.get("format") != STATE_FORMAT or state.get("version") != STATE_VERSION:
            raise ValueError(f"{path}: not a {STATE_FORMAT} state of version {STATE_VERSION}; use another --out")
        mine, theirs = r.identity(), state["recipe"]
        if theirs != mine:
            options = {k: r.option_names.get(k, "--" + k.rsplit(".", 1)[-1].replace("_", "-"))
                       for k in flat_settings(mine) | flat_settings(theirs)}
            raise ValueError(f"{path}: holds a run with other settings: "
                             + "; ".join(setting_differences(theirs, mine, options))
                             + f"; use the same settings to resume, or {r.restart_hint}")
        r.model.load_state_dict(state["model"])
        r.optimizer.load_state_dict(state["optimizer"])
        r.scheduler.load_state_dict(state["scheduler"])
        if state.get("scaler") is not None:
            self.scaler.load_state_dict(state["scaler"])
        self.step, self.seconds = state["step"], state["seconds"]
        r.load_state_dict(state)
        if state.get("rng") is not None:
            torch.set_rng_state(state["rng"])
        if self.device.type == "cuda" and state.get("cuda_rng") is not None:
            torch.cuda.set_rng_state(state["cuda_rng"], self.device)

    def save(self) -> None:
        if self.main:
            save_atomic(self.state_dict(), self.state_path)

    # -- training ------------------------------------------------------------------------------
    def _out_of_time(self, steps_now: int, unread_steps: int, horizon: int) -> bool:
        """Whether the next ``horizon`` steps would end past the time budget: the wall time so far, plus
        the steps queued on the device and not yet waited for, plus those, at this call's mean step time."""
        b = self.budget
        if b.max_minutes is None or steps_now < b.min_steps:
            return False
        started = b.started if b.started is not None else self._started
        mean_step = self.seconds_now / max(steps_now, 1)
        return time.perf_counter() - started + (unread_steps + horizon) * mean_step > 60.0 * b.max_minutes

    def _save_due(self, last_save: float) -> bool:
        b = self.budget
        return b.checkpoint_minutes is not None and time.perf_counter() - last_save > 60.0 * b.checkpoint_minutes

    def run(self) -> bool:
        """Train from the saved state (if any) to the recipe's last step or the budget; True when complete."""
        from tqdm import tqdm

        self._started = time.perf_counter()
        r, device = self.recipe, self.device
        self.out.mkdir(parents=True, exist_ok=True)
        self.resume()
        if self.rank > 0:
            torch.manual_seed(int(torch.randint(0, 2**62, ())) + self.rank)
            r.decorrelate(self.rank)
        r.model.to(device).train()
        net = r.model
        if self.world > 1:
            net = torch.nn.parallel.DistributedDataParallel(
                r.model, device_ids=[device.index] if device.type == "cuda" else None)
        loader = torch.utils.data.DataLoader(
            r.dataset, batch_sampler=_ShareSampler(r, self.step, self.rank, self.world), collate_fn=r.collate,
            num_workers=r.num_workers, pin_memory=r.pin_memory and device.type == "cuda",
            generator=torch.Generator())  # its seed draw leaves the global stream (augmentation) alone
        batches = None
        bar = tqdm(total=r.total_steps, initial=self.step, desc=r.name, unit="step", disable=not self.progress,
                   dynamic_ncols=True)
        steps_now, last_save, saved_step = 0, time.perf_counter(), self.step
        pending: list = []  # (step, its summed loss on the device, frames) not yet read back

        def read_losses() -> None:  # one host sync for every pending step's loss
            if pending:
                sums = dist.sum_over_processes(torch.stack([p[1] for p in pending]).tolist())
                if self.main:
                    for (step, _, frames), loss in zip(pending, sums):
                        r.after_step(self, step, loss / frames, frames)
                    bar.update(len(pending))
                    bar.set_postfix(r.postfix())
                pending.clear()

        def checkpoint() -> tuple[float, int]:  # (when, at which step) the state was saved
            read_losses()  # the saved state holds every step's log
            self.save()
            return time.perf_counter(), self.step

        complete = True
        while self.step < r.total_steps:
            if self.budget.stop_after is not None and steps_now >= self.budget.stop_after:
                complete = False
                break
            # the clock's decisions: one process takes them before every step, with no host sync;
            # several take rank 0's every read_every steps, in one broadcast (so no sync a step), for
            # the steps up to the next decision: stop before those that would end past the budget; a
            # timed save (its read-back of the losses is a collective: all take it at the same step)
            stop = save_due = False
            if self.world == 1 or steps_now % self.read_every == 0:
                horizon = 1 if self.world == 1 else self.read_every
                stop, save_due = dist.broadcast_flags([self._out_of_time(steps_now, len(pending), horizon),
                                                       steps_now > 0 and self._save_due(last_save)])
            if stop:
                complete = False
                break
            if save_due and saved_step != self.step:
                last_save, saved_step = checkpoint()
            t0 = time.perf_counter()
            batches = batches or iter(loader)
            frames = r.step_frames(self.step)
            parts = process_share(frames, r.batch_size, self.rank, self.world)
            loss_sum = torch.zeros((), device=device, dtype=torch.float64)
            for j, (part, weight) in enumerate(parts):
                batch = next(batches)
                if isinstance(batch, dict):
                    batch = {k: v.to(device, non_blocking=True) if isinstance(v, torch.Tensor) else v
                             for k, v in batch.items()}
                sync = contextlib.nullcontext() if (j == len(parts) - 1 or self.world == 1) else net.no_sync()
                with sync:
                    loss = r.loss(net, batch)
                    self.scaler.scale(loss * weight).backward()
                if weight:
                    loss_sum += loss.detach().double() * len(part)
            if r.clip_grad_norm is not None:
                self.scaler.unscale_(r.optimizer)
                torch.nn.utils.clip_grad_norm_(r.model.parameters(), r.clip_grad_norm)
            self.scaler.step(r.optimizer)
            self.scaler.update()
            r.optimizer.zero_grad(set_to_none=True)
            r.scheduler.step()
            self.step += 1
            steps_now += 1
            pending.append((self.step, loss_sum, len(frames)))
            ends_epoch = r.ends_epoch(self.step)
            if ends_epoch or len(pending) >= self.read_every or self.step == r.total_steps:
                read_losses()
            last_step = time.perf_counter() - t0
            self.seconds += last_step
            self.seconds_now += last_step
            self.step_seconds.append(last_step)
            if ends_epoch:
                if self.main:
                    r.end_epoch(self)
                    r.model.train()
                last_save, saved_step = checkpoint()
            elif self.budget.checkpoint_every and self.step % self.budget.checkpoint_every == 0:
                last_save, saved_step = checkpoint()
        read_losses()
        bar.close()
        if saved_step != self.step or not self.state_path.is_file():
            self.save()
        r.model.eval()
        return complete


@functools.lru_cache(maxsize=4)
def _epoch_order(n: int, seed: int, epoch: int) -> np.ndarray:
    return np.random.default_rng([seed, epoch]).permutation(n)


def stream_frames(n: int, step: int, batch_size: int, seed: int) -> list[int]:
    """Frames of step ``step`` when steps take ``batch_size`` consecutive frames of one endless stream in
    which epoch ``e`` is the permutation of ``n`` frames fixed by ``(seed, e)`` (the depth models' order)."""
    return [int(_epoch_order(n, seed, g // n)[g % n]) for g in range(step * batch_size, (step + 1) * batch_size)]
