"""warpsplat's small monocular model: the Depth Anything V2 architecture (a DINOv2 ViT encoder with a
DPT decoder, ``transformers``' ``DepthAnythingForDepthEstimation``) at a few million parameters,
trained from scratch on the simulator's spirals data (no pretrained weights: unlike the seed paper's
networks, it has only ever seen synthetic lunar images). It predicts relative inverse depth, trained
with the scale-and-shift-invariant L1 loss (MiDaS / Depth Anything); :class:`~.estimator.MonoDepth`
makes it metric with the sparse scale fit. Its folder is a transformers model folder plus ``card.json``."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import torch
import torch.nn.functional as F

from ..model_card import write_card
from ..depth_training import TrainSettings, train
from ..training_data import CropPairs, open_sequences, photometric
from .adapter import IMAGENET_MEAN, IMAGENET_STD
from .hf import transformers

KIND = "mono-depth"
WEIGHTS_FILE = "model.safetensors"  # what save_pretrained writes
PATCH = 14
SIZES = {  # name -> (ViT width, layers, heads, DPT fusion width)
    "small": (192, 6, 3, 64),
    "tiny": (32, 4, 2, 16),
}


def small_config(size: str = "small"):
    """The transformers config of the small (or the test-sized ``tiny``) model."""
    if size not in SIZES:
        raise ValueError(f"size must be one of {sorted(SIZES)}, got {size!r}")
    width, layers, heads, fusion = SIZES[size]
    T = transformers()
    idx = [max(1, layers * k // 4) for k in (1, 2, 3, 4)]
    backbone = T.Dinov2Config(hidden_size=width, num_hidden_layers=layers, num_attention_heads=heads, mlp_ratio=4,
                              image_size=518, patch_size=PATCH, out_indices=idx, reshape_hidden_states=False)
    return T.DepthAnythingConfig(backbone_config=backbone, reassemble_hidden_size=width,
                                 neck_hidden_sizes=[width // 4, width // 2, width, 2 * width],
                                 fusion_hidden_size=fusion, head_hidden_size=max(8, fusion // 2),
                                 depth_estimation_type="relative")


def build_small_model(size: str = "small", seed: int = 0):
    """A freshly initialised model. The DPT neck and head get PyTorch's default (Kaiming-uniform)
    convolution init instead of transformers' N(0, 0.02), under which the output of an untrained
    model is constant to 1e-7 and the scale-invariant loss has no gradient; the head ends in a ReLU
    (relative inverse depth >= 0) and its last bias starts at 1 so that the ReLU passes gradients."""
    torch.manual_seed(seed)
    model = transformers().DepthAnythingForDepthEstimation(small_config(size))
    with torch.no_grad():
        for m in list(model.neck.modules()) + list(model.head.modules()):
            if isinstance(m, (torch.nn.Conv2d, torch.nn.ConvTranspose2d)):
                m.reset_parameters()
        model.head.conv3.bias.fill_(1.0)
    return model


def save_small_model(model, path, card: dict) -> Path:
    """transformers folder (fp16 safetensors) + ``card.json``."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    copy.deepcopy(model).half().save_pretrained(str(path))
    write_card(path, KIND, WEIGHTS_FILE, "float16", int(sum(p.numel() for p in model.parameters())),
               {**card, "architecture": "Depth Anything V2 (DINOv2 ViT + DPT head), from scratch"})
    return path


