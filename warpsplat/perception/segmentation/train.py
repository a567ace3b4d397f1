"""Training of a zoo model on a spirals data set with the seed paper's recipe, resumable.

Recipe (defaults, :class:`TrainConfig`): AdamW (lr 3e-4, weight decay 5e-4), batch 8 with 4
accumulation steps (one optimiser step per 32 images), 5 linear warm-up epochs then cosine decay to
1e-7 (:mod:`.schedule`, per optimiser step), loss 0.2 CE + 0.4 Dice + 0.4 focal (gamma 3, alpha
0.25), 40 epochs, kornia augmentations (:mod:`.augment`), bf16 autocast on CUDA.

The output folder is a model directory (:class:`~.model.SegmentationModel`, the best validation
mIoU so far) plus ``train_state.pt`` (everything needed to go on: weights, optimiser, schedule, RNG,
position in the epoch), ``history.json`` and ``curves.png``. Running again with the same settings
resumes where the last run stopped (after a kill: from the last saved state; the state is written
at every epoch end, every ``checkpoint_minutes`` and when ``max_minutes`` runs out), and on the CPU a
resumed run equals an uninterrupted one exactly. Each epoch visits the training frames in the order
of ``randperm(N, seed * 100003 + epoch)``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import torch
from tqdm import tqdm

from ...checkpoint import load as load_checkpoint
from ...checkpoint import save_atomic
from ...constants import (NUM_CLASSES, SEG_ACCUMULATION, SEG_BATCH_SIZE, SEG_CHECKPOINT_MINUTES, SEG_EPOCHS,
                          SEG_LR, SEG_MIN_LR, SEG_WARMUP_EPOCHS, SEG_WEIGHT_DECAY)
from .augment import RoverAugment, random_crop
from .curves import plot_curves
from .data import SplitImages, load_split
from .losses import SegLossConfig, segmentation_loss
from .model import CARD_FILE, SegmentationModel, read_card
from .schedule import make_scheduler
from .scoring import score_split
from .zoo import check_arch, default_encoder

STATE_FILE = "train_state.pt"
HISTORY_FILE = "history.json"
CURVES_FILE = "curves.png"
STATE_FORMAT = "warpsplat.SegmentationTraining"
STATE_VERSION = 1


@dataclass
class TrainConfig:
    """Everything that determines a training run (a resumed run must have the same)."""

    arch: str = "manet"
    encoder: Optional[str] = None  # None: the architecture's default encoder
    arch_options: dict = field(default_factory=dict)  # e.g. {"decoder_channels": [128, 64, 32, 16, 16]}
    encoder_weights: Optional[str] = None  # "imagenet" to start from downloaded ImageNet weights
    size: Optional[tuple] = None  # (W, H) px the frames are resized to; None: the data set's size
    crop: Optional[tuple] = None  # (W, H) px: train on random windows of this size (validate on whole frames)
    epochs: int = SEG_EPOCHS
    batch_size: int = SEG_BATCH_SIZE
    accumulation: int = SEG_ACCUMULATION
    lr: float = SEG_LR
    min_lr: float = SEG_MIN_LR
    weight_decay: float = SEG_WEIGHT_DECAY
    warmup_epochs: float = SEG_WARMUP_EPOCHS
    loss: SegLossConfig = field(default_factory=SegLossConfig)
    augment: bool = True
    amp: bool = True  # bf16 autocast on CUDA (ignored on the CPU)
    seed: int = 0
    init: Optional[str] = None  # a model directory whose weights start the run (fresh optimiser and schedule)

    def __post_init__(self):
        self.arch = check_arch(self.arch)
        self.encoder = default_encoder(self.arch) if self.encoder is None else self.encoder
        if isinstance(self.loss, dict):
            self.loss = SegLossConfig(**self.loss)
        for name in ("size", "crop"):
            v = getattr(self, name)
            if v is not None:
                if len(v) != 2 or not all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in v):
                    raise ValueError(f"{name} must be (width, height) in px, got {v!r}")
                setattr(self, name, (int(v[0]), int(v[1])))
        for name in ("epochs", "batch_size", "accumulation"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an int >= 1, got {v!r}")
        if not (0 < self.lr < 1 and 0 <= self.min_lr <= self.lr):
            raise ValueError(f"lr must lie in (0, 1) and min_lr in [0, lr], got {self.lr}, {self.min_lr}")
        if not (0 <= self.weight_decay < 1 and 0 <= self.warmup_epochs <= self.epochs):
            raise ValueError(f"weight_decay must lie in [0, 1) and warmup_epochs in [0, epochs], "
                             f"got {self.weight_decay}, {self.warmup_epochs}")

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        if d["loss"]["class_weights"] is None:  # as runs before class weights and init existed saved it
            del d["loss"]["class_weights"]
        if d["init"] is None:
            del d["init"]
        return json.loads(json.dumps(d))  # tuples -> lists, as they come back from a checkpoint


def _group_batches(n: int, cfg: TrainConfig, epoch: int) -> list[list[torch.Tensor]]:
    """The epoch's micro-batches of frame indices, grouped by optimiser step."""
    perm = torch.randperm(n, generator=torch.Generator().manual_seed(cfg.seed * 100003 + epoch))
    batches = [perm[i:i + cfg.batch_size] for i in range(0, n, cfg.batch_size)]
    return [batches[i:i + cfg.accumulation] for i in range(0, len(batches), cfg.accumulation)]


