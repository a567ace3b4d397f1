"""The learned depth models' recipe (RAFT-Stereo, the small monocular model) on the shared loop of
:mod:`.training`.

AdamW with a one-cycle learning rate, gradient clipping at 1, fp16 autocast + loss scaling on CUDA;
step ``s`` takes the ``batch_size`` frames ``s B .. (s + 1) B - 1`` of one endless stream whose epoch
``e`` is the permutation fixed by ``(seed, e)``. Each call stops after ``max_minutes`` (resumably),
saves every ``checkpoint_every`` steps, and writes the model folder (weights + card, marked
``complete: false`` until the last step), ``losses.json`` and ``losses.png``; the last step adds the
validation scores to the card.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Callable, Optional

import numpy as np
import torch

from .. import distributed as dist
from .train_settings import TrainSettings  # noqa: F401  (re-exported)
from .training import STATE_FORMAT, STATE_VERSION, Budget, Recipe, TrainingLoop, device_name, stream_frames

CURVE_FILE = "losses.png"
LOSSES_FILE = "losses.json"
RESUMABLE_ONLY = ("max_minutes", "checkpoint_every", "num_workers")  # settings a resumed call may change


def plot_curve(path: Path, losses: list, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    if losses:
        steps, values = zip(*losses)
        ax.plot(steps, values, lw=0.6, alpha=0.5, label="loss")
        k = max(1, len(values) // 50)
        smooth = np.convolve(values, np.ones(k) / k, mode="valid")
        ax.plot(steps[k - 1:], smooth, lw=1.5, label=f"mean of {k}")
        ax.set_yscale("log")
        ax.legend()
    ax.set_xlabel("step")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


class DepthRecipe(Recipe):
    """``loss_fn(model, batch, generator, amp) -> scalar`` on ``data`` with :class:`TrainSettings`."""

    name = "train"
    fp16_scaling = True
    clip_grad_norm = 1.0
    option_names = {"weight_decay": "weight decay", "amp": "fp16 autocast"}  # no options of train-stereo/-mono

    def __init__(self, model: torch.nn.Module, data, loss_fn: Callable, settings: TrainSettings, device,
                 card_kind: Optional[str] = None):
        self.card_kind = card_kind
        self.model, self.dataset, self.loss_fn, self.settings = model, data, loss_fn, settings
        self.model.to(device)
        self.optimizer = torch.optim.AdamW(model.parameters(), lr=settings.lr, weight_decay=settings.weight_decay,
                                           eps=1e-8)
        self.scheduler = torch.optim.lr_scheduler.OneCycleLR(
            self.optimizer, settings.lr, total_steps=settings.steps + 100, pct_start=0.01, cycle_momentum=False,
            anneal_strategy="linear")
        self.total_steps, self.batch_size = settings.steps, settings.batch_size
        self.num_workers, self.pin_memory = settings.num_workers, True
        self.amp = settings.amp and torch.device(device).type == "cuda"
        self.generator = torch.Generator().manual_seed(settings.seed)  # photometric augmentation
        self.losses: list = []  # (step, mean loss)

    def step_frames(self, step: int) -> list[int]:
        return stream_frames(len(self.dataset), step, self.batch_size, self.settings.seed)

    def loss(self, model, batch) -> torch.Tensor:
        return self.loss_fn(model, batch, self.generator, self.amp)

    def identity(self) -> dict:
        return {k: v for k, v in self.settings.as_dict().items() if k not in RESUMABLE_ONLY}

    def after_step(self, loop, step: int, loss: float, frames: int) -> None:
        self.losses.append((step, loss))

    def postfix(self) -> dict:
        return {"loss": f"{self.losses[-1][1]:.3f}"} if self.losses else {}

    def state_dict(self) -> dict:
        return {"generator": self.generator.get_state(), "losses": self.losses}

    def load_state_dict(self, state: dict) -> None:
        self.generator.set_state(state["generator"])
        self.losses = [tuple(x) for x in state["losses"]]

    def upgrade_state(self, state: dict) -> dict:
        if "format" in state or "settings" not in state:
            return state
        return {**state, "format": STATE_FORMAT, "version": STATE_VERSION, "rng": None,
                "recipe": {k: v for k, v in state["settings"].items() if k not in RESUMABLE_ONLY}}

    def decorrelate(self, rank: int) -> None:
        self.generator.manual_seed(int(torch.randint(0, 2**62, (), generator=self.generator)) + rank)


def train(out_dir, model: torch.nn.Module, data: torch.utils.data.Dataset, loss_fn: Callable,
          save_fn: Callable, validate: Callable | None, settings: TrainSettings, device, card: dict,
          progress: bool = True, stop_after: int | None = None) -> dict:
    """Train ``model`` with ``loss_fn(model, batch, generator, amp) -> scalar`` until ``settings.steps``
    or the time budget (or ``stop_after`` steps in this call); ``save_fn(model, out_dir, card)`` writes
    the model folder, ``validate(model) -> dict`` scores it at the end. Returns the summary (also in the
    card). Under torchrun, rank 0 alone writes and validates."""
    start = time.perf_counter()
    out, device = Path(out_dir), torch.device(device)
    recipe = DepthRecipe(model, data, loss_fn, settings, device, card.get("kind"))
    loop = TrainingLoop(out, recipe, device, Budget(max_minutes=settings.max_minutes, stop_after=stop_after,
                                                    checkpoint_every=settings.checkpoint_every, started=start),
                        progress)
    complete = loop.run()
    summary = {"steps_done": loop.step, "complete": complete, "device": device_name(device),
               "processes": dist.world_size(), "train_seconds": round(loop.seconds, 1),
               "final_loss_mean100": float(np.mean([v for _, v in recipe.losses[-100:]])) if recipe.losses else None}
    if not dist.is_main():
        return summary
    plot_curve(out / CURVE_FILE, recipe.losses, f"{card.get('kind', 'model')}: training loss")
    (out / LOSSES_FILE).write_text(json.dumps(recipe.losses))
    if complete and validate is not None:
        summary["validation"] = validate(model)
    save_fn(model, out, {**card, "training": {**card.get("training", {}), **settings.as_dict(), **summary}})
    return summary
