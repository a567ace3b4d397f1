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
of ``randperm(N, seed * 100003 + epoch)``. The loop is the one the depth models share
(:mod:`..training`); under torchrun each process takes its share of every step.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import torch

from ...distributed import barrier, is_main, world_size
from ...constants import (NUM_CLASSES, SEG_ACCUMULATION, SEG_BATCH_SIZE, SEG_CHECKPOINT_MINUTES, SEG_EPOCHS,
                          SEG_LR, SEG_MIN_LR, SEG_WARMUP_EPOCHS, SEG_WEIGHT_DECAY)
from ..training import (STATE_FILE, STATE_FORMAT, STATE_VERSION, Budget, Recipe, TrainingLoop, check_model_out,
                        device_name)
from .augment import RoverAugment, random_crop, resize_batch, scaled_window
from .curves import plot_curves
from .data import SplitImages, load_split
from .losses import SegLossConfig, segmentation_loss
from .model import CARD_FILE, KIND, SegmentationModel, autocast, conv_memory_format, read_card
from .schedule import make_scheduler
from .scoring import score_split
from .zoo import check_arch, default_encoder

HISTORY_FILE = "history.json"
CURVES_FILE = "curves.png"
LEGACY_STATE_FORMAT = "warpsplat.SegmentationTraining"  # this loop's state before the shared one (version 1)