def ssi_loss(pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Scale-and-shift-invariant L1: per image the least-squares ``s pred + t`` against the target on
    the valid pixels, L1 of the aligned error over the target's mean absolute deviation.
    # [B, H, W] x3 -> scalar"""
    v = valid.float()
    n = v.sum((1, 2)).clamp_min(1.0)
    p, y = pred.float() * v, target * v
    sp, sy, spp, spy = p.sum((1, 2)), y.sum((1, 2)), (p * p).sum((1, 2)), (p * y).sum((1, 2))
    det = n * spp - sp * sp  # n^2 var(pred): a constant prediction gets s = 0
    s = torch.where(det > 1e-10 * n * n, (n * spy - sp * sy) / det.clamp_min(1e-30), torch.zeros_like(det))
    t = (sy - s * sp) / n
    err = ((s.view(-1, 1, 1) * pred + t.view(-1, 1, 1) - target).abs() * v).sum((1, 2)) / n
    mean = sy / n
    scale = ((target - mean.view(-1, 1, 1)).abs() * v).sum((1, 2)) / n
    return (err / scale.clamp_min(1e-6)).mean()


def inverse_depth_target(depth: torch.Tensor):
    """(1 / z, valid): sky (inf) is 0 and valid, 0 / NaN invalid.  # [B, H, W] -> [B, H, W] x2"""
    ok = torch.isfinite(depth) & (depth > 0)
    valid = ok | torch.isinf(depth)
    return torch.where(ok, 1.0 / depth.clamp_min(1e-6), torch.zeros_like(depth)), valid


def _normalise(images: torch.Tensor) -> torch.Tensor:
    mean = torch.tensor(IMAGENET_MEAN, device=images.device).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD, device=images.device).view(1, 3, 1, 1)
    return (images / 255.0 - mean) / std


def mono_loss(model, batch: dict, gen: torch.Generator, amp: bool, augment: bool = True):
    x = batch["left"].float()
    if augment:
        x = photometric(x, gen)
    H, W = x.shape[-2:]
    h, w = PATCH * max(1, H // PATCH), PATCH * max(1, W // PATCH)  # crop to whole patches
    x, depth = x[..., :h, :w], batch["depth"][..., :h, :w]
    with torch.autocast("cuda", dtype=torch.float16, enabled=amp):
        pred = model(pixel_values=_normalise(x)).predicted_depth
    pred = F.interpolate(pred.float()[:, None], (h, w), mode="bilinear", align_corners=False)[:, 0]
    target, valid = inverse_depth_target(depth)
    return ssi_loss(pred, target, valid)


@torch.no_grad()
def validate(model, sequences: list, device, frames: int = 40) -> dict:
    """Mean scale-and-shift-invariant loss on up to ``frames`` validation frames."""
    items = [(s, i) for s in sequences for i in range(len(s))]
    step = max(1, len(items) // frames)
    losses = []
    for s, i in items[::step][:frames]:
        f = s[i]
        batch = {"left": f.rgb.permute(2, 0, 1)[None].to(device), "depth": f.depth[None].to(device)}
        losses.append(float(mono_loss(model, batch, None, False, augment=False)))
    return {"frames": len(losses), "ssi_loss": sum(losses) / max(1, len(losses))}


def train_mono(data, out_dir, size: str = "small", settings: TrainSettings = TrainSettings(), device: str = "cpu",
               progress: bool = True) -> dict:
    """Train (or continue) the small monocular model folder ``out_dir`` on ``data``'s train split."""
    train_seqs, val_seqs = open_sequences(data, "train"), open_sequences(data, "val")
    model = build_small_model(size, settings.seed)
    card = {"kind": KIND, "description": "Depth-Anything-V2-style monocular model trained from scratch on warpsplat's synthetic "
                           "spirals data (relative inverse depth; metric through the sparse scale fit)",
            "size": size,
            "training": {"data": [str(d) for d in ([data] if isinstance(data, (str, Path)) else data)],
                         "train_frames": sum(len(s) for s in train_seqs), "loss": "scale-and-shift-invariant L1",
                         "optimizer": "AdamW + OneCycle", "augmentation": "random crops, kornia colour jitter"}}
    return train(out_dir, model, CropPairs(train_seqs, settings.crop, settings.seed), mono_loss, save_small_model,
                 (lambda m: validate(m, val_seqs, device)) if val_seqs else None, settings, device, card, progress)
