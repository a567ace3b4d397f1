"""Training RAFT-Stereo on simulator stereo pairs: the sequence loss over the update iterations
(weights ``gamma^(N - 1 - i)``, gamma 0.9) on the L1 disparity error, random crops and camera
augmentations (:mod:`..stereo_augment`), with the depth recipe of :mod:`..depth_training`."""

from __future__ import annotations

import functools
from pathlib import Path

import torch

from ...constants import STEREO_AUGMENTATIONS
from ...constants import STEREO_LOSS_GAMMA as LOSS_GAMMA
from ...constants import STEREO_MAX_DISPARITY as MAX_DISPARITY
from ...distributed import unwrap
from ...eval.depth_metrics import DepthAccumulator
from ..base import depth_from_disparity
from ..depth_training import TrainSettings, train
from ..stereo_augment import augment_stereo
from ..training_data import CropPairs, open_sequences, photometric
from . import io
from .config import PRESETS, RaftStereoConfig
from .model import RAFTStereo

VAL_FRAMES = 40  # validation frames scored at the end (spread over the split)


def disparity_target(depth: torch.Tensor, fx: torch.Tensor, baseline: torch.Tensor):
    """(disparity, valid) of ground-truth depth: fx B / z, 0 for sky (inf).  # [B, H, W] -> [B, H, W] x2"""
    fb = (fx * baseline).view(-1, 1, 1)
    sky = torch.isinf(depth)
    ok = torch.isfinite(depth) & (depth > 0)
    disp = torch.where(ok, fb / depth.clamp_min(1e-6), torch.zeros_like(depth))
    return disp, (ok | sky) & (disp < MAX_DISPARITY)


def sequence_loss(predictions: list, disparity: torch.Tensor, valid: torch.Tensor, gamma: float = LOSS_GAMMA):
    """sum_i gamma^(N-1-i) mean_valid |(-field_i) - d|.  # predictions: N x [B, 1, H, W]; d, valid: [B, H, W]"""
    n = len(predictions)
    v = valid.float()
    denom = v.sum().clamp_min(1.0)
    total = 0.0
    for i, field in enumerate(predictions):
        err = (-field[:, 0].float() - disparity).abs()
        total = total + gamma ** (n - 1 - i) * (err * v).sum() / denom
    return total


def stereo_loss(model: RAFTStereo, batch: dict, gen: torch.Generator, amp: bool, augment: str = "camera"):
    """The sequence loss of one batch after its augmentation: ``camera`` (:mod:`..stereo_augment`: zoom,
    rectification error, colour, exposure, vignetting, blur, noise), ``photometric`` (colour jitter,
    gamma and noise only) or ``none``."""
    if augment not in STEREO_AUGMENTATIONS:
        raise ValueError(f"augment must be one of {STEREO_AUGMENTATIONS}, got {augment!r}")
    if augment == "camera":
        batch = augment_stereo(batch, gen)
    left, right = batch["left"].float(), batch["right"].float()
    if augment == "photometric":
        left, right = photometric(left, gen), photometric(right, gen)
    disp, valid = disparity_target(batch["depth"], batch["fx"], batch["baseline"])
    preds = model(left, right, iters=unwrap(model).cfg.train_iters, amp=amp)  # model: maybe DDP-wrapped
    return sequence_loss(preds, disp, valid)


@torch.no_grad()
def validate(model: RAFTStereo, sequences: list, device, frames: int = VAL_FRAMES, iters: int | None = None) -> dict:
    """End-point error (px), >1 px / >3 px outlier rates and depth metrics (up to 20 m, every valid GT
    pixel counted: no-estimate pixels are misses only through coverage here) on up to ``frames`` frames."""
    items = [(s, i) for s in sequences for i in range(len(s))]
    if not items:
        return {}
    step = max(1, len(items) // frames)
    acc, epe, n, out1, out3 = DepthAccumulator(), 0.0, 0, 0, 0
    for s, i in items[::step][:frames]:
        f = s[i]
        left = f.rgb.permute(2, 0, 1)[None].float().to(device)
        right = f.right.permute(2, 0, 1)[None].float().to(device)
        d = model.disparity(left, right, iters=iters)[0].cpu()
        gt, valid = disparity_target(f.depth[None], f.K[0, 0].view(1), torch.tensor([f.baseline]))
        gt, valid = gt[0], valid[0]
        e = (d - gt).abs()[valid]
        epe, n = epe + float(e.sum()), n + int(valid.sum())
        out1, out3 = out1 + int((e > 1).sum()), out3 + int((e > 3).sum())
        acc.update(depth_from_disparity(d, float(f.K[0, 0]), f.baseline), f.depth)
    scores = acc.compute().as_dict()
    return {"frames": min(frames, len(items[::step])), "epe_px": epe / max(n, 1), "bad1": out1 / max(n, 1),
            "bad3": out3 / max(n, 1), **{f"depth_{k}": v for k, v in scores.items()}}


def train_stereo(data, out_dir, preset: str | RaftStereoConfig = "small", settings: TrainSettings = TrainSettings(),
                 device: str = "cpu", progress: bool = True, augment: str = "camera", init=None) -> dict:
    """Train (or continue training) a RAFT-Stereo model folder ``out_dir`` on the ``train`` split of
    ``data`` (spirals sets / traverses), validate on their ``val`` split. Returns the summary.
    ``init``: a model folder whose (fp16) weights start a new run (fresh optimiser and schedule; its
    config is used, ``preset`` ignored); a saved training state in ``out_dir`` still wins."""
    if augment not in STEREO_AUGMENTATIONS:
        raise ValueError(f"augment must be one of {STEREO_AUGMENTATIONS}, got {augment!r}")
    if init is not None:
        model, _ = io.load(init)
        model.train()
    else:
        cfg = preset if isinstance(preset, RaftStereoConfig) else PRESETS.get(preset)
        if cfg is None:
            raise ValueError(f"preset must be one of {sorted(PRESETS)} or a RaftStereoConfig, got {preset!r}")
    train_seqs, val_seqs = open_sequences(data, "train"), open_sequences(data, "val")
    torch.manual_seed(settings.seed)
    if init is None:
        model = RAFTStereo(cfg)
    card = {"kind": io.KIND, "description": "RAFT-Stereo trained from scratch on warpsplat's synthetic lunar stereo pairs",
            "training": {"data": [str(d) for d in ([data] if isinstance(data, (str, Path)) else data)],
                         "train_frames": sum(len(s) for s in train_seqs), "val_frames": sum(len(s) for s in val_seqs),
                         "loss": f"sequence L1 disparity loss, gamma {LOSS_GAMMA}", "optimizer": "AdamW + OneCycle",
                         "augmentation": f"random crops, then {augment!r} (warpsplat.perception.raft_stereo."
                                         "train.stereo_loss)", "init": None if init is None else str(init)}}
    return train(out_dir, model, CropPairs(train_seqs, settings.crop, settings.seed),
                 functools.partial(stereo_loss, augment=augment),
                 lambda m, path, c: io.save(m, path, c),
                 (lambda m: validate(m, val_seqs, device)) if val_seqs else None, settings, device, card, progress)
