"""The resumable training loop of the learned depth models (RAFT-Stereo, the small monocular model).

AdamW with a one-cycle learning rate, gradient clipping, fp16 autocast + loss scaling on CUDA, a
progress bar. ``OUT/train_state.pt`` holds everything needed to continue (model, optimiser, schedule,
scaler, step, loss history); it is written every ``checkpoint_every`` steps and whenever the time
budget (``max_minutes``) runs out, so re-running the same command continues where it stopped. Each
stop also writes the model folder (weights + card, marked ``complete: false`` until the last step)
and ``losses.png``; the last step adds the validation scores to the card.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from tqdm import tqdm

from ..checkpoint import load as load_checkpoint
from ..checkpoint import save_atomic

STATE_FILE = "train_state.pt"
CURVE_FILE = "losses.png"
LOSSES_FILE = "losses.json"


@dataclass(frozen=True)
class TrainSettings:
    steps: int = 20000
    batch_size: int = 8
    lr: float = 2e-4  # peak of the one-cycle schedule
    weight_decay: float = 1e-5
    crop: tuple = (256, 512)  # (h, w) of the random training crops
    max_minutes: float = 7.0  # stop (resumably) after this much wall time in one call
    checkpoint_every: int = 500
    seed: int = 0
    num_workers: int = 4
    amp: bool = True  # fp16 autocast on CUDA

    def __post_init__(self):
        for name in ("steps", "batch_size", "checkpoint_every"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(f"{name} must be a positive int, got {getattr(self, name)!r}")
        if not (self.lr > 0 and self.max_minutes > 0 and self.weight_decay >= 0):
            raise ValueError("lr and max_minutes must be positive, weight_decay >= 0")
        if self.crop is not None and (len(self.crop) != 2 or min(self.crop) < 8):
            raise ValueError(f"crop must be (h, w) of at least 8 px, got {self.crop!r}")


class _StepSampler(torch.utils.data.Sampler):
    """Sample indices from global sample ``start`` on: epoch e visits a permutation fixed by (seed, e)."""

    def __init__(self, n: int, start: int, total: int, seed: int):
        self.n, self.start, self.total, self.seed = n, start, total, seed

    def __iter__(self):
        g = self.start
        while g < self.total:
            epoch, pos = divmod(g, self.n)
            perm = np.random.default_rng([self.seed, epoch]).permutation(self.n)
            for i in perm[pos:]:
                if g >= self.total:
                    return
                yield int(i)
                g += 1

    def __len__(self):
        return max(0, self.total - self.start)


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


def device_name(device: torch.device) -> str:
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    import platform

    return f"cpu ({platform.processor() or platform.machine()}, {torch.get_num_threads()} threads)"


def train(out_dir, model: torch.nn.Module, data: torch.utils.data.Dataset, loss_fn: Callable,
          save_fn: Callable, validate: Callable | None, settings: TrainSettings, device, card: dict,
          progress: bool = True, stop_after: int | None = None) -> dict:
    """Train ``model`` with ``loss_fn(model, batch, generator, amp) -> scalar`` until ``settings.steps``
    or the time budget (or ``stop_after`` steps in this call); ``save_fn(model, out_dir, card)`` writes the model folder, ``validate(model) ->
    dict`` scores it at the end. Returns the summary (also in the card)."""
    start_time = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    device = torch.device(device)
    model.to(device).train()
    opt = torch.optim.AdamW(model.parameters(), lr=settings.lr, weight_decay=settings.weight_decay, eps=1e-8)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, settings.lr, total_steps=settings.steps + 100, pct_start=0.01,
                                                cycle_momentum=False, anneal_strategy="linear")
    use_amp = settings.amp and device.type == "cuda"
    scaler = torch.amp.GradScaler("cuda", enabled=use_amp)
    step, losses, seconds = 0, [], 0.0
    gen = torch.Generator().manual_seed(settings.seed)
    state_path = out / STATE_FILE
    if state_path.is_file():
        state = load_checkpoint(state_path)  # ValueError naming the file if truncated or foreign
        if state.get("settings", {}).get("steps") != settings.steps:
            raise ValueError(f"{state_path} was written for steps={state.get('settings', {}).get('steps')}, "
                             f"now steps={settings.steps}: use the same steps or another --out")
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        scaler.load_state_dict(state["scaler"])
        gen.set_state(state["generator"])
        step, losses, seconds = state["step"], state["losses"], state["seconds"]
    base_card = {**card, "training": {**card.get("training", {}), **{k: list(v) if isinstance(v, tuple) else v
                                                                       for k, v in dataclasses.asdict(settings).items()}}}

    def checkpoint():
        save_atomic({"model": model.state_dict(), "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                    "scaler": scaler.state_dict(), "generator": gen.get_state(), "step": step, "losses": losses,
                    "seconds": seconds + time.perf_counter() - start_time,
                    "settings": {k: list(v) if isinstance(v, tuple) else v
                                 for k, v in dataclasses.asdict(settings).items()}}, state_path)

    loader = torch.utils.data.DataLoader(
        data, batch_size=settings.batch_size, sampler=_StepSampler(len(data), step * settings.batch_size,
                                                                    settings.steps * settings.batch_size, settings.seed),
        num_workers=settings.num_workers, drop_last=True, pin_memory=device.type == "cuda",
        persistent_workers=False)
    bar = tqdm(total=settings.steps, initial=step, desc="train", unit="step", disable=not progress)
    stopped, first = False, step
    for batch in loader:
        if step >= settings.steps:
            break
        if time.perf_counter() - start_time > settings.max_minutes * 60 or (
                stop_after is not None and step - first >= stop_after):
            stopped = True
            break
        batch = {k: v.to(device, non_blocking=True) for k, v in batch.items()}
        loss = loss_fn(model, batch, gen, use_amp)
        opt.zero_grad(set_to_none=True)
        scaler.scale(loss).backward()
        scaler.unscale_(opt)
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        scaler.step(opt)
        scaler.update()
        sched.step()
        step += 1
        losses.append((step, float(loss.detach())))
        bar.update(1)
        bar.set_postfix(loss=f"{losses[-1][1]:.3f}")
        if step % settings.checkpoint_every == 0:
            checkpoint()
    bar.close()
    stopped = stopped or step < settings.steps
    checkpoint()
    plot_curve(out / CURVE_FILE, losses, f"{card.get('kind', 'model')}: training loss")
    (out / LOSSES_FILE).write_text(json.dumps(losses))
    summary = {"steps_done": step, "complete": not stopped, "device": device_name(device),
               "train_seconds": round(seconds + time.perf_counter() - start_time, 1),
               "final_loss_mean100": float(np.mean([v for _, v in losses[-100:]])) if losses else None}
    model.eval()
    if not stopped and validate is not None:
        summary["validation"] = validate(model)
    save_fn(model, out, {**base_card, "training": {**base_card["training"], **summary}})
    return summary
