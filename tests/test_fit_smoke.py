"""Optimisation smoke test: fitting a random scene to a target image drives the loss down >= 10x."""

import torch

import warpsplat as ws
from scenes import random_scene


def test_fitting_a_small_scene_reduces_the_loss_tenfold(device):
    W, H = 32, 24
    target_scene = random_scene(10, n=60, width=W, height=H)
    tv = {k: (v.to(device) if isinstance(v, torch.Tensor) else v) for k, v in target_scene.items()}
    with torch.no_grad():
        target = ws.render(tv["means"], tv["quats"], tv["log_scales"], tv["opacity_logits"], tv["features"],
                           tv["viewmat"], tv["K"], W, H).rgb
    init = random_scene(11, n=60, width=W, height=H)  # a different random scene of the same kind
    params = {k: init[k].to(device).clone().requires_grad_(True)
              for k in ("means", "quats", "log_scales", "opacity_logits", "features")}
    opt = torch.optim.Adam([
        {"params": [params["means"]], "lr": 2e-3}, {"params": [params["quats"]], "lr": 1e-2},
        {"params": [params["log_scales"]], "lr": 2e-2}, {"params": [params["opacity_logits"]], "lr": 5e-2},
        {"params": [params["features"]], "lr": 3e-2},
    ])
    losses = []
    for _ in range(300):
        out = ws.render(params["means"], params["quats"], params["log_scales"], params["opacity_logits"],
                        params["features"], tv["viewmat"], tv["K"], W, H)
        loss = ((out.rgb - target) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < losses[0] / 10, f"loss {losses[0]:.4g} -> {losses[-1]:.4g}"
