"""Adam over selected rows (issue 31): the step of ``torch.optim.Adam`` for the rows an iteration works
on, the other rows, their moments and their step counts untouched.

The state lives in the mapper's ``torch.optim.Adam`` (so checkpoints, the map's change hooks and a
switch between the dense and the masked step keep working): ``exp_avg`` and ``exp_avg_sq`` as torch
keeps them, ``step`` (torch's one count per parameter tensor: here the number of masked steps taken)
and ``row_step [N]`` float32, each row's own count, advanced only when the row is stepped.

Step counts: torch's Adam gives every row the parameter tensor's count, so a row appended at step
5000 is bias-corrected as if it had 5000 steps behind it (with its moments zero). A row's count here
starts at the parameter's count when it is appended (``remap_optimizer_state`` fills ``row_step`` of
new rows from ``step``), so where every row is stepped every time it equals torch's count and the
step is torch's, bit for bit on the CPU; where rows are skipped, a row's bias correction follows the
steps it took. Chosen over one count per parameter (torch's) because a skipped row's moments did not
decay, and over counts from zero for new rows because that would change today's steps of every row
added after the first iteration (their first step 3x smaller: ``(1 - b1) / sqrt(1 - b2)``).
"""

from __future__ import annotations

from typing import Callable, Optional

import torch

ROW_STEP = "row_step"


def _state_of(optimizer: torch.optim.Adam, p: torch.Tensor) -> dict:
    """``p``'s Adam state, created as torch creates it (zero moments, step 0) plus ``row_step``."""
    state = optimizer.state[p]
    if not state:
        state["step"] = torch.tensor(0.0, dtype=torch.float32)
        state["exp_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)
        state["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.preserve_format)
    if ROW_STEP not in state:  # rows stepped by torch's dense Adam so far carry its count
        state[ROW_STEP] = torch.full((p.shape[0],), float(state["step"]), dtype=torch.float32, device=p.device)
    return state


def masked_adam_step(optimizer: torch.optim.Adam, rows: torch.Tensor, grads: dict,
                     after: Optional[Callable[[str, torch.Tensor, torch.Tensor], torch.Tensor]] = None) -> None:
    """One Adam step of the ``rows [M]`` (int64, on the parameters' device) of every parameter group.

    ``grads``: ``{group name: gradient [M, ...] of the selected rows}`` (a group without one is not
    stepped); ``after(name, before [M, ...], stepped [M, ...]) -> [M, ...]``: what the rows become
    (e.g. a mean's step scaled by its depth variance, colours clamped), default ``stepped``. Only
    ``weight_decay`` 0, no amsgrad, no maximize (the mapper's Adam).
    """
    for group in optimizer.param_groups:
        grad = grads.get(group["name"])
        if grad is None:
            continue
        if group["weight_decay"] or group["amsgrad"] or group["maximize"]:
            raise ValueError("masked_adam_step supports plain Adam only (no weight_decay, amsgrad or maximize)")
        (p,) = group["params"]
        lr, (beta1, beta2), eps = group["lr"], group["betas"], group["eps"]
        state = _state_of(optimizer, p)
        state["step"] += 1
        steps = state[ROW_STEP].index_select(0, rows) + 1  # [M]
        state[ROW_STEP].index_copy_(0, rows, steps)
        exp_avg = state["exp_avg"].index_select(0, rows)
        exp_avg_sq = state["exp_avg_sq"].index_select(0, rows)
        grad = grad.to(p.dtype)
        exp_avg.lerp_(grad, 1 - beta1)
        exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
        # torch: python floats (double) step_size = lr / (1 - b1^t), sqrt(1 - b2^t), cast to float32 by the ops
        t = steps.double()
        shape = (-1,) + (1,) * (p.dim() - 1)
        step_size = (lr / (1 - beta1 ** t)).to(p.dtype).view(shape)
        bias2_sqrt = torch.sqrt(1 - beta2 ** t).to(p.dtype).view(shape)
        denom = (exp_avg_sq.sqrt() / bias2_sqrt).add_(eps)
        with torch.no_grad():
            before = p.detach().index_select(0, rows)
            stepped = before + (-step_size) * exp_avg / denom  # addcdiv_'s order: self + value * t1 / t2
            if after is not None:
                stepped = after(group["name"], before, stepped)
            p.detach().index_copy_(0, rows, stepped)
        state["exp_avg"].index_copy_(0, rows, exp_avg)
        state["exp_avg_sq"].index_copy_(0, rows, exp_avg_sq)