@dataclass
class TrainConfig:
    """Everything that determines a training run (a resumed run must have the same)."""

    arch: str = "manet"
    encoder: Optional[str] = None  # None: the architecture's default encoder
    arch_options: dict = field(default_factory=dict)  # e.g. {"decoder_channels": [128, 64, 32, 16, 16]}
    encoder_weights: Optional[str] = None  # "imagenet" to start from downloaded ImageNet weights
    size: Optional[tuple] = None  # (W, H) px the frames are resized to; None: the data set's size
    crop: Optional[tuple] = None  # (W, H) px: train on random windows of this size (validate on whole frames)
    # image scales a micro-batch is drawn at, uniformly (e.g. (1.0, 0.5, 0.3125): one model for a
    # 1024x768 and a 320x240 camera of the same field of view); None: the frames' own scale only
    scales: Optional[tuple] = None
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
        if self.scales is not None:
            scales = tuple(self.scales)
            if not scales or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v <= 1
                                     for v in scales):
                raise ValueError(f"scales (--scales) must be numbers in (0, 1], got {self.scales!r}")
            self.scales = tuple(float(v) for v in scales)
        for name in ("epochs", "batch_size", "accumulation"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an int >= 1, got {v!r}")
        if not (0 < self.lr < 1 and 0 <= self.min_lr <= self.lr):
            raise ValueError(f"lr must lie in (0, 1) and min_lr in [0, lr], got {self.lr}, {self.min_lr}")
        if not 0 <= self.weight_decay < 1:
            raise ValueError(f"weight_decay (--weight-decay) must lie in [0, 1), got {self.weight_decay}")
        if not 0 <= self.warmup_epochs <= self.epochs:
            raise ValueError(f"warmup_epochs (--warmup-epochs) must lie in [0, epochs (--epochs) = {self.epochs}], "
                             f"got {self.warmup_epochs}")

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        if d["loss"]["class_weights"] is None:  # as runs before class weights and init existed saved it
            del d["loss"]["class_weights"]
        for name in ("init", "scales"):  # as runs before these options existed saved it
            if d[name] is None:
                del d[name]
        return json.loads(json.dumps(d))  # tuples -> lists, as they come back from a checkpoint


class SplitFrames(torch.utils.data.Dataset):
    """The training frames, in memory on the training device, fetched a micro-batch at a time."""

    def __init__(self, images: torch.Tensor, labels: torch.Tensor):
        self.images, self.labels = images, labels  # [N, H, W, 3] uint8, [N, H, W] uint8

    def __len__(self) -> int:
        return len(self.images)

    def __getitems__(self, indices: list[int]) -> dict:
        idx = torch.as_tensor(indices, device=self.images.device)
        return {"images": self.images[idx], "labels": self.labels[idx]}


class SegmentationRecipe(Recipe):
    """The seed paper's recipe on the shared loop: epoch ``e`` visits the frames in the order of
    ``randperm(N, seed * 100003 + e)``, ``accumulation`` micro-batches of ``batch_size`` per optimiser
    step; the validation split is scored, the best model kept and the curves drawn at each epoch end."""

    option_names = {"augment": "augmentation (--no-augment)", "amp": "bf16 autocast (--no-amp)"}
    card_kind = KIND
    restart_hint = "another --out, or --overwrite"

    def __init__(self, cfg: TrainConfig, device: torch.device, train: SplitImages, val: SplitImages, out: Path,
                 meta: dict, command: str):
        self.cfg, self.device, self.val, self.out, self.meta, self.command = cfg, device, val, out, meta, command
        self.name = f"train {cfg.arch}/{cfg.encoder}"
        self.num_train = len(train)
        self.batch_size = cfg.batch_size
        self.steps_per_epoch = math.ceil(math.ceil(self.num_train / cfg.batch_size) / cfg.accumulation)
        self.total_steps = cfg.epochs * self.steps_per_epoch
        self.warmup_steps = min(round(cfg.warmup_epochs * self.steps_per_epoch), self.total_steps)
        self.memory_format = conv_memory_format(device)
        self.model = SegmentationModel(cfg.arch, cfg.encoder, NUM_CLASSES, cfg.encoder_weights, cfg.arch_options,
                                       cfg.size).to(device, memory_format=self.memory_format)
        self.optimizer = torch.optim.AdamW(self.model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.scheduler = make_scheduler(self.optimizer, cfg.lr, cfg.min_lr, self.warmup_steps, self.total_steps)
        self.loss_sum, self.frames_seen = 0.0, 0  # of the current epoch
        self.history: list[dict] = []
        self.best = {"epoch": None, "val_mean_iou": -1.0}
        self.dataset = None  # the frames go to the device only when there is something to train
        self.train_split = train

    def prepare(self) -> None:
        """Put the training frames on the device and build the augmentation at the training size."""
        images, labels = self.train_split.images.to(self.device), self.train_split.labels.to(self.device)
        self.dataset = SplitFrames(images, labels)
        self._augmenters = {}  # (H, W) -> RoverAugment at that training size

    def _augment(self, x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        H, W = x.shape[-2:]
        if (H, W) not in self._augmenters:
            self._augmenters[H, W] = RoverAugment(H, W).to(self.device)
        return self._augmenters[H, W](x, y)

    @staticmethod
    def collate(batch):
        return batch  # SplitFrames.__getitems__ gives the micro-batch whole

    @functools.lru_cache(maxsize=2)
    def _epoch_order(self, epoch: int) -> list[int]:
        seed = self.cfg.seed * 100003 + epoch
        return torch.randperm(self.num_train, generator=torch.Generator().manual_seed(seed)).tolist()

    def step_frames(self, step: int) -> list[int]:
        epoch, group = divmod(step, self.steps_per_epoch)
        per_step = self.cfg.batch_size * self.cfg.accumulation
        return self._epoch_order(epoch)[group * per_step:(group + 1) * per_step]

    def loss(self, model, batch) -> torch.Tensor:
        cfg = self.cfg
        x = batch["images"].permute(0, 3, 1, 2).float() / 255.0
        y = batch["labels"].long()
        if cfg.scales is not None:
            scale = cfg.scales[int(torch.randint(len(cfg.scales), ()))]
            frame = (x.shape[-1], x.shape[-2])
            window, size = scaled_window(frame, cfg.crop or frame, scale)
            x, y = resize_batch(*random_crop(x, y, window), size)
        elif cfg.crop is not None:
            x, y = random_crop(x, y, cfg.crop)
        if cfg.augment:
            x, y = self._augment(x, y)
        x = x.contiguous(memory_format=self.memory_format)
        with autocast(self.device, cfg.amp):
            logits = model(x)
        return segmentation_loss(logits.float(), y, cfg.loss)[0]

    def identity(self) -> dict:
        return self.cfg.to_dict()

    def after_step(self, loop, step: int, loss: float, frames: int) -> None:
        self.loss_sum += loss * frames
        self.frames_seen += frames

    def ends_epoch(self, steps_done: int) -> bool:
        return steps_done % self.steps_per_epoch == 0

    def end_epoch(self, loop) -> None:
        _end_epoch(self, loop, self.val, self.out, self.meta, self.command, self.device)

    def postfix(self) -> dict:
        return {"epoch": len(self.history) + 1, "loss": f"{self.loss_sum / max(self.frames_seen, 1):.4f}",
                "val_miou": f"{100 * self.history[-1]['val_mean_iou']:.1f}" if self.history else "-"}

    def state_dict(self) -> dict:
        return {"loss_sum": self.loss_sum, "frames_seen": self.frames_seen, "history": self.history,
                "best": self.best}

    def load_state_dict(self, state: dict) -> None:
        for name in ("loss_sum", "frames_seen", "history", "best"):
            setattr(self, name, state[name])

    def upgrade_state(self, state: dict) -> dict:
        if state.get("format") != LEGACY_STATE_FORMAT or state.get("version") != 1:
            return state
        model = {**self.model.state_dict(), **{"net.network." + k: v for k, v in state["model"].items()}}
        return {**state, "format": STATE_FORMAT, "version": STATE_VERSION, "recipe": state["config"],
                "model": model, "scaler": None}


def init_weights(model: SegmentationModel, model_dir) -> None:
    """Copy the weights of the model directory ``model_dir`` (fp16 or fp32) into ``model``, whose
    architecture, encoder, options and classes must be the same; errors name the directory."""
    source = SegmentationModel.load(model_dir, "cpu")
    keys = ("arch", "encoder", "num_classes", "arch_options")
    theirs, ours = ({k: c[k] for k in keys} for c in (source.config, model.config))
    if json.loads(json.dumps(theirs)) != json.loads(json.dumps(ours)):
        def said(c: dict) -> str:
            options = ", ".join(f"{k} {v}" for k, v in sorted(c["arch_options"].items()))
            return f"a {c['arch']}/{c['encoder']} model of {c['num_classes']} classes" + (f" ({options})" if options else "")

        raise ValueError(f"--init: {model_dir} holds {said(theirs)}, not {said(ours)} as this training's --arch, "
                         "--encoder and options ask")
    model.net.network.load_state_dict(source.net.network.state_dict())


def train_segmentation(dataset_dir, out_dir, config: Optional[TrainConfig] = None, device="cpu",
                       max_minutes: Optional[float] = None, progress: bool = True, overwrite: bool = False,
                       command: str = "", data: Optional[dict] = None) -> dict:
    """Train (or resume training) into ``out_dir``; returns ``{"complete", "epoch", "best", "history", ...}``.

    ``max_minutes`` bounds this call's time (after one optimiser step at least): it stops at a step boundary, saves
    the state and returns ``complete=False`` (run again to go on). ``data`` may hold the ``train`` and
    ``val`` :class:`~.data.SplitImages` already in memory (else they are read from ``dataset_dir``).
    Under torchrun each process trains on its share of every step (rank 0 validates and writes).
    """
    cfg = config or TrainConfig()
    if not isinstance(cfg, TrainConfig):
        raise TypeError(f"config must be a TrainConfig, got {type(cfg).__name__}")
    if max_minutes is not None and not max_minutes > 0:
        raise ValueError(f"max_minutes must be > 0, got {max_minutes}")
    device = torch.device(device)
    out = check_model_out(out_dir, KIND)  # before the data are read
    state_path = out / STATE_FILE
    if overwrite and state_path.exists() and is_main():
        state_path.unlink()
    barrier()  # no process reads a state rank 0 is removing
    if cfg.init is not None and not state_path.exists():
        read_card(Path(cfg.init) / CARD_FILE)  # a bad --init fails before the data are read
    start = time.perf_counter()
    if data is None:
        data = {s: load_split(dataset_dir, s, cfg.size, progress and is_main()) for s in ("train", "val")}
    train, val = data["train"], data["val"]
    if not isinstance(train, SplitImages) or not isinstance(val, SplitImages):
        raise TypeError("data must map 'train' and 'val' to SplitImages")
    torch.manual_seed(cfg.seed)
    recipe = SegmentationRecipe(cfg, device, train, val, out, _dataset_meta(dataset_dir), command)
    loop = TrainingLoop(out, recipe, device, Budget(max_minutes=max_minutes, min_steps=1,
                                                    checkpoint_minutes=SEG_CHECKPOINT_MINUTES, started=start),
                        progress)
    if cfg.init is not None and not state_path.exists():
        init_weights(recipe.model, cfg.init)  # a saved state (loaded by the loop) wins
    recipe.prepare()
    autotune = torch.backends.cudnn.benchmark
    try:  # a few fixed training shapes (crop, scales): let cuDNN pick its kernels, for this training only
        torch.backends.cudnn.benchmark = autotune or device.type == "cuda"
        complete = loop.run()
    finally:
        torch.backends.cudnn.benchmark = autotune
    return _summary(recipe, loop, out, complete)


def _end_epoch(run: SegmentationRecipe, loop: TrainingLoop, val: SplitImages, out: Path, meta: dict, command: str,
               device: torch.device) -> None:
    """Score the validation split, log the epoch, keep the best model, redraw the curves."""
    cfg = run.cfg
    scores = score_split(run.model, val, max(cfg.batch_size, 1), cfg.loss)
    epoch = loop.step // run.steps_per_epoch
    row = {"epoch": epoch, "step": loop.step, "lr": run.optimizer.param_groups[0]["lr"],
           "train_loss": run.loss_sum / max(run.frames_seen, 1), "val_loss": scores["loss"],
           "val_mean_iou": scores["mean_iou"], "val_pixel_accuracy": scores["pixel_accuracy"],
           "val_iou": scores["iou"], "seconds": loop.seconds,
           # training images per second of this epoch's training steps (the loop's step time; validation not counted)
           "images_per_s": run.frames_seen / max(loop.seconds - (run.history[-1]["seconds"] if run.history else 0.0),
                                                 1e-9)}
    run.history.append(row)
    run.loss_sum, run.frames_seen = 0.0, 0
    if scores["mean_iou"] > run.best["val_mean_iou"]:
        run.best = {"epoch": row["epoch"], "val_mean_iou": scores["mean_iou"]}
        run.model.save(out, training={**meta, "recipe": cfg.to_dict(), "command": command,
                                      "epochs_done": epoch, "best_epoch": row["epoch"],
                                      "train_seconds": loop.seconds, "device": device_name(device),
                                      "processes": world_size()},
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


def _summary(run: SegmentationRecipe, loop: TrainingLoop, out: Path, complete: bool) -> dict:
    return {"complete": complete, "epoch": loop.step // run.steps_per_epoch, "epochs": run.cfg.epochs,
            "step": loop.step, "total_steps": run.total_steps, "best": run.best, "history": run.history,
            "out": str(out), "seconds": loop.seconds}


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
