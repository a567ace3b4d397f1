"""The seed paper's learning-rate schedule, per optimiser step ``s`` (0-based) of ``T`` in all:

- warm-up (``s < W``): ``lr = base * (s + 1) / W`` (linear, reaching ``base`` at the last warm-up step);
- then cosine: ``lr = min + (base - min) * (1 + cos(pi * (s - W) / max(T - W, 1))) / 2``.
"""

from __future__ import annotations

import math

import torch


def learning_rate(step: int, base_lr: float, min_lr: float, warmup_steps: int, total_steps: int) -> float:
    """The learning rate of optimiser step ``step`` (see the module docstring)."""
    if warmup_steps < 0 or total_steps < 1:
        raise ValueError(f"warmup_steps must be >= 0 and total_steps >= 1, got {warmup_steps}, {total_steps}")
    if step < warmup_steps:
        return base_lr * (step + 1) / warmup_steps
    progress = min((step - warmup_steps) / max(total_steps - warmup_steps, 1), 1.0)
    return min_lr + (base_lr - min_lr) * 0.5 * (1.0 + math.cos(math.pi * progress))


def make_scheduler(optimizer: torch.optim.Optimizer, base_lr: float, min_lr: float, warmup_steps: int,
                   total_steps: int) -> torch.optim.lr_scheduler.LambdaLR:
    """A ``LambdaLR`` that gives every group :func:`learning_rate` (the groups' lr must be ``base_lr``)."""
    return torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda s: learning_rate(s, base_lr, min_lr, warmup_steps, total_steps) / base_lr)