class _Run:
    """The mutable state of one training run and how it is saved."""

    def __init__(self, cfg: TrainConfig, device: torch.device, num_train: int):
        self.cfg = cfg
        self.device = device
        self.steps_per_epoch = math.ceil(math.ceil(num_train / cfg.batch_size) / cfg.accumulation)
        self.total_steps = cfg.epochs * self.steps_per_epoch
        self.warmup_steps = min(round(cfg.warmup_epochs * self.steps_per_epoch), self.total_steps)
        self.model = SegmentationModel(cfg.arch, cfg.encoder, NUM_CLASSES, cfg.encoder_weights, cfg.arch_options,
                                       cfg.size).to(device)
        self.optimizer = torch.optim.AdamW(self.model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.scheduler = make_scheduler(self.optimizer, cfg.lr, cfg.min_lr, self.warmup_steps, self.total_steps)
        self.epoch, self.group, self.step = 0, 0, 0
        self.loss_sum, self.frames_seen = 0.0, 0  # of the current epoch
        self.history: list[dict] = []
        self.best = {"epoch": None, "val_mean_iou": -1.0}
        self.seconds = 0.0  # training time over all calls

    def state_dict(self) -> dict:
        return {"format": STATE_FORMAT, "version": STATE_VERSION, "config": self.cfg.to_dict(),
                "epoch": self.epoch, "group": self.group, "step": self.step, "loss_sum": self.loss_sum,
                "frames_seen": self.frames_seen, "history": self.history, "best": self.best,
                "seconds": self.seconds, "model": self.model.net.network.state_dict(),
                "optimizer": self.optimizer.state_dict(), "scheduler": self.scheduler.state_dict(),
                "rng": torch.get_rng_state(),
                "cuda_rng": torch.cuda.get_rng_state() if self.device.type == "cuda" else None}

    def load_state_dict(self, state: dict, path: Path) -> None:
        if state.get("format") != STATE_FORMAT or state.get("version") != STATE_VERSION:
            raise ValueError(f"{path}: not a {STATE_FORMAT} state of version {STATE_VERSION}")
        if state["config"] != self.cfg.to_dict():
            diff = sorted(k for k in state["config"] if state["config"][k] != self.cfg.to_dict().get(k))
            raise ValueError(f"{path}: holds a run with other settings ({', '.join(diff)}); "
                             "use the same settings to resume, or overwrite to start again")
        self.model.net.network.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.scheduler.load_state_dict(state["scheduler"])
        for name in ("epoch", "group", "step", "loss_sum", "frames_seen", "history", "best", "seconds"):
            setattr(self, name, state[name])
        torch.set_rng_state(state["rng"])
        if self.device.type == "cuda" and state.get("cuda_rng") is not None:
            torch.cuda.set_rng_state(state["cuda_rng"])


def init_weights(model: SegmentationModel, model_dir) -> None:
    """Copy the weights of the model directory ``model_dir`` (fp16 or fp32) into ``model``, whose
    architecture, encoder, options and classes must be the same; errors name the directory."""
    source = SegmentationModel.load(model_dir, "cpu")
    keys = ("arch", "encoder", "num_classes", "arch_options")
    theirs, ours = ({k: c[k] for k in keys} for c in (source.config, model.config))
    if json.loads(json.dumps(theirs)) != json.loads(json.dumps(ours)):
        raise ValueError(f"init: {model_dir} holds {theirs}, not the run's {ours}")
    model.net.network.load_state_dict(source.net.network.state_dict())


def _device_name(device: torch.device) -> str:
    return torch.cuda.get_device_name(device) if device.type == "cuda" else f"cpu ({torch.get_num_threads()} threads)"


def train_segmentation(dataset_dir, out_dir, config: Optional[TrainConfig] = None, device="cpu",
                       max_minutes: Optional[float] = None, progress: bool = True, overwrite: bool = False,
                       command: str = "", data: Optional[dict] = None) -> dict:
    """Train (or resume training) into ``out_dir``; returns ``{"complete", "epoch", "best", "history", ...}``.

    ``max_minutes`` bounds this call's time (after one optimiser step at least): it stops at a step boundary, saves
    the state and returns ``complete=False`` (run again to go on). ``data`` may hold the ``train`` and
    ``val`` :class:`~.data.SplitImages` already in memory (else they are read from ``dataset_dir``).
    """
    cfg = config or TrainConfig()
    if not isinstance(cfg, TrainConfig):
        raise TypeError(f"config must be a TrainConfig, got {type(cfg).__name__}")
    if max_minutes is not None and not max_minutes > 0:
        raise ValueError(f"max_minutes must be > 0, got {max_minutes}")
    device = torch.device(device)
    out = Path(out_dir)
    state_path = out / STATE_FILE
    if overwrite and state_path.exists():
        state_path.unlink()
    if cfg.init is not None and not state_path.exists():
        read_card(Path(cfg.init) / CARD_FILE)  # a bad --init fails before the data are read
    start = time.perf_counter()
    if data is None:
        data = {s: load_split(dataset_dir, s, cfg.size, progress) for s in ("train", "val")}
    train, val = data["train"], data["val"]
    if not isinstance(train, SplitImages) or not isinstance(val, SplitImages):
        raise TypeError("data must map 'train' and 'val' to SplitImages")
    torch.manual_seed(cfg.seed)
    run = _Run(cfg, device, len(train))
    if state_path.exists():
        run.load_state_dict(load_checkpoint(state_path), state_path)
    elif cfg.init is not None:
        init_weights(run.model, cfg.init)
    if run.epoch >= cfg.epochs:
        return _summary(run, out, True)
    images = train.images.to(device)  # uint8, once
    labels = train.labels.to(device)
    H, W = images.shape[1:3]
    if cfg.crop is not None:
        W, H = min(cfg.crop[0], W), min(cfg.crop[1], H)
    augment = RoverAugment(H, W).to(device) if cfg.augment else None
    amp = cfg.amp and device.type == "cuda"
    meta = _dataset_meta(dataset_dir)
    bar = tqdm(total=run.total_steps, initial=run.step, desc=f"train {cfg.arch}/{cfg.encoder}", unit="step",
               disable=not progress, dynamic_ncols=True)
    last_save, group_seconds, steps_now = time.perf_counter(), 0.0, 0  # every call makes at least one step
    run.model.train()
    complete = True
    while run.epoch < cfg.epochs:
        groups = _group_batches(len(train), cfg, run.epoch)
        while run.group < len(groups):
            now = time.perf_counter()
            if max_minutes is not None and steps_now and now - start + group_seconds > 60.0 * max_minutes:
                complete = False
                break
            t0 = now
            group = groups[run.group]
            count = sum(len(b) for b in group)
            for idx in group:
                x = images[idx.to(device)].permute(0, 3, 1, 2).float() / 255.0
                y = labels[idx.to(device)].long()
                if cfg.crop is not None:
                    x, y = random_crop(x, y, cfg.crop)
                if augment is not None:
                    x, y = augment(x, y)
                with torch.autocast(device.type, dtype=torch.bfloat16, enabled=amp):
                    logits = run.model(x)
                loss, _ = segmentation_loss(logits.float(), y, cfg.loss)
                (loss * (len(idx) / count)).backward()
                run.loss_sum += float(loss.detach()) * len(idx)
                run.frames_seen += len(idx)
            run.optimizer.step()
            run.optimizer.zero_grad(set_to_none=True)
            run.scheduler.step()
            run.step += 1
            run.group += 1
            steps_now += 1
            group_seconds = time.perf_counter() - t0
            run.seconds += group_seconds
            bar.update()
            bar.set_postfix(epoch=run.epoch + 1, loss=f"{run.loss_sum / max(run.frames_seen, 1):.4f}",
                            val_miou=f"{100 * run.history[-1]['val_mean_iou']:.1f}" if run.history else "-")
            if time.perf_counter() - last_save > 60.0 * SEG_CHECKPOINT_MINUTES:
                save_atomic(run.state_dict(), state_path)
                last_save = time.perf_counter()
        if not complete:
            break
        _end_epoch(run, val, out, meta, command, device)
        save_atomic(run.state_dict(), state_path)
        last_save = time.perf_counter()
    bar.close()
    if not complete:
        save_atomic(run.state_dict(), state_path)
    return _summary(run, out, complete)


def _end_epoch(run: _Run, val: SplitImages, out: Path, meta: dict, command: str, device: torch.device) -> None:
    """Score the validation split, log the epoch, keep the best model, redraw the curves."""
    cfg = run.cfg
    scores = score_split(run.model, val, max(cfg.batch_size, 1), cfg.loss)
    row = {"epoch": run.epoch + 1, "step": run.step, "lr": run.optimizer.param_groups[0]["lr"],
           "train_loss": run.loss_sum / max(run.frames_seen, 1), "val_loss": scores["loss"],
           "val_mean_iou": scores["mean_iou"], "val_pixel_accuracy": scores["pixel_accuracy"],
           "val_iou": scores["iou"], "seconds": run.seconds}
    run.history.append(row)
    run.epoch += 1
    run.group, run.loss_sum, run.frames_seen = 0, 0.0, 0
    if scores["mean_iou"] > run.best["val_mean_iou"]:
        run.best = {"epoch": row["epoch"], "val_mean_iou": scores["mean_iou"]}
        run.model.save(out, training={**meta, "recipe": cfg.to_dict(), "command": command,
                                      "epochs_done": run.epoch, "best_epoch": row["epoch"],
                                      "train_seconds": run.seconds, "device": _device_name(device)},
                       validation={k: scores[k] for k in ("mean_iou", "pixel_accuracy", "iou")})
    tmp = out / (HISTORY_FILE + ".tmp")
    tmp.write_text(json.dumps({"config": cfg.to_dict(), "best": run.best, "history": run.history}, indent=2))
    os.replace(tmp, out / HISTORY_FILE)
    plot_curves(run.history, out / CURVES_FILE)


def _dataset_meta(dataset_dir) -> dict:
    try:
        meta = json.loads((Path(dataset_dir) / "meta.json").read_text())
    except (OSError, ValueError):
        meta = {}
    return {"dataset": str(dataset_dir), "preset": meta.get("preset"), "dataset_seed": meta.get("seed")}


def _summary(run: _Run, out: Path, complete: bool) -> dict:
    return {"complete": complete, "epoch": run.epoch, "epochs": run.cfg.epochs, "step": run.step,
            "total_steps": run.total_steps, "best": run.best, "history": run.history, "out": str(out),
            "seconds": run.seconds}


def finish_training(dataset_dir, out_dir, device="cpu", progress: bool = True) -> Optional[dict]:
    """Score the best model of a finished run on the test split at the data set's size (through
    :meth:`~.model.SegmentationModel.probabilities`) and add the scores to its card; None if the
    data set has no test frames."""
    from .model import update_card

    try:
        test = load_split(dataset_dir, "test", None, progress)
    except ValueError:
        return None
    model = SegmentationModel.load(out_dir, device)
    scores = score_split(model, test, native=True)
    scores.pop("loss")
    update_card(out_dir, test={**scores, "frames": len(test), "size": list(test.images.shape[2:0:-1])})
    return scores
